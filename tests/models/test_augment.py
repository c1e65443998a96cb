"""Random-shift augmentation: integer shifts of class-id frames, the attention target moving
with its frame, and the replay applying it to every sample."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from aegis.attention.tokens import TOKEN_OFFSET, TOKEN_STRIDE, grid_shape
from aegis.models.augment import RandomShift, shift_frames, shift_maps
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
