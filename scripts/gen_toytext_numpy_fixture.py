"""Records toy-text trajectories from Gymnasium (1.4) for tests/fixtures/toytext_numpy.json:
resets with seeds the other fixtures never use, then unseeded resets, random actions from an
LCG, every observation, reward, flag and `info` (`prob`, Taxi's `action_mask`). maces's `env.seeding = "gymnasium"` must replay them.

    python scripts/gen_toytext_numpy_fixture.py > tests/fixtures/toytext_numpy.json
"""
import json

import gymnasium as gym


def info_json(info):
    """The info entries maces gives: `prob` (a float) and `action_mask` (a list of 0/1)."""
    out = {"prob": float(info["prob"])}
    if "action_mask" in info:
        out["action_mask"] = [int(m) for m in info["action_mask"]]
    return out

CASES = [
    ("FrozenLake-v1", "FrozenLake-v1", {}),
    ("FrozenLake8x8-v1", "FrozenLake8x8-v1", {}),
    ("Taxi-v4", "Taxi-v4", {}),
    ("CliffWalking-v1", "CliffWalking-v1", {}),
    ("CliffWalkingSlippery-v1", "CliffWalking-v1", {"is_slippery": True}),
]
SEEDS = [7919, 104729]
STEPS = 60


def lcg(x):
    return (x * 6364136223846793005 + 1442695040888963407) % (1 << 64)


def main():
    out = {"header": {"gymnasium": gym.__version__, "steps_per_episode_at_most": STEPS,
                      "action_lcg": "x = x * 6364136223846793005 + 1442695040888963407 mod 2^64; a = (x >> 33) % n"},
           "envs": []}
    for maces_id, gym_id, kwargs in CASES:
        env = gym.make(gym_id, **kwargs).unwrapped  # no time limit: episodes cut at STEPS here
        n = int(env.action_space.n)
        runs = []
        for seed in SEEDS:
            x = seed
            episodes = []
            for ep in range(3):
                obs, info = env.reset(seed=seed if ep == 0 else None)
                steps = []
                for _ in range(STEPS):
                    x = lcg(x)
                    a = (x >> 33) % n
                    o, r, term, trunc, step_info = env.step(int(a))
                    steps.append({"action": int(a), "obs": int(o), "reward": float(r),
                                  "terminated": bool(term), "info": info_json(step_info)})
                    if term:
                        break
                episodes.append({"reset_seed": seed if ep == 0 else None, "initial_obs": int(obs),
                                 "initial_info": info_json(info), "steps": steps})
            runs.append({"seed": seed, "episodes": episodes})
        out["envs"].append({"maces_id": maces_id, "gymnasium_id": gym_id, "kwargs": kwargs,
                            "runs": runs})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
