# wandb sweep: guidance weight alpha and TTC weight beta on the left turn
program: aegis.trainers.td3
method: grid
metric: {name: eval/success, goal: maximize}
parameters:
  loss.alpha: {values: [0.0, 0.01, 0.05, 0.2]}
  loss.beta: {values: [0.0, 0.1, 0.5]}
  seed: {values: [0, 1, 2]}
  env.scenario: {value: left_turn}
command: [python, -m, aegis.trainers.td3, "${args}"]
