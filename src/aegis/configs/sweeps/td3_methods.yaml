# wandb sweep: AEGIS / BC / Vanilla × 5 seeds on both TD3 scenarios (paper Tab. 1 protocol)
program: aegis.trainers.td3
method: grid
metric: {name: eval/success, goal: maximize}
parameters:
  method: {values: [aegis, bc, vanilla]}
  seed: {values: [0, 1, 2, 3, 4]}
  env.scenario: {values: [left_turn, car_following]}
command: [python, -m, aegis.trainers.td3, "${args}"]
