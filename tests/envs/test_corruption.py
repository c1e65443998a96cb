"""Noisier masks: seeded, level 0 is the identity, each corruption does what it says."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from aegis.envs import classes as C
from aegis.envs.corruption import CONFUSABLE, MaskCorruption, corrupt


def _frame() -> np.ndarray:
    f = np.full((45, 80), C.ROAD, dtype=np.uint8)
    f[:15] = C.SKY
    f[20:30, 30:50] = C.CAR
    return f


def test_level_zero_is_identity_and_seeds_repeat():
    f = _frame()
    assert np.array_equal(corrupt(f, 0.0, np.random.default_rng(0)), f)
    a = corrupt(f, 0.3, np.random.default_rng(5))
    b = corrupt(f, 0.3, np.random.default_rng(5))
    assert np.array_equal(a, b) and not np.array_equal(a, f)


def test_changes_grow_with_the_level_and_stay_plausible():
    f = _frame()
    changed = [(corrupt(f, lv, np.random.default_rng(1)) != f).mean() for lv in (0.1, 0.3, 0.6)]
    assert changed[0] < changed[1] < changed[2]
    out = corrupt(f, 0.6, np.random.default_rng(2))
    new = out[out != f]
    allowed = {C.UNLABELED, C.ROAD, C.SKY, C.CAR, *CONFUSABLE.values()}
    assert set(np.unique(new)) <= allowed  # a neighbour's class, a confusable one, or unlabeled
    assert (out == C.TRUCK).any() and (out == C.UNLABELED).any()


def test_transform_corrupts_every_camera_frame_and_validates():
    t = MaskCorruption(level=0.4, seed=0).to("cpu")  # a Module: must survive .to()
    px = torch.from_numpy(np.stack([_frame()] * 3))
    td = t(TensorDict({"pixels": px.clone()}, []))
    assert td["pixels"].dtype == torch.uint8 and td["pixels"].shape == px.shape
    assert all((td["pixels"][i] != px[i]).any() for i in range(3))
    with pytest.raises(ValueError, match="level"):
        MaskCorruption(level=1.5)
