# PPO on DOS1 (vehicles parked at the kerb hide a pedestrian who crosses from behind them),
# from the reward alone (recipe: reward). The same keys as DOS3's (ppo_dos3.yaml): the DOS
# family's (ppo_dos.yaml), a longer run and three more, measured in docs/training.md "The
# reward-only recipe" and RESULTS.md "DOS1 with DOS3's keys"
recipe: reward
total_frames: 98304  # 48 batches of 2,048 decisions
# a decision every 4 SUMO steps (0.4 s); each training reset draws the hidden pedestrian's
# timing scale from U(0.8, 1.0) (evaluations drive the scenario's own, 1.0)
env: {scenario: dos1, action_repeat: 4, timing_draw: [0.8, 1.0]}
# the value reads the simulator's state in training only (the policy pixels and its own
# speed); a 256-feature trunk after the encoder and one learned std for all states
network: {critic: state, trunk_features: 256, state_scale: false, speed_input: true}
# 4 epochs (CleanRL's Atari setting); the learning rate falls linearly from 3e-4 to 0 over
# the run (CleanRL's anneal_lr)
optim: {epochs: 4, lr_end: 0.0}
eval: {every_frames: 8192, episodes: 10}
