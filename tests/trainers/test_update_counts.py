"""The update loops: TD3's guidance window counts actor updates; PPO's target_kl early stop."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from aegis.trainers.ppo import PPO
from aegis.trainers.td3 import TD3Learner
from tests.losses.test_guidance import CFG, _batch


class _Replay:
    def sample(self):
        return _batch(4)


def _run(n: int, policy_delay: int, train_actor: bool) -> tuple[int, int, int]:
    from torchrl.data import Bounded

    from aegis.build import make_td3_loss, make_td3_modules

    torch.manual_seed(0)
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(CFG, spec)
    loss = make_td3_loss(CFG, actor, critic, spec)
    learner = TD3Learner(
        loss, lr_actor=1e-3, lr_critic=1e-3, lr_decay=1.0, tau=0.01, policy_delay=policy_delay
    )
    soft_steps = []
    step = learner.updater.step
    learner.updater.step = lambda: (soft_steps.append(1), step())
    updates, metrics = learner.update(_Replay(), n, updates=0, train_actor=train_actor)
    assert "losses/q_action_spread" in metrics
    assert ("losses/loss_actor" in metrics) == train_actor
    return updates, int(loss.guidance.updates), len(soft_steps)


def test_guidance_counts_actor_updates_only():
    assert _run(6, 1, True) == (6, 6, 6)
    assert _run(6, 2, True) == (6, 3, 6)  # the actor (and its KL term) every 2nd update
    assert _run(6, 1, False) == (6, 0, 6)  # critic-only warm-up updates
    with pytest.raises(ValueError, match="policy_delay"):
        TD3Learner(None, lr_actor=1, lr_critic=1, lr_decay=1, tau=0.1, policy_delay=0)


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


def test_envs_side_by_side_keep_their_own_returns():
    """An ``(N, T)`` batch from a ParallelEnv: each row's episodes sum that row's rewards."""
    from tensordict import TensorDict

    from aegis.trainers.loop import EpisodeStats

    def batch(rewards, dones):
        shape = (len(rewards), len(rewards[0]), 1)
        nxt = {
            "done": torch.tensor(dones).reshape(shape),
            "reward": torch.tensor(rewards, dtype=torch.float32).reshape(shape),
            "goal": torch.tensor(dones).reshape(shape),
            "collision": torch.zeros(shape, dtype=torch.bool),
            "travelled": torch.zeros(shape),
            "ttc": torch.full(shape, 5.0),
        }
        return TensorDict({"next": nxt}, shape[:2])

    stats = EpisodeStats()
    assert stats.update(batch([[1.0, 1.0], [10.0, 10.0]], [[False, False], [False, True]])) == 1
    assert stats.update(batch([[1.0, 1.0], [10.0, 10.0]], [[False, True], [False, False]])) == 1
    assert [e["return"] for e in stats.recent] == [20.0, 4.0]


def test_action_metrics_describe_the_collected_actions():
    from tensordict import TensorDict

    from aegis.trainers.loop import action_metrics

    a = torch.tensor([-1.0, -1.0, 0.0, 0.5, 1.0]).reshape(5, 1)
    m = action_metrics(TensorDict({"action": a}, [5]))
    assert m["train/action_full_brake"] == pytest.approx(0.4)
    assert m["train/action_full_throttle"] == pytest.approx(0.2)
    assert m["train/action_p50"] == pytest.approx(0.0)
    assert m["train/action_mean"] == pytest.approx(-0.1)


def test_value_metrics_read_how_well_the_value_tracks_its_targets():
    from tensordict import TensorDict

    from aegis.trainers.loop import value_metrics

    t = torch.tensor([-1.0, 0.0, 1.0, 2.0]).reshape(4, 1)

    def ev(v):
        td = TensorDict({"state_value": v, "value_target": t}, [4])
        return value_metrics(td)["train/value_explained_variance"]

    assert ev(t.clone()) == pytest.approx(1.0)  # exact
    assert ev(t + 3.0) == pytest.approx(1.0)  # a constant offset is not variance
    assert ev(torch.zeros_like(t)) == pytest.approx(0.0)  # a constant value explains nothing
    assert ev(-t) == pytest.approx(-3.0)  # anti-correlated: worse than a constant
    m = value_metrics(TensorDict({"state_value": torch.zeros_like(t), "value_target": t}, [4]))
    assert m["train/value_target_mean"] == pytest.approx(0.5)


class _DriftingLoss(torch.nn.Module):
    """A PPO loss stand-in whose approximate KL grows by 0.01 with every call."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.calls = 0

    def forward(self, mb):
        from tensordict import TensorDict

        from aegis.trainers.ppo import _TERMS

        self.calls += 1
        out = {k: (self.w**2).sum() for k in _TERMS}
        return TensorDict({**out, "kl_approx": torch.tensor(0.01 * self.calls)})

    def step(self) -> None:
        pass


def test_ppo_target_kl_stops_the_batch_at_the_first_minibatch_past_it():
    from tensordict import TensorDict

    from aegis.trainers.ppo import ppo_epochs

    batch = TensorDict({"x": torch.zeros(32, 1)}, [32])

    def updates(target_kl):
        loss = _DriftingLoss()
        opt = torch.optim.SGD(loss.parameters(), lr=0.1)
        kw = dict(epochs=3, minibatch=8, max_grad_norm=1.0, target_kl=target_kl)
        return ppo_epochs(loss, opt, batch, **kw)[0], loss.calls

    assert updates(None) == (12, 12)  # 3 epochs × 4 minibatches
    loss = _DriftingLoss()
    opt = torch.optim.SGD(loss.parameters(), lr=0.1)
    _, _, means = ppo_epochs(loss, opt, batch, epochs=1, minibatch=8, max_grad_norm=1.0)
    assert means == {"kl_approx": pytest.approx(0.025)}  # mean of 0.01 … 0.04
    # KL 0.01, 0.02, 0.03 step; 0.04 > 1.5 × 0.02 stops before its step
    assert updates(0.02) == (3, 4)


def test_ppo_lr_schedule_is_linear_in_frames_and_overrides_a_restored_rate():
    """``optim.lr_end``: the rate of a batch collected after ``frames`` frames is linear from
    ``optim.lr`` to ``lr_end`` over ``total_frames`` and stays there past it; a checkpoint's
    rate (Adam's param groups are restored with it) is overwritten at the next batch."""
    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(2))], lr=3e-4)
    algo = SimpleNamespace(lr=3e-4, lr_end=0.0, total_frames=1000, opt=opt)
    rates = []
    for frames in (0, 250, 1000, 2000):
        PPO.apply_lr_schedule(algo, frames)
        rates.append(opt.param_groups[0]["lr"])
    assert rates == pytest.approx([3e-4, 2.25e-4, 0.0, 0.0])
    opt.param_groups[0]["lr"] = 1.0  # as a restored optimiser from another budget
    PPO.apply_lr_schedule(algo, 500)
    assert opt.param_groups[0]["lr"] == pytest.approx(1.5e-4)
    algo.lr_end = None  # constant: the optimiser's rate is left alone
    PPO.apply_lr_schedule(algo, 900)
    assert opt.param_groups[0]["lr"] == pytest.approx(1.5e-4)
