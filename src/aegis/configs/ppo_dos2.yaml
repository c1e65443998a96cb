# PPO on DOS2, from the reward alone (recipe: reward). Only what differs from the defaults
# (aegis.config: the paper's PPO, SB3 defaults otherwise) is here; why each,
# measured: docs/training.md "The reward-only recipe"
recipe: reward
total_frames: 49152
env: {scenario: dos2, case: train, action_repeat: 4}
network: {critic: state, trunk_features: 256, state_scale: false}
optim: {epochs: 4}
eval: {every_frames: 8192, episodes: 10}
