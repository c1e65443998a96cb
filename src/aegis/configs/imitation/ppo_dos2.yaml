# PPO on DOS2 (paper: lr 3e-4, value coefficient 0.5, clip 0.2, alpha 0.05, beta 0; SB3 defaults
# otherwise) except: a decision every 4 SUMO steps; 4 epochs per batch at lr 1e-4; the ego
# speed as an input after a LayerNorm trunk; a policy std on a schedule (0.5 -> 0.1, not
# learned); a first batch driven by the scripted driver that counts only what the cameras
# showed, cloned into the policy; and that driver's action on every collected state as a
# demonstration term over all the states so far, its hard brakes weighted 4 (DAgger-style);
# and the class ids one-hot in groups, not one scalar channel, so that a few pedestrian
# pixels stand out; and that driver cruising at 12 m/s once past the crosswalk, not 7: at 7 it
# needed 27-29 s of the 30 s limit (docs/training.md "PPO on DOS")
recipe: imitation
method: aegis
total_frames: 8192
env: {scenario: dos2, town: train, case: train, frames: 3, action_repeat: 4,
      teacher: seen, scenario_config: {expert: {cruise_past: 12.0}}}
network: {channels: [6, 16], d: 12, hidden: 256, trunk_features: 256, speed_input: true,
          scale_schedule: [0.5, 0.1], class_encoding: groups}
collector: {frames_per_batch: 2048, init_random_frames: 2048}
bc: {updates: 500}
optim: {lr: 0.0001, epochs: 4, minibatch: 64, max_grad_norm: 0.5}
loss: {alpha: 0.05, beta: 0.0, guidance_updates: 500, kl_direction: human_machine, gamma: 0.99,
       gae_lambda: 0.95, clip: 0.2, value_coef: 0.5, entropy_coef: 0.0, demo_bc: 10.0,
       demo_replay: 8192, demo_brake_weight: 4.0}
eval: {every_frames: 4096, episodes: 10}
