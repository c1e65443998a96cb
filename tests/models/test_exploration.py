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
