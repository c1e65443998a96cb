# PPO on DOS2 from the reward alone (recipe: reward; DOS1, DOS3 and DOS4 share ppo_dos.yaml).
# Only what differs from the defaults (aegis.config: the paper's PPO, SB3 defaults otherwise)
# is here, the DOS family's first keys; measured in docs/training.md "The reward-only recipe"
recipe: reward
total_frames: 49152  # 24 batches of 2,048 decisions
# a decision every 4 SUMO steps (0.4 s): the scripted driver
# still reaches every train case's goal, an episode is ≤ 75 decisions instead of ≤ 300
env: {scenario: dos2, action_repeat: 4}
# the value reads the simulator's state in training only (the policy pixels); a 256-feature
# trunk after the encoder and one learned std for all states (SB3's layout)
network: {critic: state, trunk_features: 256, state_scale: false}
optim: {epochs: 4}  # CleanRL's Atari setting: 10 epochs cost ~6 h a run here
eval: {every_frames: 8192, episodes: 10}
