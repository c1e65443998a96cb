"""``make_*`` factories: config → library objects (TorchRL sota layout). A config here is
always a resolved one (``aegis.config.load_config``: every key present), so keys are
read as ``cfg[...]``, with no fallbacks of their own to disagree with the defaults."""

from __future__ import annotations

import functools
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torchrl.envs import CatFrames, Compose, EnvBase, ParallelEnv, StepCounter, TransformedEnv
from torchrl.modules import (
    ActorValueOperator,
    AdditiveGaussianModule,
    ProbabilisticActor,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives.value import GAE

from aegis.attention import HumanAttention
from aegis.attention.tokens import grid_shape
from aegis.config import METHODS, training_towns, validate_exploration
from aegis.envs.camera import rig
from aegis.envs.classes import CLASS_GROUPS
from aegis.envs.core import STATE_SIZE
from aegis.envs.scenarios import SCENARIOS, scenario_class
from aegis.envs.torchrl_env import AegisEnv
from aegis.envs.transforms import AttentionMapTransform, RandomAttention
from aegis.losses import AttentionGuidanceLoss, CAMTarget, GuidedPPOLoss, GuidedTD3Loss, TTCLoss
from aegis.models import (
    AttentionPolicy,
    PPOPolicyHead,
    PPOTrunk,
    QValueNet,
    StateTwinQ,
    TwinQValueNet,
    mlp,
)
from aegis.models.augment import sample_augmentation
from aegis.models.exploration import (
    AccelerationGaussianModule,
    ConstantWarmup,
    ExpertWarmup,
    OUExploration,
)
from aegis.models.policy import AttentionEncoder
from aegis.replay import FrameStackReplay

ACTOR_OUT = ["action", "ttc_pred", "machine_attention", "action_preact"]


def n_cameras(scenario: str) -> int:
    return len(rig(scenario_class(scenario).rig))


def make_env(
    cfg: dict[str, Any],
    *,
    town: str | int | None = None,
    case=None,
    fixed_action: float | None = None,
    attention: bool | None = None,
) -> EnvBase:
    """The TorchRL env with frame stacking (``CatFrames``) on ``pixels`` and the episode's
    decision count (``StepCounter``: ``step_count``, which the replay buffer stacks by).
    ``attention`` renders the 72×128 frames of the human-attention network (default: for
    ``method: aegis`` only). ``town``: None or ``"train"`` — the run's training towns
    (:func:`~aegis.config.training_towns`), else that town (an evaluation's)."""
    e = cfg["env"]
    if town is None or town == "train":
        towns = training_towns(cfg)
        town = towns if len(towns) > 1 else towns[0]
    base = AegisEnv(
        e["scenario"],
        town=town,
        case=e["case"] if case is None else case,
        config=e["scenario_config"] or None,
        fixed_action=fixed_action,
        attention=cfg["method"] == "aegis" if attention is None else attention,
        expert=expert_labels(cfg),
        teacher=e["teacher"],
        action_repeat=e["action_repeat"],
        state=privileged_critic(cfg),
    )
    return TransformedEnv(
        base,
        Compose(
            CatFrames(N=e["frames"], dim=-3, in_keys=["pixels"], out_keys=["pixels"]),
            StepCounter(),
        ),
    )


def make_collect_env(cfg: dict[str, Any], env: TransformedEnv, *, seed: int) -> TransformedEnv:
    """The env the collector drives: ``env`` itself with ``collector.workers: 1``; else a
    TorchRL ``ParallelEnv`` of that many :func:`make_env` processes (libsumo runs one
    simulation per process; spawned, so no simulation state is inherited), seeded
    ``seed``, ``seed + 1`` … The human-attention transform is appended to the result in the
    main process, which runs the attention network on the workers' batch. A worker that dies
    makes the collector raise (TorchRL: ``RuntimeError('Cannot proceed, worker N dead.')``)."""
    n = cfg["collector"]["workers"]
    if n == 1:
        return env
    penv = ParallelEnv(n, functools.partial(make_env, cfg), mp_start_method="spawn")
    penv.set_seed(seed)
    return TransformedEnv(penv)


def privileged_critic(cfg: dict[str, Any]) -> bool:
    """Whether the critic reads the simulator's low-dimensional ``state`` instead of the
    camera frames (``network.critic: state``; training only: the policy drives from pixels)."""
    return cfg["network"]["critic"] == "state"


def demo_weight(cfg: dict[str, Any]) -> float:
    """The demonstration term's weight; 0 for ``bc``, the paper's BC baseline (cloned, then
    plain RL without the term)."""
    return 0.0 if cfg["method"] == "bc" else cfg["loss"]["demo_bc"]


def expert_labels(cfg: dict[str, Any]) -> bool:
    """Whether the env emits ``expert_action`` (the TD3 scripted warm-up, or PPO's
    demonstration term)."""
    if cfg["algo"] == "ppo":
        return demo_weight(cfg) > 0 or expert_warmup(cfg)
    return expert_warmup(cfg)


WARMUPS = ("expert", "random", "constant", "noise")


def expert_warmup(cfg: dict[str, Any]) -> bool:
    """Whether the replay warm-up drives with the scripted driver (``collector.warmup``:
    ``expert``; ``random`` = TorchRL's uniform actions, ``constant`` = ``warmup_action`` +
    noise, ``noise`` = the exploration noise around a zero action)."""
    mode = cfg["collector"]["warmup"]
    if mode not in WARMUPS:
        raise ValueError(f"collector.warmup must be one of {WARMUPS}, got {mode!r}")
    return mode == "expert" and cfg["collector"]["init_random_frames"] > 0


def module_warmup(cfg: dict[str, Any]) -> bool:
    """Whether the warm-up is a policy module after the actor (scripted, constant or the
    exploration noise alone), not the collector's uniform random steps."""
    c = cfg["collector"]
    own = c["warmup"] in ("constant", "noise")
    return expert_warmup(cfg) or (own and c["init_random_frames"] > 0)


def _encoder_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    n = cfg["network"]
    return {
        "frames": cfg["env"]["frames"],
        "n_cameras": n_cameras(cfg["env"]["scenario"]),
        "channels": tuple(n["channels"]),
        "d": n["d"],
        "class_groups": class_groups(n["class_encoding"]),
        "groups_in_plane": n["class_encoding"] == "groups2d",
    }


def class_groups(encoding: str) -> list[tuple[int, ...]] | None:
    """``network.class_encoding`` (checked by the config's ``validate``) → the encoder's
    ``class_groups``: ``id`` (one channel of class id / (N − 1) per frame) → None;
    ``groups`` → :data:`CLASS_GROUPS` (one-hot), ``groups2d`` → the same groups, laid out on
    a circle in two channels. Any other name: ``KeyError``."""
    groups = list(CLASS_GROUPS.values())
    return {"id": None, "groups": groups, "groups2d": groups}[encoding]


def make_td3_actor(cfg: dict[str, Any]) -> TensorDictModule:
    """The deterministic TD3 actor alone (``pixels`` → action, machine attention, TTC)."""
    policy = AttentionPolicy(hidden=cfg["network"]["hidden"], **_encoder_kwargs(cfg))
    return TensorDictModule(policy, in_keys=["pixels"], out_keys=ACTOR_OUT)


def make_td3_modules(cfg: dict[str, Any], action_spec) -> tuple[TensorDictModule, ...]:
    """Actor, critic and the exploration policy: Gaussian noise annealed 0.5 → 0.05, then
    (``collector.warmup: expert``) the scripted-driver warm-up for the first
    ``init_random_frames``. Every module of ``explore`` after the actor has ``step(frames)``."""
    enc, hidden = _encoder_kwargs(cfg), cfg["network"]["hidden"]
    actor = make_td3_actor(cfg)
    # the authors' critic: one encoder, two Q heads (else two independent critics under vmap);
    # or two MLPs on the privileged state (asymmetric actor-critic)
    if privileged_critic(cfg):
        critic = TensorDictModule(
            StateTwinQ(state_size=STATE_SIZE, hidden=hidden),
            in_keys=["state", "action"],
            out_keys=["state_action_value"],
        )
    else:
        shared = cfg["network"]["shared_critic_encoder"]
        critic = TensorDictModule(
            (TwinQValueNet if shared else QValueNet)(hidden=hidden, **enc),
            in_keys=["pixels", "action"],
            out_keys=["state_action_value"],
        )
    noise_module = make_exploration_noise(cfg, action_spec)
    c = cfg["collector"]
    explore = TensorDictSequential(actor)
    if module_warmup(cfg) and c["warmup"] == "noise":
        # a zero action while warming up, the exploration noise then added to it
        explore.append(ConstantWarmup(frames=c["init_random_frames"], value=0.0))
    explore.append(noise_module)
    if expert_warmup(cfg):
        explore.append(ExpertWarmup(frames=c["init_random_frames"], sigma=c["warmup_noise"]))
    elif module_warmup(cfg) and c["warmup"] == "constant":
        explore.append(
            ConstantWarmup(
                frames=c["init_random_frames"], value=c["warmup_action"], sigma=c["warmup_noise"]
            )
        )
    return actor, critic, explore


def make_exploration_noise(cfg: dict[str, Any], action_spec) -> TensorDictModuleBase:
    """TD3's exploration noise (``exploration``): i.i.d. Gaussian (TorchRL's
    ``AdditiveGaussianModule``) or Ornstein–Uhlenbeck (:class:`OUExploration`), on the
    action or on the acceleration it commands, its std annealed ``sigma_init`` →
    ``sigma_end`` over ``annealing_frames``."""
    x = cfg["exploration"]
    validate_exploration(x)
    limits = {}
    if x["space"] == "acceleration":
        ego = ego_limits(cfg)
        limits = {"throttle": ego["max_accel"], "brake": ego["max_brake"]}
    if x.get("process", "gaussian") == "ou":
        return OUExploration(
            spec=action_spec,
            sigma_init=x["sigma_init"],
            sigma_end=x["sigma_end"],
            annealing_num_steps=x["annealing_frames"],
            theta=x["theta"],
            **limits,
        )
    noise = {
        "spec": action_spec,
        "sigma_init": x["sigma_init"],
        "sigma_end": x["sigma_end"],
        "annealing_num_steps": x["annealing_frames"],
    }
    if limits:
        return AccelerationGaussianModule(**limits, **noise)
    return AdditiveGaussianModule(**noise)


def exploration_noise(explore: TensorDictSequential) -> TensorDictModuleBase:
    """The noise module of a TD3 exploration policy (:func:`make_td3_modules`)."""
    kinds = (AdditiveGaussianModule, OUExploration)
    return next(m for m in explore.module if isinstance(m, kinds))


def ego_limits(cfg: dict[str, Any]) -> dict[str, float]:
    """The scenario's ego limits (``max_accel``, ``max_brake`` [m/s²], ``max_speed``) with the
    run's ``env.scenario_config`` overrides."""
    ego = dict(SCENARIOS[cfg["env"]["scenario"]].default_config()["ego"])
    over = cfg["env"]["scenario_config"]
    ego.update(over["ego"] if "ego" in over else {})
    return ego


def make_ppo_warmup(cfg: dict[str, Any]) -> ExpertWarmup | None:
    """PPO's scripted warm-up after the actor in the collector's policy (``None`` = off):
    the first ``init_random_frames`` are the scripted driver's actions + noise, flagged
    ``expert_driven``."""
    if not expert_warmup(cfg):
        return None
    c = cfg["collector"]
    return ExpertWarmup(
        frames=c["init_random_frames"], sigma=c["warmup_noise"], demo_key="expert_driven"
    )


def make_aux_losses(
    cfg: dict[str, Any], actor: torch.nn.Module
) -> tuple[AttentionGuidanceLoss | None, TTCLoss | None]:
    """The guidance term with the method's target source (AEGIS: learned human attention,
    random: random blobs — both attached by a transform; CAM: :class:`CAMTarget` of
    ``actor``'s encoder) and the TTC term."""
    lc, method = cfg["loss"], cfg["method"]
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {list(METHODS)}")
    guidance = None
    if method in ("aegis", "cam", "random") and lc["alpha"] > 0:
        source = None
        if method == "cam":
            encoder = next(m for m in actor.modules() if isinstance(m, AttentionEncoder))
            source = CAMTarget(encoder, out_key="action_preact" if cfg["algo"] == "td3" else "loc")
        guidance = AttentionGuidanceLoss(
            alpha=lc["alpha"],
            active_updates=lc["guidance_updates"],
            direction=lc["kl_direction"],
            source=source,
        )
    ttc = TTCLoss(beta=lc["beta"]) if lc["beta"] > 0 else None
    return guidance, ttc


def make_td3_loss(cfg: dict[str, Any], actor, critic, action_spec) -> GuidedTD3Loss:
    guidance, ttc = make_aux_losses(cfg, actor)
    shared = privileged_critic(cfg) or cfg["network"]["shared_critic_encoder"]
    loss = GuidedTD3Loss(
        actor,
        critic,
        guidance=guidance,
        ttc=ttc,
        action_spec=action_spec,
        twin_heads=shared,
        num_qvalue_nets=1 if shared else 2,
        loss_function="l2",
        policy_noise=cfg["loss"]["policy_noise"],
        noise_clip=cfg["loss"]["noise_clip"],
        preact_l2=cfg["loss"]["preact_l2"],
        demo_bc=demo_weight(cfg),
        demo_q_filter=cfg["loss"]["demo_q_filter"],
        demo_all=cfg["loss"]["demo_all"],
    )
    loss.make_value_estimator(gamma=cfg["loss"]["gamma"])
    return loss


def make_ppo_modules(cfg: dict[str, Any], action_spec) -> tuple[ProbabilisticActor, ValueOperator]:
    """Policy and value operators sharing one trunk (``ActorValueOperator``): the trunk
    writes ``features`` and ``machine_attention``, the heads read ``features``. With
    ``network.critic: state`` the value is an MLP of its own on the privileged ``state``
    (training only) and the trunk is the policy's alone."""
    enc, hidden = _encoder_kwargs(cfg), cfg["network"]["hidden"]
    n = cfg["network"]
    speed = n["speed_input"]
    trunk = PPOTrunk(features=n["trunk_features"], speed=speed, **enc)
    common = TensorDictModule(
        trunk,
        in_keys=["pixels", "ego_speed"] if speed else ["pixels"],
        out_keys=["features", "machine_attention"],
    )
    head = TensorDictModule(
        PPOPolicyHead(
            trunk.out_features,
            hidden=hidden,
            max_scale=n["max_scale"],
            state_scale=n["state_scale"],
            fixed_scale=None if n["scale_schedule"] is None else n["scale_schedule"][0],
            loc_offset=n["loc_offset"],
        ),
        in_keys=["features"],
        out_keys=["loc", "scale", "ttc_pred"],
    )
    dist = {
        "in_keys": ["loc", "scale"],
        "spec": action_spec,
        "distribution_class": TanhNormal,
        "distribution_kwargs": {"low": -1.0, "high": 1.0},
        "return_log_prob": True,
    }
    if privileged_critic(cfg):  # the value reads the simulator's state; the policy pixels
        policy = ProbabilisticActor(TensorDictSequential(common, head), **dist)
        return policy, ValueOperator(mlp(STATE_SIZE, hidden, 1), in_keys=["state"])
    policy = ProbabilisticActor(head, **dist)
    value = ValueOperator(mlp(trunk.out_features, hidden, 1), in_keys=["features"])
    both = ActorValueOperator(common, policy, value)
    return both.get_policy_operator(), both.get_value_operator()


def make_ppo_loss(
    cfg: dict[str, Any], actor, critic, *, one_trunk_pass: bool = True
) -> GuidedPPOLoss:
    """The loss on the value head alone (``critic``'s last module, reading the ``features``
    the loss's actor pass writes): one trunk pass per minibatch. ``one_trunk_pass=False``
    gives the loss the whole value operator (its trunk runs again; benchmarks). Advantages:
    :func:`make_gae`."""
    guidance, ttc = make_aux_losses(cfg, actor)
    lc = cfg["loss"]
    shared_trunk = not privileged_critic(cfg)
    loss = GuidedPPOLoss(
        actor,
        critic.module[-1] if one_trunk_pass and shared_trunk else critic,
        guidance=guidance,
        ttc=ttc,
        clip_epsilon=lc["clip"],
        entropy_coeff=lc["entropy_coef"],
        critic_coeff=lc["value_coef"],
        normalize_advantage=True,
        demo_bc=demo_weight(cfg),
        demo_form=lc["demo_form"],
        demo_updates=lc["demo_updates"],
        demo_brake_weight=lc["demo_brake_weight"],
    )
    return loss


def make_gae(cfg: dict[str, Any], critic) -> GAE:
    """GAE over the whole value operator (trunk + value head) with its live parameters."""
    lc = cfg["loss"]
    return GAE(gamma=lc["gamma"], lmbda=lc["gae_lambda"], value_network=critic)


def machine_grid(cfg: dict[str, Any]) -> tuple[int, int]:
    return grid_shape(n_cameras=n_cameras(cfg["env"]["scenario"]))


#: what a TD3 update reads of a stored transition (besides the frames the replay stacks)
REPLAY_KEYS = (
    "action",
    "expert_action",  # behaviour cloning and the demonstration term
    "demo",
    "human_attention",  # the guidance target, computed at collection on the token grid
    "ttc",  # the TTC head's target
    "state",  # an asymmetric critic's input (network.critic: state)
    ("next", "state"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)


def make_replay(cfg: dict[str, Any]) -> FrameStackReplay:
    """Uniform replay storing each camera frame once (stacks rebuilt at sample time) and only
    what an update reads (``REPLAY_KEYS``). A run shorter than the buffer gets a buffer of its
    length (nothing is ever evicted either way; TorchRL dumps the whole allocated storage at
    each checkpoint)."""
    r = cfg["replay_buffer"]
    return FrameStackReplay(
        size=min(r["size"], cfg["total_frames"]),
        batch_size=r["batch_size"],
        frames=cfg["env"]["frames"],
        cameras=n_cameras(cfg["env"]["scenario"]),
        keep=REPLAY_KEYS,
        transform=sample_augmentation(shift=r["shift"], class_noise=r["class_noise"]),
    )


DEMO_KEYS = ("ego_speed", "expert_action")  # besides the frame stack


def make_demo_buffer(cfg: dict[str, Any]) -> FrameStackReplay:
    """DAgger's aggregated data set: the last ``loss.demo_replay`` collected states with the
    teacher's labels (``DEMO_KEYS``), each camera frame stored once (the stack is rebuilt at
    sample time), sampled uniformly, a minibatch at a time."""
    return FrameStackReplay(
        size=cfg["loss"]["demo_replay"],
        batch_size=cfg["optim"]["minibatch"],
        frames=cfg["env"]["frames"],
        cameras=n_cameras(cfg["env"]["scenario"]),
        keep=DEMO_KEYS,
        with_next=False,
    )


def set_torch_threads(n: int) -> None:
    if n > 0:
        torch.set_num_threads(n)


def make_attention_transform(cfg: dict[str, Any]) -> AttentionMapTransform | None:
    """The target-map transform of the method (None for Vanilla, BC and CAM: CAM's target
    is computed in the loss, :class:`~aegis.losses.CAMTarget`)."""
    method = cfg["method"]
    grid = tuple(cfg["attention"]["grid"] or machine_grid(cfg))
    if method == "random":
        return RandomAttention(grid=grid, seed=cfg["seed"])
    if method == "aegis":
        return HumanAttention(grid=grid, frames=cfg["env"]["frames"])
    return None


def add_attention(env: TransformedEnv, cfg: dict[str, Any]) -> AttentionMapTransform | None:
    """Append the method's target-map transform (:func:`make_attention_transform`) to
    ``env``; returns it (None: the method has none)."""
    t = make_attention_transform(cfg)
    if t is not None:
        env.append_transform(t)
    return t
