# TD3 on car following, from the reward alone (recipe: reward). Only what differs from the
# defaults (aegis.config) is here; why each, measured: docs/training.md "The
# reward-only recipe"
recipe: reward
total_frames: 16000
# the reward variant: a stopped ego behind a moving lead is lagging (Eq. 2's −10), not
# waiting, and a collision costs −1000 (the authors' code); with the printed weights
# stopping was a refuge from the gap term and every run stopped (docs/scenarios.md)
env: {scenario: car_following, scenario_config: {gap_stopped: lagging, reward: {collision: -1000.0}}}
network: {critic: state}  # the critic reads the simulator's state in training; the policy pixels
replay_buffer: {batch_size: 64}
optim: {utd_ratio: 0.5}  # an update every 2 decisions (DrQ-v2)
eval: {every_frames: 2000, episodes: 10}
