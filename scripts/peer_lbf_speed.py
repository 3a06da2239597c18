#!/usr/bin/env python3
"""Peer for `maces bench`: the `lbforaging` 2.0 package's Level-Based Foraging
(Foraging-8x8-2p-2f-v3) stepped with actions drawn beforehand, reset when an episode ends:
the loop a user of the package would write. Prints one JSON line with the env steps per
second (one step moves every player).

Usage: peer_lbf_speed.py [--steps N]
"""
import argparse
import json
import time

import gymnasium as gym
import lbforaging  # noqa: F401  (registers the Foraging ids)
import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20_000)
    args = ap.parse_args()
    env = gym.make("Foraging-8x8-2p-2f-v3").unwrapped
    env.reset(seed=1)
    acts = np.random.default_rng(0).integers(0, 6, (args.steps, 2)).tolist()
    t0 = time.perf_counter()
    for a in acts:
        _, _, done, trunc, _ = env.step(a)
        if done or trunc:
            env.reset()
    rate = args.steps / (time.perf_counter() - t0)
    print(json.dumps({"steps_per_s": rate}))


if __name__ == "__main__":
    main()
