"""The TD3 update loop: the guidance window counts actor updates, not critic updates."""

from __future__ import annotations

import pytest
import torch

from aegis.trainers.td3 import _update


class _Guidance:
    def __init__(self) -> None:
        self.steps = 0

    def step(self) -> None:
        self.steps += 1


class _Loss:
    """Just enough of the guided TD3 loss for the update loop."""

    def __init__(self) -> None:
        self.w = torch.nn.Parameter(torch.ones(()))
        self.guidance = _Guidance()

    def value_loss(self, sample):
        q = self.w.detach()
        return (self.w - 2.0) ** 2, {"pred_value": q, "target_value": q}

    def actor_loss(self, sample):
        return self.w**2, {"loss_actor": self.w.detach() ** 2}


class _Replay:
    def sample(self):
        return None


class _Updater:
    def __init__(self) -> None:
        self.steps = 0

    def step(self) -> None:
        self.steps += 1


def _run(n: int, policy_delay: int, train_actor: bool) -> tuple[int, int, int]:
    loss, updater = _Loss(), _Updater()
    opt = torch.optim.SGD([loss.w], lr=0.01)
    updates = _update(
        loss,
        _Replay(),
        opt,
        opt,
        updater,
        n_updates=n,
        policy_delay=policy_delay,
        updates=0,
        metrics={},
        train_actor=train_actor,
    )
    return updates, loss.guidance.steps, updater.steps


def test_guidance_counts_actor_updates_only():
    assert _run(10, 1, True) == (10, 10, 10)
    assert _run(10, 2, True) == (10, 5, 10)  # the actor (and its KL term) every 2nd update
    assert _run(10, 1, False) == (10, 0, 10)  # critic-only warm-up updates


def test_a_cut_episode_does_not_leak_into_the_next_return():
    from tensordict import TensorDict

    from aegis.trainers.loop import EpisodeStats

    def batch(rewards, dones):
        n = len(rewards)
        nxt = {
            "done": torch.tensor(dones).reshape(n, 1),
            "reward": torch.tensor(rewards, dtype=torch.float32).reshape(n, 1),
            "goal": torch.tensor(dones).reshape(n, 1),
            "collision": torch.zeros(n, 1, dtype=torch.bool),
            "travelled": torch.zeros(n, 1),
            "ttc": torch.full((n, 1), 5.0),
        }
        return TensorDict({"next": nxt}, [n])

    stats = EpisodeStats()
    stats.update(batch([5.0, 5.0], [False, False]))  # an episode in flight ...
    stats.cut()  # ... cut by an evaluation (the collector restarts)
    assert stats.update(batch([1.0, 2.0], [False, True])) == 1
    assert stats.summary()["return"] == 3.0


def test_action_metrics_describe_the_collected_actions():
    from tensordict import TensorDict

    from aegis.trainers.loop import action_metrics

    a = torch.tensor([-1.0, -1.0, 0.0, 0.5, 1.0]).reshape(5, 1)
    m = action_metrics(TensorDict({"action": a}, [5]))
    assert m["train/action_full_brake"] == pytest.approx(0.4)
    assert m["train/action_full_throttle"] == pytest.approx(0.2)
    assert m["train/action_p50"] == pytest.approx(0.0)
    assert m["train/action_mean"] == pytest.approx(-0.1)
