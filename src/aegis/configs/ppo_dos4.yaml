# PPO on DOS4 (paper: lr 3e-4, value coefficient 0.5, clip 0.2, alpha 0.05, beta 0; SB3 defaults
# otherwise) except a decision every 4 SUMO steps, 4 epochs per batch, the ego speed as an
# input after a LayerNorm trunk, and the scripted driver's action on every collected state as
# a demonstration term (DAgger-style; docs/training.md "PPO on DOS")
method: aegis
total_frames: 24576
env: {scenario: dos4, town: train, case: train, frames: 3, action_repeat: 4}
network: {channels: [6, 16], d: 12, hidden: 256, trunk_features: 256, speed_input: true}
collector: {frames_per_batch: 2048}
optim: {lr: 0.0003, epochs: 4, minibatch: 64, max_grad_norm: 0.5}
loss: {alpha: 0.05, beta: 0.0, guidance_updates: 500, kl_direction: human_machine, gamma: 0.99,
       gae_lambda: 0.95, clip: 0.2, value_coef: 0.5, entropy_coef: 0.0, demo_bc: 1.0}
eval: {every_frames: 4096, episodes: 10}
