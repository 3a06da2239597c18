"""Records Level-Based Foraging trajectories from the `lbforaging` 2.0 package for
tests/fixtures/lbf_trajectories.json: seeded then unseeded resets, actions from an LCG (half
of them LOAD, so that foods are loaded and penalties paid), every agent's observation, reward
and the episode's end, and the state behind them (positions, levels, field). maces's native
Level-Based Foraging must replay them bit for bit.

    python scripts/gen_lbf_fixture.py > tests/fixtures/lbf_trajectories.json
"""
import json

import gymnasium as gym
import lbforaging  # noqa: F401  (registers the Foraging ids)
import numpy as np

CASES = [
    # (maces id, lbforaging id, kwargs over the id's)
    ("Foraging-8x8-2p-2f-v3", "Foraging-8x8-2p-2f-v3", {}),
    ("Foraging-5x5-3p-2f-coop-v3", "Foraging-5x5-3p-2f-coop-v3", {}),
    ("Foraging-2s-10x10-3p-3f-v3", "Foraging-2s-10x10-3p-3f-v3", {}),
    ("Foraging-6x6-2p-2f-coop-pen-v3", "Foraging-6x6-2p-2f-coop-v3", {"penalty": 0.1}),
    ("Foraging-6x6-4p-1f-v3", "Foraging-6x6-4p-1f-v3", {}),
    # Grid observations are not recorded: lbforaging 2.0 cannot build them under
    # Gymnasium 1.x (its Box is given shape [3] for a 3×h×w bound), so maces refuses them.
]
SEEDS = [11, 2024]
EPISODES = 4


def lcg(x):
    return (x * 6364136223846793005 + 1442695040888963407) % (1 << 64)


def state(env):
    return {
        "positions": [[int(p.position[0]), int(p.position[1])] for p in env.players],
        "levels": [int(p.level) for p in env.players],
        "field": env.field.astype(int).tolist(),
    }


def obs_json(nobs):
    return [np.asarray(o, dtype=np.float32).reshape(-1).tolist() for o in nobs]


def main():
    out = {
        "header": {
            "lbforaging": "2.0.0",
            "gymnasium": gym.__version__,
            "action_lcg": "x = x * 6364136223846793005 + 1442695040888963407 mod 2^64; "
            "a = 5 if (x >> 40) & 1 else (x >> 33) % 6, one draw per agent in agent order",
        },
        "cases": [],
    }
    for maces_id, lbf_id, kwargs in CASES:
        env = gym.make(lbf_id, **kwargs).unwrapped
        runs = []
        for seed in SEEDS:
            x = seed
            episodes = []
            for ep in range(EPISODES):
                nobs, _ = env.reset(seed=seed if ep == 0 else None)
                start = {"obs": obs_json(nobs), **state(env)}
                steps = []
                while True:
                    actions = []
                    for _ in env.players:
                        x = lcg(x)
                        actions.append(5 if (x >> 40) & 1 else (x >> 33) % 6)
                    nobs, rewards, done, trunc, _ = env.step(actions)
                    steps.append(
                        {
                            "actions": [int(a) for a in actions],
                            "obs": obs_json(nobs),
                            "rewards": [float(r) for r in rewards],
                            "done": bool(done),
                            "truncated": bool(trunc),
                            **state(env),
                        }
                    )
                    if done or trunc:
                        break
                episodes.append(
                    {"reset_seed": seed if ep == 0 else None, "start": start, "steps": steps}
                )
            runs.append({"seed": seed, "episodes": episodes})
        out["cases"].append(
            {"maces_id": maces_id, "lbforaging_id": lbf_id, "kwargs": kwargs, "runs": runs}
        )
    json.dump(out, __import__("sys").stdout, separators=(",", ":"))


if __name__ == "__main__":
    main()
