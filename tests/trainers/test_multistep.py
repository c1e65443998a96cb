from __future__ import annotations

import torch
from tensordict import TensorDict

from aegis.trainers.multistep import MultiStepReturns


def _traj(T=10, end=4):
    td = TensorDict(
        {
            "obs": torch.arange(T).float().unsqueeze(-1),
            "next": {
                "obs": torch.arange(1, T + 1).float().unsqueeze(-1),
                "reward": torch.ones(T, 1),
                "done": torch.zeros(T, 1, dtype=torch.bool),
                "terminated": torch.zeros(T, 1, dtype=torch.bool),
                "truncated": torch.zeros(T, 1, dtype=torch.bool),
            },
        },
        [T],
    )
    td["next", "done"][end] = True
    td["next", "terminated"][end] = True
    return td


def test_window_ending_in_a_terminal_state_does_not_bootstrap():
    out = MultiStepReturns(gamma=0.9, n_steps=3)(_traj())
    # index 2 covers transitions 2, 3, 4 (4 ends the episode): no bootstrap after it
    assert out["next", "obs"][2].item() == 5.0
    assert out["steps_to_next_obs"][2].item() == 3
    torch.testing.assert_close(out["next", "reward"][2], torch.tensor([1 + 0.9 + 0.81]))
    assert out["next", "terminated"][:5].flatten().tolist() == [False, False, True, True, True]
    assert out["next", "done"][:5].flatten().tolist() == [False, False, True, True, True]
    # the next episode is untouched by the previous one's end
    assert not out["next", "terminated"][5:].any()
    assert out["next", "obs"][5].item() == 8.0


def test_batched_time_dimension():
    b = torch.stack([_traj(end=4), _traj(end=7)])
    out = MultiStepReturns(gamma=0.9, n_steps=3)(b)
    assert out["next", "terminated"][0, 2].item() and not out["next", "terminated"][1, 2].item()
    assert out["next", "terminated"][1, 5].item()
