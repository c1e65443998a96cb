"""``env.timing_curriculum``: PPO scales a DOS hidden actor's timing over the first frames of
training; ``env.timing_draw``: each training reset draws the scale; every evaluation drives
the scenario's own timing."""

from __future__ import annotations

import pytest

from aegis.config import load_config
from aegis.trainers.ppo import PPO


def _cfg(*overrides: tuple[str, str]) -> dict:
    """DOS1's PPO config with no timing draw of its own (``ppo_dos.yaml`` draws one), then
    ``overrides``."""
    base = [("env.timing_draw", "null")]
    return load_config(
        "ppo", scenario="dos1", overrides=[*base, *overrides, ("network.hidden", "32")]
    )


def _scale(scenario) -> float:
    """The timing scale of the episode just reset: its timing over its case's own."""
    return scenario.params["timing"] / scenario.cases[scenario.active_case]["timing"]


def test_the_curriculum_rises_linearly_and_evaluations_use_the_own_timing(tmp_path):
    algo = PPO(_cfg(("env.timing_curriculum", "[0.5, 1000]")))
    scenario = algo.env.base_env.scenario
    try:
        algo.start(0, None, tmp_path)
        assert scenario.timing_scale == 0.5
        algo.env.reset()
        own = scenario.cases[scenario.active_case]["timing"]
        assert scenario.params["timing"] == pytest.approx(0.5 * own)
        algo.after_batch(500)
        assert scenario.timing_scale == pytest.approx(0.75)
        with algo.evaluation():
            assert scenario.timing_scale == 1.0
            algo.env.reset()
            own = scenario.cases[scenario.active_case]["timing"]
            assert scenario.params["timing"] == own
        assert scenario.timing_scale == pytest.approx(0.75)  # collection goes on where it was
        algo.after_batch(5000)
        assert scenario.timing_scale == 1.0
        # a resumed run starts at its frames' scale
        algo.start(250, None, tmp_path)
        assert scenario.timing_scale == pytest.approx(0.625)
    finally:
        algo.env.close()


def test_without_a_curriculum_the_timing_is_the_scenarios(tmp_path):
    algo = PPO(_cfg())
    try:
        algo.start(0, None, tmp_path)
        algo.after_batch(500)
        assert algo.env.base_env.scenario.timing_scale == 1.0
    finally:
        algo.env.close()


def test_the_draw_varies_per_reset_within_its_range_and_evaluations_use_the_own_timing(tmp_path):
    algo = PPO(_cfg(("env.timing_draw", "[0.5, 0.9]")))
    scenario = algo.env.base_env.scenario
    try:
        algo.start(0, None, tmp_path)
        drawn = []
        for _ in range(6):
            algo.env.reset()
            drawn.append(_scale(scenario))
        assert all(0.5 <= d <= 0.9 for d in drawn) and len(set(drawn)) == 6, drawn
        with algo.evaluation():
            algo.env.reset()
            own = scenario.cases[scenario.active_case]["timing"]
            assert scenario.params["timing"] == own
        algo.after_batch(500)  # the draw is not a ramp: the range stays
        assert scenario.timing_range == (0.5, 0.9)
        algo.env.reset()
        assert 0.5 <= _scale(scenario) <= 0.9
    finally:
        algo.env.close()


def test_the_draw_is_the_seeds():
    """Same seed, same draws (the episode generator draws them)."""
    seen = []
    for _ in range(2):
        algo = PPO(_cfg(("env.timing_draw", "[0.5, 1.0]")))
        try:
            algo.env.base_env.scenario.timing_range = (0.5, 1.0)
            algo.env.set_seed(7)
            draws = []
            for _ in range(3):
                algo.env.reset()
                draws.append(_scale(algo.env.base_env.scenario))
            seen.append(draws)
        finally:
            algo.env.close()
    assert seen[0] == seen[1]


@pytest.mark.parametrize(
    "overrides,match",
    [
        ([("env.timing_curriculum", "[0.0, 1000]")], r"start in \(0, 1\]"),
        ([("env.timing_curriculum", "[0.5]")], r"start in \(0, 1\]"),
        ([("env.timing_curriculum", "[0.5, 0]")], "frames > 0"),
        ([("env.timing_curriculum", "[0.5, 1000]"), ("collector.workers", "2")], "workers: 1"),
        ([("env.timing_draw", "[0.9, 0.5]")], r"0 < lo <= hi <= 1"),
        ([("env.timing_draw", "[0.0, 0.5]")], r"0 < lo <= hi <= 1"),
        ([("env.timing_draw", "[0.5, 1.2]")], r"0 < lo <= hi <= 1"),
        ([("env.timing_draw", "[0.5, 1.0]"), ("collector.workers", "2")], "workers: 1"),
        (
            [("env.timing_draw", "[0.5, 1.0]"), ("env.timing_curriculum", "[0.5, 1000]")],
            "set one",
        ),
    ],
)
def test_a_bad_curriculum_is_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        _cfg(*overrides)


def test_the_curriculum_is_for_dos_scenarios_only():
    over = [("env.timing_curriculum", "[0.5, 1000]")]
    with pytest.raises(ValueError, match=r"DOS scenario's hidden actor .*dos1"):
        load_config("ppo", scenario="left_turn", overrides=over)
    with pytest.raises(ValueError, match=r"timing_draw times a DOS scenario's hidden actor"):
        load_config("ppo", scenario="left_turn", overrides=[("env.timing_draw", "[0.5, 1.0]")])
