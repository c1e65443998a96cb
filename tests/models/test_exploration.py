from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from aegis.models.exploration import ExpertWarmup


def _td(b=64):
    return TensorDict(
        {"action": torch.full((b, 1), -1.0), "expert_action": torch.full((b, 1), 0.5)}, [b]
    )


def test_warmup_replaces_action_then_passes_through():
    torch.manual_seed(0)
    w = ExpertWarmup(frames=10, sigma=0.1)
    out = w(_td())
    assert (out["action"] - 0.5).abs().mean() < 0.15 and (out["action"] <= 1).all()
    assert out["demo"].shape == (64, 1) and out["demo"].all()
    w.step(10)
    assert not w.active
    out = w(_td())
    assert (out["action"] == -1.0).all() and not out["demo"].any()


def test_warmup_counter_survives_state_dict():
    w = ExpertWarmup(frames=10)
    w.step(7)
    w2 = ExpertWarmup(frames=10)
    w2.load_state_dict(w.state_dict())
    assert int(w2.seen) == 7 and w2.active
    w2.step(3)
    assert not w2.active


def test_warmup_without_expert_key_says_how_to_get_it():
    w = ExpertWarmup(frames=5)
    with pytest.raises(KeyError, match="expert=True"):
        w(TensorDict({"action": torch.zeros(2, 1)}, [2]))
    with pytest.raises(ValueError, match="frames"):
        ExpertWarmup(frames=-1)


def test_constant_warmup_holds_its_action_then_passes_through():
    from aegis.models.exploration import ConstantWarmup

    w = ConstantWarmup(frames=5, value=0.5, sigma=0.0)
    out = w(TensorDict({"action": torch.full((8, 1), -1.0)}, [8]))
    assert (out["action"] == 0.5).all() and out["demo"].all()
    w.step(5)
    out = w(TensorDict({"action": torch.full((8, 1), -1.0)}, [8]))
    assert (out["action"] == -1.0).all() and not out["demo"].any()
    with pytest.raises(ValueError, match=r"value must be in \[-1, 1\]"):
        ConstantWarmup(frames=5, value=2.0)


def test_acceleration_noise_is_mean_zero_in_acceleration_not_in_action():
    """Action noise around a = 0 brakes on average (brake 8 m/s², throttle 3); noise added
    to the commanded acceleration does not."""
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import AdditiveGaussianModule

    from aegis.models.exploration import AccelerationGaussianModule

    spec = Bounded(-1.0, 1.0, (1,))
    kw = {"spec": spec, "sigma_init": 0.5, "sigma_end": 0.05, "annealing_num_steps": 10}

    def accel(module) -> float:
        torch.manual_seed(0)
        with set_exploration_type(ExplorationType.RANDOM):
            a = module(TensorDict({"action": torch.zeros(50_000, 1)}, [50_000]))["action"]
        assert a.abs().max() <= 1.0
        return float(torch.where(a >= 0, 3.0 * a, 8.0 * a).mean())

    assert accel(AdditiveGaussianModule(**kw)) < -0.8  # ≈ −(8 − 3)·0.5/√(2π) = −1.0
    assert abs(accel(AccelerationGaussianModule(throttle=3.0, brake=8.0, **kw))) < 0.05
    m = AccelerationGaussianModule(throttle=3.0, brake=8.0, **kw)
    m.step(10)
    assert float(m.sigma) == pytest.approx(0.05, abs=1e-6)  # TorchRL's annealing, unchanged


def _ou_rollout(module, *, streams: int, steps: int, seed: int = 0) -> torch.Tensor:
    """Actions of ``streams`` parallel episodes of ``steps`` decisions around a = 0."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(seed)
    td = TensorDict({}, [streams])
    out = []
    with set_exploration_type(ExplorationType.RANDOM):
        for t in range(steps):
            td.set("action", torch.zeros(streams, 1))
            td.set("step_count", torch.full((streams, 1), t, dtype=torch.int64))
            out.append(module(td)["action"].clone())
    return torch.stack(out, 1)[..., 0]  # (streams, steps)


def test_ou_noise_has_its_stationary_std_and_correlation_and_restarts_each_episode():
    """Per decision x ← (1 − θ)x + sε with the std of x settling at sigma: a lag-1
    correlation of 1 − θ (i.i.d. noise: 0), and x = s·ε at an episode's first decision."""
    from torchrl.data import Bounded

    from aegis.models.exploration import OUExploration

    kw = {"spec": Bounded(-1.0, 1.0, (1,)), "annealing_num_steps": 10, "theta": 0.15}
    m = OUExploration(sigma_init=0.2, sigma_end=0.02, **kw)
    a = _ou_rollout(m, streams=4000, steps=60)
    late = a[:, 40:]
    assert float(late.std()) == pytest.approx(0.2, rel=0.05)
    lag1 = torch.corrcoef(torch.stack([late[:, :-1].reshape(-1), late[:, 1:].reshape(-1)]))[0, 1]
    assert float(lag1) == pytest.approx(0.85, abs=0.03)
    first = float(a[:, 0].std())
    assert first == pytest.approx(0.2 * (2 * 0.15 - 0.15**2) ** 0.5, rel=0.06)
    # a new episode (step_count 0 again) starts the process from zero, not where it was
    again = _ou_rollout(m, streams=4000, steps=1, seed=1)
    assert float(again.std()) == pytest.approx(first, rel=0.06)
    m.step(10)
    assert m.sigma == pytest.approx(0.02, abs=1e-6)


def test_ou_noise_on_the_acceleration_is_mean_zero_there_and_off_when_evaluating():
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from aegis.models.exploration import OUExploration

    m = OUExploration(
        spec=Bounded(-1.0, 1.0, (1,)),
        sigma_init=0.3,
        sigma_end=0.3,
        annealing_num_steps=10,
        theta=0.15,
        throttle=3.0,
        brake=8.0,
    )
    a = _ou_rollout(m, streams=4000, steps=40)
    assert a.abs().max() <= 1.0
    acc = torch.where(a >= 0, 3.0 * a, 8.0 * a)
    assert abs(float(acc[:, 20:].mean())) < 0.05  # m/s²
    assert float(acc[:, 20:].std()) == pytest.approx(0.9, rel=0.1)  # 0.3 throttle units
    td = TensorDict({"action": torch.full((3, 1), 0.25), "step_count": torch.zeros(3, 1)}, [3])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(m(td)["action"], torch.full((3, 1), 0.25))
    with pytest.raises(ValueError, match="theta must be in"):
        OUExploration(spec=m.spec, sigma_init=0.3, sigma_end=0.1, annealing_num_steps=1, theta=0)
    with pytest.raises(ValueError, match="both throttle and brake"):
        OUExploration(
            spec=m.spec, sigma_init=0.3, sigma_end=0.1, annealing_num_steps=1, theta=0.1, brake=8
        )


def test_noise_warmup_drives_the_exploration_noise_around_a_zero_action():
    """collector.warmup: noise — while warming up the actor's action is replaced by 0 and
    the exploration noise (here OU on the acceleration) moves it; afterwards the actor's
    own action gets the noise. The logged sigma is the noise module's."""
    from torchrl.data import Bounded

    from aegis.build import exploration_noise, make_td3_modules, module_warmup
    from aegis.config import load_config
    from aegis.models.exploration import ConstantWarmup, OUExploration

    over = [
        ("method", "vanilla"),
        ("exploration.process", "ou"),
        ("collector.warmup", "noise"),
        ("collector.init_random_frames", "3"),
    ]
    cfg = load_config("td3", scenario="left_turn", overrides=over)
    assert module_warmup(cfg)
    _, _, explore = make_td3_modules(cfg, Bounded(-1.0, 1.0, (1,)))
    kinds = [type(m) for m in explore.module[1:]]
    assert kinds == [ConstantWarmup, OUExploration]
    noise = exploration_noise(explore)
    assert noise.limits == {"throttle": 3.0, "brake": 8.0} and noise.sigma == 0.5
    warm = explore.module[1]
    # the actor's action is overwritten while warming up, untouched after
    td = TensorDict({"action": torch.full((4, 1), -1.0)}, [4])
    assert torch.equal(warm(td.clone())["action"], torch.zeros(4, 1))
    warm.step(3)
    assert torch.equal(warm(td.clone())["action"], td["action"])
