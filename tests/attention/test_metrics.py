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
    assert M.sim(p, q) == pytest.approx(0.25 + 0.5)
    assert M.kl(q, q) == pytest.approx(0.0, abs=1e-9)


def test_nss_by_hand():
    s = np.array([[0.0, 1.0], [2.0, 3.0]])
    fix = np.array([[0, 0], [0, 1]])
    z = (s - s.mean()) / s.std(ddof=1)
    assert M.nss(s, fix) == pytest.approx(z[1, 1])


def test_information_gain_bits_per_fixation():
    s = np.array([[3.0, 1.0]])  # → [0.75, 0.25]
    base = np.array([[1.0, 1.0]])  # → [0.5, 0.5]
    fix = np.array([[1, 0]])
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
