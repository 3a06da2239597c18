#!/usr/bin/env python3
"""Writes tests/fixtures/cliffwalking_slippery_gymnasium.json: Gymnasium's transition model P
and initial-state distribution of CliffWalkingSlippery-v1 (deterministic: no sampling).

Usage: gen_cliff_slippery_fixture.py OUT.json   (needs gymnasium 1.4)
"""
import json
import sys

import gymnasium as gym


def main():
    env = gym.make("CliffWalkingSlippery-v1")
    u = env.unwrapped
    P = {
        str(s): {str(a): [[float(p), int(s2), float(r), bool(t)] for p, s2, r, t in u.P[s][a]] for a in u.P[s]}
        for s in u.P
    }
    out = {
        "header": {
            "description": "Gymnasium CliffWalkingSlippery-v1: env.unwrapped.P (state -> action -> "
            "[prob, next_state, reward, terminated]) and the initial-state distribution.",
            "versions": {"gymnasium": gym.__version__},
            "generator": "scripts/gen_cliff_slippery_fixture.py",
        },
        "env_id": "CliffWalkingSlippery-v1",
        "max_episode_steps": env.spec.max_episode_steps,
        "P": P,
        "initial_state_distrib": [float(x) for x in u.initial_state_distrib],
    }
    with open(sys.argv[1], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
