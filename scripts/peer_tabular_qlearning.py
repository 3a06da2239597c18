#!/usr/bin/env python3
"""Peer for `maces bench`: plain Python + Gymnasium tabular Q-learning on slippery
FrozenLake 8x8 (200-step limit), the loop a user would write. Prints one JSON line with the
agent steps per second.

Usage: peer_tabular_qlearning.py [--steps N]
"""
import argparse
import json
import random
import time

import gymnasium as gym


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000)
    args = ap.parse_args()
    env = gym.make("FrozenLake8x8-v1", is_slippery=True)
    n_s, n_a = env.observation_space.n, env.action_space.n
    q = [[0.0] * n_a for _ in range(n_s)]
    rng = random.Random(2)
    alpha, gamma = 0.1, 0.99
    eps_start, eps_final, decay = 1.0, 0.05, 100_000
    s, _ = env.reset(seed=1)
    t0 = time.perf_counter()
    for t in range(args.steps):
        eps = max(eps_final, eps_start - t * (eps_start - eps_final) / decay)
        if rng.random() < eps:
            a = rng.randrange(n_a)
        else:
            row = q[s]
            m = max(row)
            a = rng.choice([i for i, v in enumerate(row) if v == m])
        s2, r, terminated, truncated, _ = env.step(a)
        target = r if terminated else r + gamma * max(q[s2])
        q[s][a] += alpha * (target - q[s][a])
        s = s2
        if terminated or truncated:
            s, _ = env.reset()
    dt = time.perf_counter() - t0
    print(json.dumps({"steps_per_s": args.steps / dt}))


if __name__ == "__main__":
    main()
