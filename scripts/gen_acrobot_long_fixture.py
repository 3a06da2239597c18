"""Records long Acrobot-v1 episodes from Gymnasium (1.4) for tests/fixtures/acrobot_long.json:
no time limit, 3000 steps each, resets with seeds no other fixture uses, actions from the
fixtures' LCG. The f64 state and the float32 observation are kept every `every` steps and at
the end (a one-ulp drift, once made, grows, so the checkpoints catch it).

    python scripts/gen_acrobot_long_fixture.py > tests/fixtures/acrobot_long.json
"""
import json

import gymnasium as gym
import numpy as np

SEEDS = [31337, 271828, 161803, 141421, 173205, 223606, 8675309, 1234567]
STEPS = 3000
EVERY = 50


def lcg(x):
    return (x * 6364136223846793005 + 1442695040888963407) % (1 << 64)


def main():
    env = gym.make("Acrobot-v1").unwrapped  # no TimeLimit: 3000 steps, terminations ignored
    episodes = []
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        x = seed
        points = [{"step": 0, "state": [float(v) for v in env.state],
                   "obs": [float(v) for v in np.asarray(obs, dtype=np.float32)]}]
        terminations = 0
        for t in range(1, STEPS + 1):
            x = lcg(x)
            a = (x >> 33) % 3
            obs, r, term, _, _ = env.step(int(a))
            terminations += bool(term)
            if t % EVERY == 0 or t == STEPS:
                points.append({"step": t, "state": [float(v) for v in env.state],
                               "obs": [float(v) for v in obs], "reward": float(r),
                               "terminated": bool(term)})
        episodes.append({"seed": seed, "terminations": terminations, "points": points})
    print(json.dumps({"header": {"gymnasium": gym.__version__, "numpy": np.__version__,
                                 "steps": STEPS, "every": EVERY,
                                 "action_lcg": "x = x * 6364136223846793005 + 1442695040888963407 mod 2^64 "
                                               "from the seed; a = (x >> 33) % 3"},
                      "episodes": episodes}))


if __name__ == "__main__":
    main()
