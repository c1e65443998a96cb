"""Saliency metrics after the MIT saliency benchmark (Bylinskii et al., TPAMI 2019).

Every metric is ``metric(prediction, reference)`` like the MIT code's
``(saliencyMap, fixationMap)``; maps are ``(..., H, W)`` (batched over leading dims), numpy
or torch (the result has the input's type). ``cc``, ``kl``, ``sim`` compare with a
continuous reference map; ``nss``, ``information_gain`` and ``auc_judd`` with a *binary
fixation map*. ``information_gain`` is in bits per fixation against a ``baseline`` map.

Normalisation follows the benchmark's MATLAB code (``code_forMetrics``) exactly: ``cc`` and
``nss`` z-score each map, ``kl`` sum-normalises, ``sim`` and ``information_gain`` first
min-max normalise each map to [0, 1] and then sum-normalise, so a constant floor under a map
does not raise its score. As in MATLAB, a constant non-zero map has no min-max normalisation
(0/0) and gives NaN for ``sim`` and ``information_gain``; an all-zero map stays zero in ``sim``.
"""

from __future__ import annotations

import numpy as np
import torch

EPS = float(np.finfo(np.float64).eps)  # MATLAB eps


def _t(x) -> tuple[torch.Tensor, bool]:
    if isinstance(x, np.ndarray):
        return torch.from_numpy(x).double(), True
    return x.double(), False


def _out(v: torch.Tensor, was_np: bool):
    return v.numpy() if was_np else v


def _flat(x: torch.Tensor) -> torch.Tensor:
    return x.reshape(*x.shape[:-2], -1)


def _sum1(x: torch.Tensor) -> torch.Tensor:
    """Sum to 1 per map; an all-zero map stays zero (MATLAB's ``if any(map)``)."""
    total = x.sum(-1, keepdim=True)
    return torch.where(total == 0, x, x / total)


def _minmax(x: torch.Tensor) -> torch.Tensor:
    """``(x − min) / (max − min)`` per map (NaN where the map is constant, as in MATLAB)."""
    lo, hi = x.amin(-1, keepdim=True), x.amax(-1, keepdim=True)
    return (x - lo) / (hi - lo)


def _z(x: torch.Tensor) -> torch.Tensor:
    return (x - x.mean(-1, keepdim=True)) / (x.std(-1, keepdim=True, unbiased=True) + EPS)


def cc(prediction, reference):
    """Pearson's correlation of the z-scored maps."""
    p, was = _t(prediction)
    q, _ = _t(reference)
    p, q = _z(_flat(p)), _z(_flat(q))
    n = p.shape[-1]
    return _out((p * q).sum(-1) / (n - 1), was)


def kl(prediction, reference):
    """KL divergence ``Σ Q · log(ε + Q / (P + ε))`` with ``Q`` the reference [nats]."""
    p, was = _t(prediction)
    q, _ = _t(reference)
    p, q = _sum1(_flat(p)), _sum1(_flat(q))
    return _out((q * torch.log(EPS + q / (p + EPS))).sum(-1), was)


def _sim_normalise(x: torch.Tensor) -> torch.Tensor:
    """MIT ``similarity.m``: min-max, then sum to 1 — unless the map is all zero."""
    zero = (x == 0).all(-1, keepdim=True)
    return torch.where(zero, x, _sum1(_minmax(x)))


def sim(prediction, reference):
    """Histogram intersection ``Σ min(P, Q)`` of the min-max- then sum-normalised maps."""
    p, was = _t(prediction)
    q, _ = _t(reference)
    p, q = _sim_normalise(_flat(p)), _sim_normalise(_flat(q))
    return _out(torch.minimum(p, q).sum(-1), was)


def nss(prediction, fixations):
    """Mean z-scored saliency at the fixated pixels (binary fixation map)."""
    p, was = _t(prediction)
    f, _ = _t(fixations)
    p, f = _z(_flat(p)), (_flat(f) > 0).double()
    return _out((p * f).sum(-1) / f.sum(-1).clamp_min(1), was)


def information_gain(prediction, fixations, baseline):
    """Bits per fixation gained over ``baseline`` (MIT ``InfoGain``): both maps min-max,
    then sum-normalised; ``mean over fixations of log2(ε + P) − log2(ε + B)``."""
    p, was = _t(prediction)
    f, _ = _t(fixations)
    b, _ = _t(baseline)
    p, b = _flat(p), _flat(b).expand_as(_flat(p))
    p, b = _minmax(p), _minmax(b)
    p, b = p / p.sum(-1, keepdim=True), b / b.sum(-1, keepdim=True)
    f = (_flat(f) > 0).double()
    gain = (torch.log2(EPS + p) - torch.log2(EPS + b)) * f
    return _out(gain.sum(-1) / f.sum(-1).clamp_min(1), was)


def auc_judd(prediction, fixations):
    """AUC with thresholds at the saliency values of the fixated pixels (Judd et al.)."""
    p, was = _t(prediction)
    f, _ = _t(fixations)
    p, f = _flat(p), _flat(f) > 0
    lead = p.shape[:-1]
    p2, f2 = p.reshape(-1, p.shape[-1]), f.reshape(-1, f.shape[-1])
    out = torch.empty(p2.shape[0], dtype=torch.float64)
    for i in range(p2.shape[0]):
        s = (
            p2[i]
            + torch.rand(
                p2.shape[1], dtype=torch.float64, generator=torch.Generator().manual_seed(0)
            )
            * 1e-7
        )
        s = (s - s.min()) / (s.max() - s.min() + EPS)
        fix = s[f2[i]]
        n_fix, n_pix = fix.numel(), s.numel()
        if n_fix == 0:
            out[i] = float("nan")
            continue
        th = torch.sort(fix, descending=True).values
        above = (s[None, :] >= th[:, None]).sum(1).double()
        tp = torch.arange(1, n_fix + 1, dtype=torch.float64) / n_fix
        fp = (above - torch.arange(1, n_fix + 1, dtype=torch.float64)) / (n_pix - n_fix)
        tp = torch.cat([torch.zeros(1), tp, torch.ones(1)])
        fp = torch.cat([torch.zeros(1), fp, torch.ones(1)])
        out[i] = torch.trapezoid(tp, fp)
    return _out(out.reshape(lead), was)


METRICS = {"cc": cc, "kl": kl, "sim": sim, "nss": nss, "ig": information_gain, "auc_judd": auc_judd}
