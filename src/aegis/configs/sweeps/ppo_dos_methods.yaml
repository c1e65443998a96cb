# wandb sweep: AEGIS / CAM-guided / Random-guided / Vanilla PPO × 5 seeds on the four DOS scenarios (Tab. 3)
program: aegis.trainers.ppo
method: grid
metric: {name: eval/success, goal: maximize}
parameters:
  method: {values: [aegis, cam, random, vanilla]}
  seed: {values: [0, 1, 2, 3, 4]}
  env.scenario: {values: [dos1, dos2, dos3, dos4]}
command: [python, -m, aegis.trainers.ppo, "${args}"]
