"""Sample augmentations: integer shifts of class-id frames, the attention target moving with
its frame; class-id noise matching the evaluation's corruption model; the replay applying them
to every sample."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.transforms import Compose

from aegis.attention.tokens import TOKEN_OFFSET, TOKEN_STRIDE, grid_shape
from aegis.envs import classes as C
from aegis.envs.corruption import CONFUSABLE, corrupt
from aegis.models.augment import (
    ClassNoise,
    RandomShift,
    corrupt_frames,
    sample_augmentation,
    shift_frames,
    shift_maps,
)
from aegis.replay import FrameStackReplay


def test_shift_frames_moves_content_and_repeats_the_border():
    x = torch.arange(5 * 7, dtype=torch.uint8).reshape(1, 1, 5, 7).repeat(2, 3, 1, 1)
    dy, dx = torch.tensor([2, -1]), torch.tensor([-3, 1])
    out = shift_frames(x, dy, dx)
    assert out.dtype == torch.uint8 and out.shape == x.shape
    for b in range(2):
        for i in range(5):
            for j in range(7):
                src = x[b, :, min(max(i + int(dy[b]), 0), 4), min(max(j + int(dx[b]), 0), 6)]
                assert torch.equal(out[b, :, i, j], src)
    # no value is invented: class ids stay class ids
    assert set(out.unique().tolist()) <= set(x.unique().tolist())


def test_a_shift_of_one_cell_moves_the_map_by_one_token():
    m = torch.rand(3, 7, 16)
    c = TOKEN_STRIDE
    out = shift_maps(m, torch.tensor([c, -c, 0]), torch.tensor([0, c, -2 * c]), c)
    torch.testing.assert_close(out[0, :-1], m[0, 1:])
    assert torch.all(out[0, -1] == 0)  # zeros come in at the border
    torch.testing.assert_close(out[1, 1:, :-1], m[1, :-1, 1:])
    torch.testing.assert_close(out[2, :, 2:], m[2, :, :-2])
    half = shift_maps(m[:1], torch.tensor([c // 2]), torch.tensor([0]), c)
    torch.testing.assert_close(half[0, :-1], (m[0, :-1] + m[0, 1:]) / 2)


def test_the_target_follows_its_frame():
    """A marked object in the frame and a map peaked on its token: after the shift, the
    map's peak is on the token whose cell holds the marked pixel."""
    h, w = 45, 80
    gh, gw = grid_shape(h, w)
    torch.manual_seed(0)
    for _ in range(20):
        i, j = int(torch.randint(2, gh - 2, ())), int(torch.randint(2, gw - 2, ()))
        r, col = TOKEN_OFFSET + TOKEN_STRIDE * i + 1, TOKEN_OFFSET + TOKEN_STRIDE * j + 1
        px = torch.zeros(1, 3, h, w, dtype=torch.uint8)
        px[..., r, col] = 7
        att = torch.zeros(1, gh, gw)
        att[0, i, j] = 1.0
        td = TensorDict({"pixels": px, "human_attention": att}, [1])
        out = RandomShift(pad=TOKEN_STRIDE)(td)
        rr, cc = (out["pixels"][0, 0] == 7).nonzero()[0].tolist()
        shifted = out["human_attention"][0]
        # the marked pixel's token (its cell [4i + 7, 4i + 11)); a fractional map shift puts
        # the peak on that token or its neighbour
        ti, tj = (rr - TOKEN_OFFSET) // TOKEN_STRIDE, (cc - TOKEN_OFFSET) // TOKEN_STRIDE
        pi, pj = divmod(int(shifted.argmax()), gw)
        assert abs(pi - ti) <= 1 and abs(pj - tj) <= 1
        assert shifted[ti - 1 : ti + 2, tj - 1 : tj + 2].sum() == pytest.approx(1.0, abs=1e-5)


def test_observation_and_next_get_their_own_offsets():
    torch.manual_seed(1)
    x = torch.randint(0, 12, (256, 3, 45, 80), dtype=torch.uint8)
    td = TensorDict({"pixels": x.clone(), ("next", "pixels"): x.clone()}, [256])
    out = RandomShift(pad=3)(td)
    moved = (out["pixels"] != x).flatten(1).any(1)
    assert 0.8 < moved.float().mean() < 1.0  # 1/49 of the samples draw (0, 0)
    assert not torch.equal(out["pixels"], out["next", "pixels"])


def test_the_replay_applies_it_to_every_sample():
    rb = FrameStackReplay(size=100, batch_size=32, frames=3, transform=RandomShift(pad=4))
    frames = torch.randint(0, 12, (40, 3, 45, 80), dtype=torch.uint8)
    rb.extend(
        TensorDict(
            {
                "pixels": frames,
                ("next", "pixels"): frames,
                "step_count": torch.arange(40)[:, None],
            },
            [40],
        )
    )
    plain = FrameStackReplay(size=100, batch_size=32, frames=3)
    plain.rb = rb.rb  # the same storage, no transform
    torch.manual_seed(3)
    a = rb.sample()
    torch.manual_seed(3)
    b = plain.sample()
    assert torch.equal(a["index"], b["index"])
    assert not torch.equal(a["pixels"], b["pixels"])


@pytest.mark.parametrize("pad", [0, -2, 1.5])
def test_a_bad_pad_is_refused(pad):
    with pytest.raises(ValueError, match="positive integer"):
        RandomShift(pad=pad)


def _scene(n: int, seed: int = 0) -> torch.Tensor:
    """``n`` blocky class-id frames 45×80: regions of road, sidewalk, cars, sky, buildings."""
    g = torch.Generator().manual_seed(seed)
    ids = torch.tensor([C.ROAD, C.SIDEWALK, C.CAR, C.SKY, C.BUILDING, C.POLE], dtype=torch.uint8)
    cells = ids[torch.randint(0, len(ids), (n, 5, 8), generator=g)]
    return cells.repeat_interleave(9, 1).repeat_interleave(10, 2)


def test_class_noise_follows_the_evaluation_corruption_model():
    """Per class of change (a boundary pixel moved, a confusable class swapped, a block
    dropped), the batched torch noise changes the same share of pixels as the per-frame
    numpy corruption the evaluation applies."""
    x = _scene(64)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    for level in (0.1, 0.4):
        ours = corrupt_frames(x, level)
        ref = torch.from_numpy(np.stack([corrupt(f, level, rng) for f in x.numpy()]))
        for name, mask in (
            ("dropped", lambda o: o == C.UNLABELED),
            ("confused", lambda o: (o != x) & (o != C.UNLABELED)),
        ):
            a, b = mask(ours).float().mean().item(), mask(ref).float().mean().item()
            assert a == pytest.approx(b, rel=0.25, abs=2e-3), (level, name, a, b)
    assert torch.equal(corrupt_frames(x, 0.0), x)


def test_class_noise_only_writes_ids_a_segmenter_could_confuse():
    x = _scene(16, seed=1)
    torch.manual_seed(1)
    out = corrupt_frames(x, 1.0)
    assert out.dtype == torch.uint8 and out.shape == x.shape
    changed = out != x
    assert changed.any()
    interior = torch.zeros_like(x, dtype=torch.bool)  # pixels with four equal neighbours
    interior[:, 1:-1, 1:-1] = (
        (x[:, 1:-1, 1:-1] == x[:, :-2, 1:-1])
        & (x[:, 1:-1, 1:-1] == x[:, 2:, 1:-1])
        & (x[:, 1:-1, 1:-1] == x[:, 1:-1, :-2])
        & (x[:, 1:-1, 1:-1] == x[:, 1:-1, 2:])
    )
    partner = torch.tensor([CONFUSABLE.get(i, i) for i in range(C.NUM_CLASSES)])[x.long()]
    # inside a region, a pixel is only ever dropped or swapped for its partner
    ok = (out == C.UNLABELED) | (out.long() == partner)
    assert torch.all(ok | ~interior | ~changed)
    # sky and poles have no partner: inside them, only dropout changes anything
    fixed = interior & ((x == C.SKY) | (x == C.POLE))
    assert torch.all((out[fixed] == x[fixed]) | (out[fixed] == C.UNLABELED))


def test_class_noise_corrupts_each_stack_afresh_and_keeps_the_target():
    x = _scene(8).reshape(2, 4, 45, 80)
    att = torch.rand(2, 7, 16)
    td = TensorDict(
        {"pixels": x.clone(), ("next", "pixels"): x.clone(), "human_attention": att.clone()}, [2]
    )
    torch.manual_seed(2)
    out = ClassNoise(level=0.3)(td)
    assert not torch.equal(out["pixels"], x)
    assert not torch.equal(out["pixels"], out["next", "pixels"])
    assert torch.equal(out["human_attention"], att)


def test_the_sample_augmentation_shifts_then_adds_noise():
    assert sample_augmentation(shift=0, class_noise=0.0) is None
    assert isinstance(sample_augmentation(shift=3, class_noise=0.0), Compose)
    both = sample_augmentation(shift=3, class_noise=0.2)
    assert [type(t) for t in both.transforms] == [RandomShift, ClassNoise]
    with pytest.raises(ValueError, match=r"class-noise level must lie in \(0, 1\], got 1\.5"):
        sample_augmentation(shift=0, class_noise=1.5)
