# TD3 on car following, # learning from the scripted driver's demonstrations (recipe: imitation — RL from a privileged
# driver's labels, a different method class from the paper's): a warm-up driven by it, a cloned
# start, and a TD3+BC term on every transition with its label (DAgger-style). Only what
# differs from the defaults (aegis.config: the paper's hyperparameters) is here; docs/training.md
recipe: imitation
total_frames: 16000  # 8,000 warm-up + clone, then 8,000 of TD3 (docs/training.md)
env: {scenario: car_following}
collector: {init_random_frames: 8000, warmup: expert}
bc: {pretrain: true}
loss: {demo_bc: 0.4, demo_q_filter: false, demo_all: true}
eval: {every_frames: 2000, episodes: 10}
