# PPO on DOS2 from the reward alone (recipe: reward): the family's ppo_dos.yaml, with the
# class ids read as the five class groups laid out on a circle, two channels a frame
# (network.class_encoding: groups2d), so that a few pedestrian pixels stand apart from the
# road and the vehicles at the first convolution's cost of two channels, not five. Measured
# in docs/training.md ("Lever: the class groups in the plane, on DOS2") and RESULTS.md
# ("DOS2 with the class groups in the plane")
extends: ppo_dos.yaml
env: {scenario: dos2}
network: {class_encoding: groups2d}
