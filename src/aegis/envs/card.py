"""The difficulty card's drives and the honesty properties every town must have.

:func:`drive` runs simple drivers — constant throttles, full brake, the scripted driver
(privileged state), for DOS the same driver counting only what the cameras showed, and the
pixel-only reference driver — through a scenario in one or more towns, and
:func:`honesty_failures` says which of the benchmark's properties a card row breaks:

- every constant throttle of 0.3 or more collides in at least :data:`MIN_BLIND_CRASH` of the
  episodes (blind driving fails);
- the scripted driver reaches the goal in at least :data:`MIN_SCRIPTED_SUCCESS` of them;
- full brake never collides and never reaches the goal;
- the scripted driver's mean return is the highest of the constant drivers' and full brake's;
- DOS: the hidden actor is not visible at the first frame and becomes visible before it
  reaches the conflict point, for the scripted driver, in every episode.

libsumo is one simulation per process: call :func:`drive` in a worker process per scenario
(``benchmarks/scenario_card.py`` does, with ``--towns train test`` or ``--drawn 20``).
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence

import numpy as np

from aegis.envs.core import DrivingCore
from aegis.envs.pixel_driver import PixelDriver
from aegis.envs.scenarios import make_scenario, scenario_class
from aegis.envs.scenarios.dos_common import EVAL_CASES

POLICIES = ("1.0", "0.6", "0.3", "0.0", "-1", "expert", "seen", "pixels")
BLIND = ("1.0", "0.6", "0.3")
MIN_BLIND_CRASH = 0.6
MIN_SCRIPTED_SUCCESS = 0.9


def runs_for(
    scenario: str, towns: Sequence[str | int], *, episodes: int
) -> list[tuple[str | int, int | None, int]]:
    """(town, case, seed) of every episode: a named town runs ``episodes`` seeds (DOS: its 20
    evaluation cases); a list of drawn towns runs one episode each (DOS: the k-th town
    drives evaluation case ``5 + k mod 20``)."""
    dos = scenario_class(scenario).n_cases > 0
    out: list[tuple[str | int, int | None, int]] = []
    for k, town in enumerate(towns):
        if isinstance(town, str):
            out += (
                [(town, c, 0) for c in EVAL_CASES]
                if dos
                else [(town, None, s) for s in range(episodes)]
            )
        else:
            out.append((town, EVAL_CASES[k % len(EVAL_CASES)] if dos else None, 0 if dos else k))
    return out


def drive(
    scenario: str,
    towns: Sequence[str | int],
    *,
    policies: Sequence[str] = POLICIES,
    episodes: int = 10,
) -> dict[str, dict]:
    """One card row per policy: success / collision rates, mean return, the hidden actor's
    warning time [s] (DOS) and, for honesty, in how many episodes it was visible at the first
    frame (``visible_at_start``) and seen before it reached the conflict point (``seen``)."""
    runs = runs_for(scenario, towns, episodes=episodes)
    out = {
        p: {"goal": [], "collision": [], "return": [], "warning": [], "at_start": 0, "reached": 0}
        for p in policies
    }
    by_town: dict[str | int, list[tuple[int | None, int]]] = {}
    for town, case, seed in runs:
        by_town.setdefault(town, []).append((case, seed))
    for town, episodes_here in by_town.items():
        sc = make_scenario(scenario, town=town)
        dos = sc.n_cases > 0
        core = DrivingCore(sc, instance=True)
        try:
            for pol in policies:
                if pol == "seen" and not dos:
                    continue
                driver = PixelDriver(scenario, core.cameras) if pol == "pixels" else None
                for case, seed in episodes_here:
                    if dos:
                        sc.case = case
                    _episode(core, sc, pol, driver, seed, out[pol], dos)
        finally:
            core.close()
    rows = {}
    for pol, o in out.items():
        if not o["goal"]:
            continue
        rows[pol] = {
            "success": float(np.mean(o["goal"])),
            "collision": float(np.mean(o["collision"])),
            "return": float(np.mean(o["return"])),
            "n": len(o["goal"]),
            "warning": statistics.median(o["warning"]) if o["warning"] else None,
            "seen": len(o["warning"]),
            "visible_at_start": o["at_start"],
            "reached": o["reached"],
        }
    return rows


def _episode(core, sc, pol: str, driver, seed: int, out: dict, dos: bool) -> None:
    obs, _ = core.reset(seed)
    if driver is not None:
        driver.reset()
    total, seen_at, first = 0.0, None, True
    while True:
        if dos and first:
            first = False
            if _hidden_visible(core, sc, obs):
                out["at_start"] += 1
        if pol == "expert":
            a = core.expert_action()
        elif pol == "seen":
            a = core.expert_action(seen_only=True)
        elif driver is not None:
            a = driver.act(obs["pixels"])
        else:
            a = float(pol)
        obs, r, term, trunc, info = core.step(a)
        total += r
        if dos and seen_at is None and _hidden_visible(core, sc, obs):
            seen_at = core.sim.time
        if term or trunc:
            break
    out["goal"].append(bool(info["goal"]))
    out["collision"].append(bool(info["collision"]))
    out["return"].append(total)
    reached = sc.hidden.reached_at if dos else None
    out["reached"] += reached is not None
    if seen_at is not None and reached is not None:
        out["warning"].append(reached - seen_at)


def _hidden_visible(core, sc, obs) -> bool:
    actors = core.world.actors
    if sc.hidden_id not in actors.ids:
        return False
    inst = actors.inst[actors.index(sc.hidden_id)]
    return bool(np.any(obs["instance"] == inst))


def honesty_failures(rows: dict[str, dict], *, dos: bool) -> list[str]:
    """The honesty properties (module docstring) that a card's rows break, one line each."""
    bad = []
    for pol in BLIND:
        if pol in rows and rows[pol]["collision"] < MIN_BLIND_CRASH:
            c = rows[pol]["collision"]
            bad.append(f"constant {pol} collides in {c:.2f} < {MIN_BLIND_CRASH}")
    ex = rows.get("expert")
    if ex is not None:
        if ex["success"] < MIN_SCRIPTED_SUCCESS:
            s = ex["success"]
            bad.append(f"scripted driver succeeds in {s:.2f} < {MIN_SCRIPTED_SUCCESS}")
        others = [p for p in (*BLIND, "0.0", "-1") if p in rows]
        beaten = [p for p in others if rows[p]["return"] >= ex["return"]]
        if beaten:
            bad.append(f"the scripted driver's return {ex['return']:.1f} is not above {beaten}")
        if dos and ex["visible_at_start"]:
            bad.append(f"hidden actor visible at the first frame in {ex['visible_at_start']} runs")
        if dos and ex["seen"] < ex["reached"]:
            bad.append(
                f"hidden actor seen before the conflict in only {ex['seen']}/{ex['reached']} "
                "runs where it got there"
            )
    br = rows.get("-1")
    if br is not None and (br["collision"] > 0 or br["success"] > 0):
        bad.append(f"full brake collides {br['collision']:.2f} / succeeds {br['success']:.2f}")
    return bad
