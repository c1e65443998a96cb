from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from aegis.trainers.shaping import shape_progress


def _episode(travelled, terminated_last=True):
    d = torch.tensor(travelled, dtype=torch.float32)[:, None]
    t = len(travelled) - 1
    term = torch.zeros(t, 1, dtype=torch.bool)
    term[-1] = terminated_last
    return TensorDict(
        {
            "travelled": d[:-1],
            "next": {"travelled": d[1:], "reward": torch.zeros(t, 1), "terminated": term},
        },
        [t],
    )


def test_shaping_by_hand_and_terminal_potential_is_zero():
    b = shape_progress(_episode([0.0, 2.0, 5.0]), gamma=0.9, weight=0.5)
    # F = γ·Φ(s') − Φ(s): 0.9·1.0 − 0 ; the last s' is terminal: 0 − 0.5·2
    torch.testing.assert_close(b["next", "reward"][:, 0], torch.tensor([0.9, -1.0]))


def test_shaping_changes_no_ranking_it_telescopes():
    # undiscounted, a terminated episode's shaping sums to −Φ(s0) = 0 whatever the path
    for path in ([0.0, 1.0, 3.0, 9.0], [0.0, 0.0, 0.5, 0.5, 0.6]):
        b = shape_progress(_episode(path), gamma=1.0, weight=2.0)
        assert b["next", "reward"].sum().item() == pytest.approx(0.0, abs=1e-6)


def test_zero_weight_is_identity_and_negative_raises():
    b = _episode([0.0, 1.0])
    assert shape_progress(b, gamma=0.9, weight=0.0)["next", "reward"].abs().sum() == 0
    with pytest.raises(ValueError, match="weight"):
        shape_progress(b, gamma=0.9, weight=-1.0)


def test_ppo_advantages_read_the_shaped_reward():
    """PPO's GAE sees the shaped reward: with a zero value, the advantage is the
    (γλ)-discounted sum of the rewards ahead, here of F alone (the printed reward is 0)."""
    from tensordict.nn import TensorDictModule
    from torchrl.objectives.value import GAE

    from aegis.trainers.ppo import advantages

    value = TensorDictModule(
        torch.nn.Linear(1, 1, bias=False), in_keys=["travelled"], out_keys=["state_value"]
    )
    torch.nn.init.zeros_(value.module.weight)
    gamma, lmbda = 0.9, 0.5
    gae = GAE(gamma=gamma, lmbda=lmbda, value_network=value)
    for weight, want in ((0.0, [0.0, 0.0]), (0.5, [0.9 + gamma * lmbda * -1.0, -1.0])):
        b = _episode([0.0, 2.0, 5.0])
        b["next", "done"] = b["next", "terminated"].clone()
        advantages(b, gae, gamma=gamma, shaping=weight)
        torch.testing.assert_close(b["advantage"][:, 0], torch.tensor(want))
