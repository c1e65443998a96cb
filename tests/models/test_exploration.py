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
