from __future__ import annotations

import torch
from torchrl.envs.utils import check_env_specs

from aegis.envs.torchrl_env import AegisEnv


def _policy(td):
    td["action"] = torch.full((1,), 0.4)
    return td


def test_specs_keys_and_determinism():
    env = AegisEnv("dos1", case=3)
    try:
        check_env_specs(env)
        env.set_seed(0)
        r1 = env.rollout(40, _policy)
        env.set_seed(0)
        r2 = env.rollout(40, _policy)
        assert torch.equal(r1["next", "pixels"], r2["next", "pixels"])
        assert r1["pixels"].shape[-3:] == (3, 45, 80)
        for key in ("ttc", "ego_speed", "distance", "collision", "goal"):
            assert ("next", key) in r1.keys(True)
        assert ("next", "reward_terms", "idle") in r1.keys(True)
        assert (r1["next", "ttc"] >= 0).all() and (r1["next", "ttc"] <= 5).all()
    finally:
        env.close()


def test_expert_action_key_drives_the_left_turn():
    """``expert=True`` adds the scripted driver's action; following it reaches the goal."""
    env = AegisEnv("left_turn", expert=True)
    try:
        check_env_specs(env)
        env.set_seed(3)

        def follow(td):
            td["action"] = td["expert_action"].clone()
            return td

        r = env.rollout(300, follow)
        a = r["expert_action"]
        assert ((a >= -1) & (a <= 1)).all() and a.unique().numel() > 2
        assert bool(r["next", "goal"][-1]) and not bool(r["next", "collision"].any())
    finally:
        env.close()
