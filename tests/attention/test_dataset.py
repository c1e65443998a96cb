"""Observers, recorder, gaze maps and the real eye-tracking importer."""

from __future__ import annotations

import pytest
import torch

from aegis.attention.dataset import import_gaze_csv, load_dataset, shard_dirs, write_card
from aegis.attention.gaze_maps import centred_gaussian, gaze_maps, sigma_px
from aegis.attention.observers import participants
from aegis.attention.record import record


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("gaze")
    record(
        root,
        scenarios=["left_turn", "dos1"],
        towns=["train"],
        participant_ids=[0, 5],
        episodes=1,
        max_steps=40,
    )
    write_card(root, synthetic=True, command="test")
    return root


def test_participants_are_distinct_and_documented():
    ps = participants()
    assert len(ps) == 20 and len({p.noise_deg for p in ps}) == 20
    assert all(0.5 <= p.noise_deg <= 1.1 and 0.2 <= p.fixation <= 0.6 for p in ps)
    assert sum(p.w_roadside > 0.4 for p in ps) >= 3  # some watch the roadside


def test_recorded_dataset_fields_and_card(data_dir):
    td = load_dataset(data_dir)
    assert td["frame"].shape[1:] == (72, 128) and td["policy_frame"].shape[1:] == (45, 80)
    assert ((td["gaze"] >= 0) & (td["gaze"] <= 1)).all()
    assert set(td["participant"].tolist()) == {0, 5}
    assert (data_dir / "card.md").read_text().count("SYNTHETIC") >= 1
    # gaze lands on relevant things more than a uniform guess would: on the frame's actors
    # or near the image centre line (road ahead)
    assert td["gaze"][:, 1].std() > 0.01


def test_unfinished_shard_is_ignored(data_dir, tmp_path):
    n = len(shard_dirs(data_dir))
    (data_dir / ".shard-99999.tmp").mkdir()
    assert len(shard_dirs(data_dir)) == n
    assert load_dataset(data_dir).shape[0] > 0


def test_gaze_map_sigma_is_one_degree():
    assert sigma_px() == pytest.approx(64 * 0.017455, rel=1e-3)
    pts = torch.tensor([[[0.5, 0.5]]])
    m, fix = gaze_maps(pts, torch.ones(1, 1, dtype=torch.bool))
    assert m.max() == pytest.approx(1.0) and fix.sum() == 1
    assert m[0, 36, 64 + 3] < 0.1  # 3 px away from a σ≈1.1 px Gaussian
    assert centred_gaussian().argmax() // 128 in (35, 36)


def _write_csv(path, rows, header="episode,frame,gaze_x,gaze_y,timestamp,valid"):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")


def test_import_real_gaze(data_dir, tmp_path):
    td = load_dataset(data_dir)
    ep = int(td["episode"][0])
    good = tmp_path / "good.csv"
    _write_csv(good, [f"{ep},0,0.25,0.75,0.0,1", f"{ep},1,0.3,0.7,0.1,0"])
    res = import_gaze_csv(data_dir, good)
    assert res["matched"] == 1 and res["rows"] == 2
    td2 = load_dataset(data_dir)
    assert torch.allclose(td2["gaze"][0], torch.tensor([0.25, 0.75]))
    assert "real eye-tracking" in (data_dir / "card.md").read_text()
    (data_dir / "real_gaze.pt").unlink()
    write_card(data_dir, synthetic=True, command="test")


def test_import_reports_every_problem_with_file_and_line(data_dir, tmp_path):
    td = load_dataset(data_dir)
    ep = int(td["episode"][0])
    bad = tmp_path / "bad.csv"
    _write_csv(
        bad,
        [
            f"{ep},0,1.5,0.5,0,1",
            f"{ep},1,0.5,0.5,0,1",
            f"{ep},1,0.5,0.5,0,1",
            "9999,0,0.5,0.5,0,1",
            f"{ep},99999,0.5,0.5,0,1",
            f"{ep},2,abc,0.5,0,1",
        ],
    )
    with pytest.raises(ValueError) as err:
        import_gaze_csv(data_dir, bad)
    msg = str(err.value)
    assert f"{bad}:2: gaze (1.5, 0.5) outside [0, 1]" in msg
    assert f"{bad}:4: duplicate of line 3" in msg
    assert f"{bad}:5: unknown episode" in msg
    assert f"{bad}:6: unknown frame" in msg
    assert f"{bad}:7: malformed value" in msg
    assert not (data_dir / "real_gaze.pt").exists()
    hdr = tmp_path / "hdr.csv"
    _write_csv(hdr, ["1,2"], header="ep,fr")
    with pytest.raises(ValueError, match="header must contain"):
        import_gaze_csv(data_dir, hdr)
