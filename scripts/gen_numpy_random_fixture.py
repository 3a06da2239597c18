#!/usr/bin/env python3
"""NumPy's seeding as Gymnasium uses it (`np.random.Generator(np.random.PCG64(SeedSequence(seed)))`):
for a few seeds, the first raw 64-bit outputs, uniform draws, and the initial states Gymnasium
1.4's classic-control envs draw at reset(seed). Usage: gen_numpy_random_fixture.py OUT.json"""
import json
import sys

import gymnasium as gym
import numpy as np

seeds = [0, 1, 42, 2**32 + 7, 2**63 + 12345]
out = {"header": {"description": __doc__, "numpy": np.__version__, "gymnasium": gym.__version__,
                  "generator": "scripts/gen_numpy_random_fixture.py"}, "seeds": []}
for s in seeds:
    g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(s)))
    raw = [int(x) for x in g.bit_generator.random_raw(5)]
    g = np.random.Generator(np.random.PCG64(np.random.SeedSequence(s)))
    uni = [float(x) for x in g.uniform(-0.05, 0.05, size=6)]
    resets = {}
    for env_id in ["CartPole-v1", "Acrobot-v1", "MountainCar-v0", "Pendulum-v1", "MountainCarContinuous-v0"]:
        env = gym.make(env_id).unwrapped
        env.reset(seed=s)
        first = [float(x) for x in np.asarray(env.state, dtype=np.float64)]
        env.reset()
        second = [float(x) for x in np.asarray(env.state, dtype=np.float64)]
        resets[env_id] = [first, second]
    out["seeds"].append({"seed": s, "raw": [str(r) for r in raw], "uniform_m005_005": uni, "resets": resets})
json.dump(out, open(sys.argv[1], "w"), indent=1)
