"""FrameStackReplay: stacks rebuilt at sample time equal what CatFrames gave online."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import CatFrames, Compose, EnvBase, StepCounter, TransformedEnv

from aegis.replay import FrameStackReplay
from aegis.trainers.multistep import MultiStepReturns


class _Ticker(EnvBase):
    """Frames that name their moment: every pixel of frame t is t (mod 256); episodes of
    3–9 decisions; two cameras."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_spec = Composite(
            pixels=Bounded(0, 255, (2, 2, 3), dtype=torch.uint8),
            extra=Unbounded((1,)),
        )
        self.action_spec = Bounded(-1.0, 1.0, (1,))
        self.reward_spec = Unbounded((1,))
        self.done_spec = Composite(
            done=Categorical(2, (1,), dtype=torch.bool),
            terminated=Categorical(2, (1,), dtype=torch.bool),
            truncated=Categorical(2, (1,), dtype=torch.bool),
        )
        self.t, self.left = 0, 0
        self._g = torch.Generator().manual_seed(0)

    def _obs(self):
        self.t += 1
        px = torch.full((2, 2, 3), self.t % 256, dtype=torch.uint8)
        px[1] += 100  # the second camera differs from the first
        return {"pixels": px, "extra": torch.full((1,), float(self.t))}

    def _reset(self, td):
        self.left = int(torch.randint(3, 10, (1,), generator=self._g))
        flags = torch.zeros(1, dtype=torch.bool)
        return TensorDict(
            {**self._obs(), "done": flags, "terminated": flags.clone(), "truncated": flags.clone()},
            [],
        )

    def _step(self, td):
        self.left -= 1
        end = torch.tensor([self.left <= 0])
        return TensorDict(
            {
                **self._obs(),
                "reward": torch.ones(1),
                "done": end,
                "terminated": end.clone(),
                "truncated": torch.zeros(1, dtype=bool),
            },
            [],
        )

    def _set_seed(self, seed):
        return seed


def _collected(n_steps: int, frames_per_batch: int = 20):
    env = TransformedEnv(
        _Ticker(),
        Compose(CatFrames(N=3, dim=-3, in_keys=["pixels"], out_keys=["pixels"]), StepCounter()),
    )
    coll = Collector(env, None, frames_per_batch=frames_per_batch, total_frames=120)
    batches = []
    for b in coll:
        batches.append(b if n_steps == 1 else MultiStepReturns(gamma=0.9, n_steps=n_steps)(b))
    coll.shutdown()
    return torch.cat([b.reshape(-1) for b in batches])


KEEP = (("next", "reward"), ("next", "done"), ("next", "terminated"))


@pytest.mark.parametrize("n_steps,keep", [(1, None), (3, None), (3, KEEP)])
def test_sampled_stacks_equal_the_online_stacks(n_steps, keep):
    data = _collected(n_steps)
    rb = FrameStackReplay(size=1000, batch_size=64, frames=3, cameras=2, keep=keep)
    for i in range(0, len(data), 20):
        rb.extend(data[i : i + 20])
    assert len(rb) == len(data)
    # each frame once: the stored entries hold one frame (2 cameras), not a stack of 3
    assert rb.rb.storage[0]["frame"].shape == (2, 2, 3)
    # only what was asked for is stored
    assert ("extra" in rb.rb.storage[0].keys()) == (keep is None)
    seen = set()
    for _ in range(20):
        s = rb.sample()
        want = data[s["index"]]
        torch.testing.assert_close(s["pixels"], want["pixels"])
        torch.testing.assert_close(s["next", "pixels"], want["next", "pixels"])
        torch.testing.assert_close(s["next", "reward"], want["next", "reward"])
        seen.update(s["index"].tolist())
    # episode starts (step 0, padded stacks) are sampled too
    assert any(int(data[i]["step_count"]) == 0 for i in seen)


def test_states_without_next_store_one_frame_and_rebuild_the_stack():
    """PPO's aggregated demonstrations: states, not transitions."""
    data = _collected(1)
    rb = FrameStackReplay(
        size=1000, batch_size=64, frames=3, cameras=2, keep=("extra",), with_next=False
    )
    for i in range(0, len(data), 20):
        rb.extend(data[i : i + 20])
    entry = rb.rb.storage[0]
    assert entry["frame"].shape == (2, 2, 3) and "next" not in entry.keys()
    for _ in range(10):
        s = rb.sample()
        want = data[s["index"]]
        torch.testing.assert_close(s["pixels"], want["pixels"])
        torch.testing.assert_close(s["extra"], want["extra"])
        assert "next" not in s.keys() and "frame" not in s.keys()


def test_wrapped_ring_falls_back_to_own_frame_and_keeps_shapes():
    data = _collected(1)
    rb = FrameStackReplay(size=50, batch_size=32, frames=3, cameras=2)
    for i in range(0, len(data), 20):
        rb.extend(data[i : i + 20])
    s = rb.sample()
    assert s["pixels"].shape == (32, 6, 2, 3) and s["next", "pixels"].shape == (32, 6, 2, 3)
    # every rebuilt frame is one of the entry's own episode's frames: values ≤ the current
    cur = s["pixels"][:, -2:].amax((1, 2, 3))
    assert (s["pixels"].amax((2, 3)) <= cur[:, None]).all()


def test_needs_step_count():
    rb = FrameStackReplay(size=10, batch_size=2, frames=3)
    td = TensorDict(
        {
            "pixels": torch.zeros(4, 3, 2, 2, dtype=torch.uint8),
            "next": {"pixels": torch.zeros(4, 3, 2, 2, dtype=torch.uint8)},
        },
        [4],
    )
    with pytest.raises(KeyError, match="step_count"):
        rb.extend(td)


@pytest.mark.parametrize("old,new", [(200, 400), (60, 150), (150, 60), (120, 120)])
def test_loads_into_another_capacity_keeps_the_newest_entries_and_their_stacks(tmp_path, old, new):
    """A run resumed with another budget: the stored buffer's entries move over oldest first
    (a wrapped ring unrolled), a smaller one keeps the newest, and every stack rebuilt from
    the moved entries equals the one collected online (or, where its past was evicted, the
    entry's own frame, as at an episode start)."""
    data = _collected(3)  # 120 transitions with n-step targets
    rb = FrameStackReplay(size=old, batch_size=32, frames=3, cameras=2)
    for i in range(0, len(data), 20):
        rb.extend(data[i : i + 20])
    rb.dumps(tmp_path / "r")
    back = FrameStackReplay(size=new, batch_size=32, frames=3, cameras=2)
    back.loads(tmp_path / "r")
    held = min(len(data), old, new)
    assert len(back) == held
    order = back.rb.storage[torch.arange(held)]["extra"].reshape(-1)
    torch.testing.assert_close(order, data["extra"][-held:].reshape(-1))  # oldest first
    complete = 0
    for _ in range(10):
        s = back.sample()
        want = data[len(data) - held + s["index"]]
        ok = (s["pixels"] == want["pixels"]).flatten(1).all(1)
        own = (s["pixels"] == want["pixels"][:, -2:].repeat(1, 3, 1, 1)).flatten(1).all(1)
        assert (ok | own).all()
        complete += int(ok.sum())
        torch.testing.assert_close(s["next", "reward"], want["next", "reward"])
    assert complete > 0


def test_loads_names_a_damaged_folder(tmp_path):
    rb = FrameStackReplay(size=10, batch_size=2, frames=3)
    (tmp_path / "r" / "storage").mkdir(parents=True)
    (tmp_path / "r" / "storage" / "meta.json").write_text('{"shape": [1')
    with pytest.raises(ValueError, match=r"replay buffer '.*r' is missing or damaged"):
        rb.loads(tmp_path / "r")
    with pytest.raises(ValueError, match="missing or damaged"):
        rb.loads(tmp_path / "nothing")


def test_buffer_memory_is_resident_from_the_first_extend():
    """The storage's pages are written when it allocates, so RSS does not creep up while
    the buffer fills (the soak's criterion)."""
    status = Path("/proc/self/status")
    if not status.exists():
        pytest.skip("needs /proc")

    def rss_mb() -> float:
        line = next(x for x in status.read_text().splitlines() if x.startswith("VmRSS:"))
        return int(line.split()[1]) / 1024

    px = torch.ones(3, 1, 100, 100, dtype=torch.uint8)
    batch = TensorDict(
        {"pixels": px, "step_count": torch.arange(3)[:, None], ("next", "pixels"): px.clone()},
        [3],
    )
    before = rss_mb()
    rb = FrameStackReplay(size=8_000, batch_size=2, frames=1)  # 8,000 × 20 kB = 160 MB
    rb.extend(batch)
    grown = rss_mb() - before
    assert grown > 120, f"RSS grew {grown:.0f} MB at the first extend, expected ~160"
    assert len(rb) == 3 and int(rb.sample()["pixels"].min()) == 1
