"""Attention statistics of the evaluation against hand computation."""

from __future__ import annotations

import json
import math

import pytest
import torch

from aegis.envs.classes import CAR, NUM_CLASSES, ROAD, SKY
from aegis.eval import attention_stats as A


def test_spatial_entropy_extremes_and_by_hand():
    even = torch.ones(1, 8, 8)
    assert A.spatial_entropy(even).item() == pytest.approx(1.0)
    one = torch.zeros(1, 8, 8)
    one[0, 0, 0] = 1.0
    assert A.spatial_entropy(one).item() == pytest.approx(0.0, abs=1e-9)
    half = torch.zeros(1, 8, 8)  # two blocks of the 4×4 partition, equal mass
    half[0, 0, 0] = half[0, 7, 7] = 1.0
    assert A.spatial_entropy(half).item() == pytest.approx(math.log(2) / math.log(16))


def test_token_classes_and_focus_ratios_by_hand():
    grid = (2, 3)
    pixels = torch.full((1, 1, 45, 80), ROAD, dtype=torch.uint8)
    pixels[0, 0, 7:11, 7:11] = CAR  # token (0, 0)'s cell
    pixels[0, 0, 11:15, 15:17] = SKY  # half of token (1, 2)'s cell
    cls = A.token_classes(pixels, grid, n_cameras=1)
    assert cls.shape == (1, NUM_CLASSES, 2, 3)
    assert cls[0, CAR, 0, 0] == 1.0 and cls[0, SKY, 1, 2] == 0.5 and cls[0, ROAD, 1, 2] == 0.5
    att = torch.tensor([[[0.5, 0.0, 0.0], [0.0, 0.0, 0.3]]])  # two cells above 0.1 of range
    r = A.focus_ratios(att, cls)[0]
    assert r[CAR] == pytest.approx(0.5) and r[SKY] == pytest.approx(0.25)
    assert r[ROAD] == pytest.approx(0.25) and r.sum() == pytest.approx(1.0)
    assert next(iter(A.named_ratios(r[None]))) == "car"


def test_similarity_orders_a_matching_map_first():
    human = torch.zeros(1, 4, 4)
    human[0, 1, 1] = 1.0
    human += 0.01
    near, far = torch.full((1, 4, 4), 0.01), torch.full((1, 4, 4), 0.01)
    near[0, 1, 1], far[0, 3, 3] = 1.0, 1.0
    a, b = A.similarity(near, human), A.similarity(far, human)
    assert a["cc"] > b["cc"] and a["kl"] < b["kl"] and a["sim"] > b["sim"] and a["nss"] > b["nss"]
    assert a["cc"].item() == pytest.approx(1.0)


def test_eval_cli_rejects_what_is_not_a_run(tmp_path, capsys):
    from aegis.eval.__main__ import main

    def run(*args) -> tuple[int, str]:
        with pytest.raises(SystemExit) as exit_:
            main([str(a) for a in args])
        return exit_.value.code, capsys.readouterr().err

    code, err = run(tmp_path)
    assert code == 2 and "config.yaml" in err and "run directory" in err
    (tmp_path / "config.yaml").write_text(json.dumps({"algo": "td3", "env": {}}))
    code, err = run(tmp_path)
    assert code == 2 and "best_actor.pt" in err
    (tmp_path / "best_actor.pt").write_bytes(b"not a checkpoint")
    code, err = run(tmp_path)
    assert code == 2 and "best_actor.pt" in err and "corrupt" in err
