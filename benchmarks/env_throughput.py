"""Environment throughput, side by side in one run (steps/s and ratios).

    python benchmarks/env_throughput.py [--scenario left_turn] [--steps 3000]

Rows: raw libsumo stepping of the same scene (the ceiling), raw libsumo + fetching SUMO's
subscription results of all vehicles and persons (what the env's read starts from), the
rasteriser alone (per 45×80 camera frame), our gymnasium env with rendering, the TorchRL env
(``rollout``, which stacks all steps at the end), a TorchRL ``Collector`` in this process, a
``MultiSyncCollector`` with 2 worker processes, and highway-env ``intersection-v0`` as the
peer reference (if installed: ``pip install -e ".[peers]"``). Rows timed by ``_timeit``
report the best of three runs.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import time

import gymnasium as gym
import libsumo
import numpy as np

import aegis.envs  # noqa: F401
from aegis.envs.core import DrivingCore
from aegis.envs.registration import ENV_IDS
from aegis.envs.scenarios import make_scenario
from aegis.envs.torchrl_env import AegisEnv

REPEAT = 3


def _timeit(fn, n: int) -> float:
    """Steps/s of ``fn(n)``: the best of ``REPEAT`` timed runs after a short warm-up (like
    ``timeit``: the machine's noise only ever slows a run; here it is ±5–15 %)."""
    fn(max(n // 10, 1))
    best = 0.0
    for _ in range(REPEAT):
        t = time.perf_counter()
        fn(n)
        best = max(best, n / (time.perf_counter() - t))
    return best


def raw_libsumo(scenario: str, n: int, *, read: bool) -> float:
    core = DrivingCore(make_scenario(scenario))
    try:
        core.reset(0)

        def run(k: int) -> None:
            for i in range(k):
                if i % 100 == 0:
                    core.reset(i)
                libsumo.simulationStep()
                if read:
                    libsumo.vehicle.getAllSubscriptionResults()
                    libsumo.person.getAllSubscriptionResults()

        return _timeit(run, n)
    finally:
        core.close()


def render_only(scenario: str, n: int) -> tuple[float, int]:
    core = DrivingCore(make_scenario(scenario))
    try:
        core.reset(0)
        for _ in range(30):
            core.step(0.3)
        w = core.world
        rate = _timeit(lambda k: [core.raster.render(w.ego, w.actors) for _ in range(k)], n)
        return rate, len(core.cameras)
    finally:
        core.close()


def gym_env(env_id: str, n: int) -> float:
    env = gym.make(env_id)
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(0)

        def run(k: int) -> None:
            for _ in range(k):
                _, _, term, trunc, _ = env.step(rng.uniform(-0.3, 1.0, size=1).astype(np.float32))
                if term or trunc:
                    env.reset()

        return _timeit(run, n)
    finally:
        env.close()


def torchrl_env(scenario: str, n: int) -> float:
    env = AegisEnv(scenario)
    try:
        env.set_seed(0)
        return _timeit(lambda k: env.rollout(k, break_when_any_done=False), n)
    finally:
        env.close()


def _collector_rate(col, n: int) -> float:
    """Frames/s of a collector after two warm-up batches (start-up, town load excluded)."""
    try:
        it = iter(col)
        next(it)
        next(it)
        t = time.perf_counter()
        frames = 0
        for batch in it:
            frames += batch.numel()
            if frames >= n:
                break
        return frames / (time.perf_counter() - t)
    finally:
        col.shutdown()


def torchrl_single_collector(scenario: str, n: int) -> float:
    """A TorchRL ``Collector`` in this process (preallocated buffers, no final stack)."""
    from torchrl.collectors import Collector

    env = AegisEnv(scenario)
    try:
        return _collector_rate(
            Collector(env, policy=None, frames_per_batch=200, total_frames=n + 400), n
        )
    finally:
        env.close()


def torchrl_collector(scenario: str, n: int, workers: int = 2) -> float:
    from torchrl.collectors import MultiSyncCollector

    make = functools.partial(AegisEnv, scenario)
    return _collector_rate(
        MultiSyncCollector(
            [make] * workers, policy=None, frames_per_batch=200, total_frames=n + 400
        ),
        n,
    )


def highway_intersection(n: int) -> float | None:
    if importlib.util.find_spec("highway_env") is None:
        return None
    import highway_env  # noqa: F401

    env = gym.make("intersection-v0")
    try:
        env.reset(seed=0)

        def run(k: int) -> None:
            for _ in range(k):
                _, _, term, trunc, _ = env.step(env.action_space.sample())
                if term or trunc:
                    env.reset()

        return _timeit(run, n)
    finally:
        env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--no-collector", action="store_true")
    args = p.parse_args()
    env_id = {v: k for k, v in ENV_IDS.items()}[args.scenario]
    n = args.steps
    rows: list[tuple[str, float | None]] = []
    raw = raw_libsumo(args.scenario, n, read=False)
    rows.append(("raw libsumo simulationStep", raw))
    rows.append(("raw libsumo + subscription reads", raw_libsumo(args.scenario, n, read=True)))
    r_rate, n_cam = render_only(args.scenario, n)
    rows.append((f"rasteriser only ({n_cam} camera(s) of 45x80)", r_rate))
    rows.append((f"gymnasium {env_id} (with rendering)", gym_env(env_id, n)))
    rows.append(("TorchRL AegisEnv.rollout (stacks at the end)", torchrl_env(args.scenario, n)))
    rows.append(("TorchRL Collector, in process", torchrl_single_collector(args.scenario, n)))
    if not args.no_collector:
        rows.append(("TorchRL MultiSyncCollector, 2 workers", torchrl_collector(args.scenario, n)))
    rows.append(("highway-env intersection-v0 (peer)", highway_intersection(min(n, 300))))
    print(f"\nscenario {args.scenario}, {n} steps per row\n")
    print(f"{'':48s} {'steps/s':>10s} {'vs raw libsumo':>15s}")
    for name, rate in rows:
        if rate is None:
            print(f"{name:48s} {'n/a':>10s}")
            continue
        print(f"{name:48s} {rate:10.0f} {rate / raw:15.4f}")
    print(f"\nrender time per 45x80 camera frame: {1e3 / (r_rate * n_cam):.3f} ms")


if __name__ == "__main__":
    main()
