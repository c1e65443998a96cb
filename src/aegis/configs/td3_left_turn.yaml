# TD3 on the unprotected left turn, from the reward alone (recipe: reward). Only what differs
# from the defaults (aegis.config: the paper's hyperparameters and the listed
# deviations) is here; why each, measured: docs/training.md "The reward-only recipe"
recipe: reward
total_frames: 16000
env:
  scenario: left_turn
  # reward variant: no idle penalty, -100 on a time-out (the authors' left-turn code). With
  # gamma 0.99 waiting for a safe gap is cheap, so the reward's optimum stops taking risky gaps
  scenario_config: {reward: {idle: 0.0, timeout: -100.0}}
network: {critic: state}  # the critic reads the simulator's state in training; the policy pixels
replay_buffer: {batch_size: 64}
optim: {utd_ratio: 0.5}  # an update every 2 decisions (DrQ-v2)
# exploration noise on the commanded acceleration, not the action: mean-zero in acceleration
# (on the action it brakes on average: brake 8 m/s², throttle 3)
exploration: {space: acceleration, process: ou}  # temporally correlated (Ornstein-Uhlenbeck)
collector: {warmup: noise}  # warm-up frames from the exploration noise, not uniform actions
loss: {gamma: 0.99}
eval: {every_frames: 2000, episodes: 10}
