# TD3 on the unprotected left turn: the paper's hyperparameters (docs/training.md) except τ, the
# decision every 4 SUMO steps, and learning from the scripted driver's demonstrations (warm-up,
# cloned start, TD3+BC term on every transition with the scripted driver's label — DAgger-style;
# README "Training", docs/training.md)
recipe: imitation
method: aegis
total_frames: 20000
env: {scenario: left_turn, town: train, frames: 3, action_repeat: 4}
network: {channels: [6, 16], d: 12, hidden: 256, shared_critic_encoder: true}
collector: {frames_per_batch: 50, init_random_frames: 1500, warmup: expert, warmup_noise: 0.5}
replay_buffer: {size: 38400, batch_size: 16}
bc: {pretrain: true, updates: 3000, lr: 0.001, batch_size: 64, critic_updates: 2000}
optim: {lr_actor: 0.0005, lr_critic: 0.0002, lr_decay: 0.995, utd_ratio: 1.0, tau: 0.005}
exploration: {sigma_init: 0.5, sigma_end: 0.05, annealing_frames: 20000}
loss: {alpha: 0.05, beta: 0.1, guidance_updates: 500, kl_direction: human_machine, gamma: 0.95,
       policy_noise: 0.2, noise_clip: 0.5, policy_delay: 1, n_steps: 3, preact_l2: 0.001,
       demo_bc: 0.4, demo_q_filter: false, demo_all: true}
eval: {every_frames: 2000, episodes: 10}
