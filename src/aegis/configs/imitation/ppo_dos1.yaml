# PPO on DOS1 (recipe: imitation — RL from a privileged driver's labels): the family's
# ppo_dos.yaml, and the class ids one-hot in groups, not one scalar channel, so that a few
# pedestrian pixels stand out (docs/lab-notebook.md "PPO on DOS")
extends: ppo_dos.yaml
env: {scenario: dos1}
network: {class_encoding: groups}
