# PPO on the DOS family: DOS3 and DOS4 as it is (--scenario picks one), DOS1 and DOS2 through
# their own YAMLs, which extend it (recipe: imitation — RL from a privileged
# driver's labels). The paper's PPO (lr 3e-4, value coefficient 0.5, clip 0.2, alpha 0.05,
# beta 0; SB3 defaults otherwise: aegis.config) except:
# a decision every 4 SUMO steps; 4 epochs per batch at lr 1e-4; the ego speed as an input after
# a LayerNorm trunk; a policy std on a schedule (0.5 -> 0.1, not learned); a first batch driven
# by the scripted driver that counts only what the cameras showed, cloned into the policy; and
# that driver's action on every collected state as a demonstration term over all the states so
# far, its hard brakes weighted 4 (DAgger-style) (docs/lab-notebook.md "PPO on DOS")
recipe: imitation
total_frames: 8192
env: {action_repeat: 4, teacher: seen}
network: {trunk_features: 256, speed_input: true, scale_schedule: [0.5, 0.1]}
collector: {init_random_frames: 2048}
optim: {lr: 0.0001, epochs: 4}
loss: {demo_bc: 10.0, demo_replay: 8192, demo_brake_weight: 4.0}
eval: {every_frames: 4096, episodes: 10}
