# TD3 on the unprotected left turn, # learning from the scripted driver's demonstrations (recipe: imitation — RL from a privileged
# driver's labels, a different method class from the paper's): a warm-up driven by it, a cloned
# start, and a TD3+BC term on every transition with its label (DAgger-style). Only what
# differs from the defaults (aegis.config: the paper's hyperparameters) is here; docs/training.md
recipe: imitation
total_frames: 20000
env: {scenario: left_turn}
collector: {warmup: expert}
bc: {pretrain: true}
loss: {demo_bc: 0.4, demo_q_filter: false, demo_all: true}
eval: {every_frames: 2000, episodes: 10}
