"""Saliency metrics against hand computation (MIT saliency benchmark definitions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from aegis.attention import metrics as M


def test_cc_matches_pearson():
    rng = np.random.default_rng(0)
    a, b = rng.random((6, 5)), rng.random((6, 5))
    assert M.cc(a, b) == pytest.approx(np.corrcoef(a.ravel(), b.ravel())[0, 1])
    assert M.cc(a, a) == pytest.approx(1.0)


def test_kl_and_sim_by_hand():
    p = np.array([[1.0, 1.0]])  # → [0.5, 0.5]
    q = np.array([[1.0, 3.0]])  # reference → [0.25, 0.75]
    want = 0.25 * math.log(0.25 / 0.5) + 0.75 * math.log(0.75 / 0.5)
    assert M.kl(p, q) == pytest.approx(want, rel=1e-6)
    q0 = np.array([[0.0, 1.0, 3.0]])  # min-max keeps a zero-floored map: → [0, .25, .75]
    assert M.sim(np.array([[0.0, 1.0, 1.0]]), q0) == pytest.approx(0.25 + 0.5)
    assert M.kl(q, q) == pytest.approx(0.0, abs=1e-9)


def test_sim_min_max_normalises_a_floor_away():
    # MIT similarity.m: (x − min)/(max − min), then sum to 1, then Σ min
    p = np.array([[2.0, 3.0, 4.0]])  # → [0, .5, 1] → [0, 1/3, 2/3]
    q = np.array([[1.0, 1.0, 5.0]])  # → [0, 0, 1] → [0, 0, 1]
    assert M.sim(p, q) == pytest.approx(2 / 3, abs=1e-12)
    # a constant floor changes nothing (sum-normalising alone would give 0.6 + 0.2 = 0.8)
    assert M.sim(p + 10.0, q) == pytest.approx(2 / 3, abs=1e-12)
    assert M.sim(np.array([[1.0, 1.0, 3.0]]), np.array([[1.0, 3.0, 1.0]])) == pytest.approx(0.0)


def test_sim_zero_and_constant_maps_as_in_matlab():
    zero, flat = np.zeros((1, 3)), np.full((1, 3), 2.0)
    q = np.array([[0.0, 1.0, 3.0]])
    assert M.sim(zero, q) == pytest.approx(0.0)  # a zero map stays zero
    assert math.isnan(M.sim(flat, q))  # constant map: 0/0 in the min-max step


def test_information_gain_min_max_normalises_a_floor_away():
    # MIT InfoGain.m on a 2×2 map with a floor of 1
    s = np.array([[1.0, 2.0], [3.0, 5.0]])  # → [0, .25, .5, 1] / 1.75
    base = np.array([[2.0, 2.0], [4.0, 2.0]])  # → [0, 0, 1, 0]
    fix = np.array([[0, 1], [1, 0]])  # fixations on 2.0 and 3.0
    p = np.array([0.0, 0.25, 0.5, 1.0]) / 1.75
    b = np.array([0.0, 0.0, 1.0, 0.0])
    eps = np.finfo(float).eps
    want = np.mean([np.log2(eps + p[i]) - np.log2(eps + b[i]) for i in (1, 2)])
    assert M.information_gain(s, fix, base) == pytest.approx(want, rel=1e-9)
    # sum-normalising alone would read log2((2/11)/(2/10)) / 2 + log2((3/11)/(4/10)) / 2
    assert M.information_gain(s + 7.0, fix, base) == pytest.approx(want, rel=1e-9)


def test_nss_by_hand():
    s = np.array([[0.0, 1.0], [2.0, 3.0]])
    fix = np.array([[0, 0], [0, 1]])
    z = (s - s.mean()) / s.std(ddof=1)
    assert M.nss(s, fix) == pytest.approx(z[1, 1])


def test_information_gain_bits_per_fixation():
    s = np.array([[0.0, 3.0, 1.0]])  # min-max → [0, 1, 1/3] → [0, .75, .25]
    base = np.array([[0.0, 1.0, 1.0]])  # → [0, .5, .5]
    fix = np.array([[0, 1, 0]])
    assert M.information_gain(s, fix, base) == pytest.approx(math.log2(0.75 / 0.5))
    assert M.information_gain(base, fix, base) == pytest.approx(0.0, abs=1e-9)


def test_auc_judd_perfect_and_chance():
    s = np.zeros((10, 10))
    s[2, 3] = 1.0
    fix = np.zeros((10, 10))
    fix[2, 3] = 1
    assert M.auc_judd(s, fix) == pytest.approx(1.0, abs=1e-3)
    # one fixation with k non-fixated pixels ranked above it: AUC = 1 - k / (2 · 99)
    ranked = np.arange(100, dtype=float).reshape(10, 10)
    fix2 = np.zeros((10, 10))
    fix2.flat[99 - 33] = 1
    assert M.auc_judd(ranked, fix2) == pytest.approx(1 - 33 / (2 * 99), abs=1e-3)


def test_batched_and_torch():
    a, b = torch.rand(4, 3, 8, 8), torch.rand(4, 3, 8, 8)
    for name in ("cc", "kl", "sim"):
        out = M.METRICS[name](a, b)
        assert isinstance(out, torch.Tensor) and out.shape == (4, 3)
        np.testing.assert_allclose(
            out[1, 2].item(), M.METRICS[name](a[1, 2].numpy(), b[1, 2].numpy()), rtol=1e-6
        )
    fix = (torch.rand(4, 8, 8) > 0.9).float()
    fix[:, 0, 0] = 1
    assert M.nss(a[:, 0], fix).shape == (4,)
    assert M.auc_judd(a[:, 0], fix).shape == (4,)
