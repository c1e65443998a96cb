# PPO on DOS2 (recipe: imitation — RL from a privileged driver's labels): the family's
# ppo_dos.yaml; the class ids one-hot in groups, not one scalar channel, so that a few
# pedestrian pixels stand out; and the scripted driver cruising at 12 m/s once past the
# crosswalk, not 7: at 7 it needed 27-29 s of the 30 s limit (docs/lab-notebook.md "PPO on DOS")
extends: ppo_dos.yaml
env: {scenario: dos2, scenario_config: {expert: {cruise_past: 12.0}}}
network: {class_encoding: groups}
