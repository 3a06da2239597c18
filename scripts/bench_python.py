#!/usr/bin/env python3
"""Speed of maces from Python against Gymnasium, in alternating rounds in one process
(median and range of 5 rounds each):
  single env: steps/s of gymnasium.make("maces/CartPole-v1") vs Gymnasium's CartPole-v1, random
    actions drawn beforehand, reset at the end of each episode;
  vector env: env steps/s at N = 1024 of maces.make_vec vs Gymnasium's SyncVectorEnv;
  bridge: wall time per env step of a DQN experiment on gymnasium:CartPole-v1 (through Python)
    vs the native CartPole-v1 with Gymnasium seeding (the same result lines).
Usage: bench_python.py [--quick]   (prints one JSON line)"""
import json
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import maces

QUICK = "--quick" in sys.argv
ROUNDS = 3 if QUICK else 5


def single(env_id, steps):
    env = gym.make(env_id)
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, steps).tolist()
    t = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def vector(make, n, steps):
    env = make(n)
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, (steps, n))
    t = time.perf_counter()
    for a in acts:
        env.step(a)
    return n * steps / (time.perf_counter() - t)


BRIDGE = """
name = "bench-bridge"
seed = 1
trials = 2
env = {{ id = "{env}" {extra} }}
goal = {{ window = 10, bound = 195.0, max_episodes = 60 }}
agent = {{ hidden = [16, 8], lr = 1e-3, gamma = 0.99, batch_size = 32, buffer_size = 5000,
          eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 2000 }}
"""


def bridge(env, extra):
    t = time.perf_counter()
    res = maces.run(BRIDGE.format(env=env, extra=extra), threads=1, quiet=True)
    return (time.perf_counter() - t) * 1e6 / sum(r["steps"] for r in res)


def rounds(fs):
    out = {k: [] for k in fs}
    for _ in range(ROUNDS):
        for k, f in fs.items():
            out[k].append(f())
    return {k: {"median": statistics.median(v), "min": min(v), "max": max(v)} for k, v in out.items()}


def main():
    steps = 20_000 if QUICK else 100_000
    vsteps = 20 if QUICK else 100
    r = rounds({
        "maces_single_steps_per_s": lambda: single("maces/CartPole-v1", steps),
        "gymnasium_single_steps_per_s": lambda: single("CartPole-v1", steps),
        "maces_vec1024_steps_per_s": lambda: vector(lambda n: maces.make_vec("CartPole-v1", n), 1024, vsteps),
        "gymnasium_sync1024_steps_per_s": lambda: vector(
            lambda n: gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="sync"), 1024, vsteps),
        "bridge_us_per_step": lambda: bridge("gymnasium:CartPole-v1", ""),
        "native_us_per_step": lambda: bridge("CartPole-v1", ', seeding = "gymnasium"'),
    })
    m = {k: v["median"] for k, v in r.items()}
    r["single_ratio"] = m["maces_single_steps_per_s"] / m["gymnasium_single_steps_per_s"]
    r["vec1024_ratio"] = m["maces_vec1024_steps_per_s"] / m["gymnasium_sync1024_steps_per_s"]
    r["bridge_cost_ratio"] = m["bridge_us_per_step"] / m["native_us_per_step"]
    print(json.dumps(r))


if __name__ == "__main__":
    main()
