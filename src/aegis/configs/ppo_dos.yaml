# PPO on the DOS family from the reward alone (recipe: reward): DOS1–DOS4, --scenario picks
# one. What differs from the defaults (aegis.config: the paper's PPO, SB3 defaults
# otherwise), measured in docs/training.md "The reward-only recipe" and RESULTS.md ("PPO on
# DOS3", "DOS2 and DOS4 with DOS3's keys", "DOS2 with DOS3's keys, after the standing ego's
# release", "DOS1 with DOS3's keys")
recipe: reward
total_frames: 98304  # 48 batches of 2,048 decisions
# a decision every 4 SUMO steps (0.4 s); each training reset draws the hidden actor's timing
# scale from U(0.8, 1.0) (evaluations drive the scenario's own, 1.0)
env: {action_repeat: 4, timing_draw: [0.8, 1.0]}
# the value reads the simulator's state in training only (the policy pixels and its own
# speed); a 256-feature trunk after the encoder and one learned std for all states
network: {critic: state, trunk_features: 256, state_scale: false, speed_input: true}
# 4 epochs (CleanRL's Atari setting); the learning rate falls linearly from 3e-4 to 0 over
# the run (CleanRL's anneal_lr)
optim: {epochs: 4, lr_end: 0.0}
eval: {every_frames: 8192, episodes: 10}
