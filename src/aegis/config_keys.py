"""What every config key means, with its units: the text of ``python -m aegis.config --list``
and of docs/config.md (kept in sync by a test). The defaults themselves live in
:mod:`aegis.config`; a key without a meaning here, or a meaning without a key, fails the tests.
"""

from __future__ import annotations

MEANINGS: dict[str, str] = {
    "algo": "the trainer: td3 | ppo (set by the entry point)",
    "recipe": "reward = from the reward alone (the paper's method class; nothing in training "
    "reads a scripted driver) | imitation = RL beside a privileged scripted driver's labels "
    "(configs/imitation/)",
    "method": "aegis | vanilla (alpha = 0) | random (random attention targets) | cam "
    "(CAM-guided) | bc (behaviour cloning, then plain TD3)",
    "seed": "seeds torch, numpy and the env's episodes (same seed, same rollouts)",
    "total_frames": "policy decisions to train for (one env step = one decision)",
    "run_dir": "where the run writes; None = runs/{scenario}__{algo}__{method}__{seed}__{time}",
    "threads": "torch intra-op threads",
    "env.scenario": "car_following | left_turn | dos1 | dos2 | dos3 | dos4",
    "env.town": "train | test (the paper protocol's towns) | an int seed (a drawn town)",
    "env.towns": "towns to train on, one drawn per reset: a list, '0..15' (ends included) or "
    "{range: [0, 16]}; None = env.town. Seeds >= 1,000,000 and 'test' are refused",
    "env.case": "DOS: train (each episode one of the 5 train cases) | eval (one of the 20 "
    "evaluation cases) | a case index in [0, 25); None for the other scenarios",
    "env.frames": "camera frames stacked into one observation",
    "env.action_repeat": "SUMO steps (0.1 s each) per policy decision",
    "env.scenario_config": "overrides of the scenario's own config (its reward weights, "
    "traffic, ego limits; docs/scenarios.md), replaced as a whole",
    "env.timing_curriculum": "PPO, DOS: [start, frames] = the hidden actor's timing scaled by "
    "start (< 1: it crosses before the ego arrives) at frame 0, linearly to the scenario's own "
    "at frames collected frames; evaluations drive the scenario's own; None = off",
    "env.timing_draw": "PPO, DOS: [lo, hi] = each training reset scales the hidden actor's "
    "timing by a draw from U(lo, hi) (early and on-time actors in every batch); evaluations "
    "drive the scenario's own; None = off; not with env.timing_curriculum",
    "env.teacher": "who labels expert_action (imitation recipe): scripted (privileged) | seen "
    "(DOS: counting only what the cameras showed) | pixels (DOS: the pixel driver)",
    "network.channels": "output channels of the encoder's two convolutions",
    "network.d": "width of the self-attention's queries, keys and values",
    "network.hidden": "width of the MLP heads",
    "network.class_encoding": "id = one channel per frame, class id / (N - 1) | groups = one "
    "0/1 channel per class group | groups2d = the groups as points on a circle, two channels "
    "per frame",
    "network.critic": "pixels = the critic (TD3) or value (PPO) reads the camera frames | state "
    "= the simulator's low-dimensional state, in training only (the policy still drives from "
    "pixels)",
    "network.shared_critic_encoder": "TD3: one encoder shared by the two Q heads (the "
    "authors'), else two critics",
    "network.trunk_features": "PPO: Linear → LayerNorm → tanh of this width after the encoder; "
    "0 = the raw encoder output",
    "network.speed_input": "PPO: append the ego speed to the trunk's features",
    "network.max_scale": "PPO: bound on the policy's pre-tanh std; None = unbounded",
    "network.state_scale": "PPO: one std per state (true) or one learned std for all (false)",
    "network.scale_schedule": "PPO: [start, end] = a std that is not learned, linear in the "
    "collected frames [pre-tanh units]; None = learned",
    "network.loc_offset": "PPO: added to the policy's pre-tanh mean, where the policy starts "
    "[pre-tanh units]; 0 = action 0",
    "attention.grid": "grid of the attention target maps [rows, columns]; None = the policy's "
    "token grid",
    "attention.switch_off": "stop computing the target maps once the guidance window ends",
    "collector.workers": "env processes collecting side by side (PPO; TD3: 1)",
    "collector.frames_per_batch": "decisions collected between rounds of updates",
    "collector.init_random_frames": "warm-up decisions before learning starts",
    "collector.warmup": "the warm-up's driver: random (uniform actions) | constant "
    "(warmup_action + noise) | noise (the exploration noise around a zero action) | expert "
    "(the scripted driver + noise; imitation and bc only)",
    "collector.warmup_noise": "std of the Gaussian noise on warm-up actions [action units]",
    "collector.warmup_action": "the action a constant warm-up holds, in [-1, 1]",
    "replay_buffer.size": "decisions the replay buffer holds",
    "replay_buffer.batch_size": "transitions per TD3 update",
    "replay_buffer.shift": "TD3: random shift of each sampled frame stack (and its attention "
    "target), up to this many px per axis, the border repeated (DrQ); 0 = off",
    "replay_buffer.class_noise": "TD3: segmentation noise (boundary jitter, class confusion, "
    "dropout blocks) on each sampled frame, at this corruption level in [0, 1]; 0 = off",
    "bc.pretrain": "TD3: fit the actor to the scripted driver's warm-up actions before RL "
    "(imitation; --method bc always does)",
    "bc.updates": "behaviour-cloning updates (TD3: in the clone; PPO: per warm-up batch)",
    "bc.lr": "Adam learning rate of the behaviour-cloning updates",
    "bc.batch_size": "samples per behaviour-cloning update",
    "bc.critic_updates": "TD3: critic updates fitted to the cloned actor after the clone",
    "optim.lr_actor": "TD3: Adam learning rate of the actor",
    "optim.lr_critic": "TD3: Adam learning rate of the critic",
    "optim.lr_decay": "TD3: learning rates × this per finished episode",
    "optim.utd_ratio": "TD3: updates per collected decision (0.5 = one every 2 decisions)",
    "optim.tau": "TD3: Polyak rate of the target networks",
    "optim.lr": "PPO: Adam learning rate",
    "optim.lr_end": "PPO: learning rate at total_frames, linear from optim.lr in the collected "
    "frames (CleanRL's anneal_lr with 0); None = constant",
    "optim.epochs": "PPO: passes over each collected batch",
    "optim.minibatch": "PPO: samples per minibatch",
    "optim.max_grad_norm": "PPO: gradient-norm clip",
    "optim.target_kl": "PPO: stop a batch's updates once a minibatch's approximate KL exceeds "
    "1.5 × this (Stable-Baselines3); None = every epoch",
    "exploration.sigma_init": "TD3: std of the exploration noise at the start [action units]",
    "exploration.sigma_end": "TD3: std of the exploration noise after annealing",
    "exploration.annealing_frames": "TD3: decisions over which the std falls linearly",
    "exploration.space": "TD3: action = noise added to the action | acceleration = added to "
    "the acceleration it commands (mean zero in acceleration)",
    "exploration.process": "TD3: gaussian = i.i.d. noise per decision | ou = "
    "Ornstein-Uhlenbeck (temporally correlated; sigma is its stationary std)",
    "exploration.theta": "TD3, process ou: mean reversion per decision, in (0, 1] "
    "(correlation time ~1/theta decisions)",
    "loss.alpha": "weight of the attention-guidance term α·KL(human ‖ machine attention)",
    "loss.beta": "weight of the time-to-collision head's MSE",
    "loss.guidance_updates": "actor updates the guidance term acts on (the first N)",
    "loss.kl_direction": "human_machine = KL(human ‖ machine) (the paper's) | machine_human",
    "loss.gamma": "discount factor per decision",
    "loss.policy_noise": "TD3: std of the target policy smoothing noise",
    "loss.noise_clip": "TD3: clip of the target policy smoothing noise",
    "loss.policy_delay": "TD3: critic updates per actor update",
    "loss.n_steps": "TD3: n-step TD targets (TorchRL MultiStep); 1 = TD(0)",
    "loss.preact_l2": "TD3: actor penalty on the pre-tanh action (anti-saturation); 0 = off",
    "loss.demo_bc": "weight of the demonstration term (imitation recipe); 0 = off",
    "loss.demo_q_filter": "TD3: keep a demonstration only where Q prefers it (Q-filter)",
    "loss.demo_all": "TD3: label every transition with the scripted driver's action "
    "(DAgger-style), not only the warm-up ones",
    "loss.progress_shaping": "potential-based progress shaping of the learning reward (TD3's"
    " replay, PPO's GAE) [reward / m]; 0 = off",
    "loss.clip": "PPO: clip range of the probability ratio",
    "loss.gae_lambda": "PPO: GAE λ",
    "loss.value_coef": "PPO: weight of the value loss",
    "loss.entropy_coef": "PPO: weight of the entropy bonus",
    "loss.demo_form": "PPO demonstration term on: mean (the deterministic action) | sample "
    "(a policy sample) | nll",
    "loss.demo_updates": "PPO: updates over which the demonstration weight falls linearly to "
    "0; None = constant",
    "loss.demo_replay": "PPO: 0 = demonstrations on each minibatch's own states | N = on "
    "states drawn from the last N collected (DAgger's aggregated set)",
    "loss.demo_brake_weight": "PPO: weight of states where the scripted driver brakes hard "
    "(expert_action < -0.5) in the demonstration term",
    "eval.every_frames": "decisions between train-town evaluations (the best one is kept)",
    "eval.episodes": "episodes per train-town evaluation",
    "eval.test_town": "after training, drive the kept actor in the unseen test town",
    "eval.test_episodes": "episodes in the test town (DOS: its 20 evaluation cases)",
    "logger.backend": "wandb (offline unless logged in)",
    "logger.project": "the wandb project",
    "logger.mode": "auto ($WANDB_MODE, else online if logged in, else offline) | "
    "online | offline | disabled",
    "logger.csv": "also write every scalar as CSV under the run's metrics/",
    "checkpoint.every_frames": "decisions between checkpoints",
    "checkpoint.every_minutes": "wall-clock minutes between checkpoints (whichever first)",
    "checkpoint.replay": "checkpoint the replay buffer too (a resumed run continues exactly)",
}
