"""A peer sample for the tabular learning test (tests/tabular_learning.rs): tabular Q-learning
on Gymnasium's Taxi-v4 (its 200-step limit) written as a user would, in plain Python with
NumPy's generator, with experiments/toytext-td.toml's settings: α 0.5, γ 0.99, ε linear from
1.0 to 0.05 over 50 000 steps (ε-greedy, ties broken at random), truncation bootstrapped.
Each trial's ETC is the number of episodes until the mean return of the last 20 is ≥ 5
(3000 at most, then unsolved). Writes tests/fixtures/taxi_qlearning_peer.json.

    python scripts/peer_taxi_qlearning_etc.py [TRIALS] > tests/fixtures/taxi_qlearning_peer.json
"""
import json
import sys

import gymnasium as gym
import numpy as np

ALPHA, GAMMA = 0.5, 0.99
EPS_START, EPS_FINAL, EPS_FRAMES = 1.0, 0.05, 50_000
WINDOW, BOUND, MAX_EPISODES = 20, 5.0, 3000


def trial(seed):
    env = gym.make("Taxi-v4")
    rng = np.random.default_rng(seed)
    n_s, n_a = int(env.observation_space.n), int(env.action_space.n)
    q = np.zeros((n_s, n_a))
    returns, t = [], 0
    s, _ = env.reset(seed=seed)
    while len(returns) < MAX_EPISODES:
        total, done = 0.0, False
        while not done:
            eps = max(EPS_FINAL, EPS_START - t * (EPS_START - EPS_FINAL) / EPS_FRAMES)
            if rng.random() < eps:
                a = int(rng.integers(n_a))
            else:
                row = q[s]
                a = int(rng.choice(np.flatnonzero(row == row.max())))
            s2, r, term, trunc, _ = env.step(a)
            target = r if term else r + GAMMA * q[s2].max()
            q[s, a] += ALPHA * (target - q[s, a])
            total += r
            t += 1
            s, done = s2, term or trunc
        returns.append(total)
        if len(returns) >= WINDOW and np.mean(returns[-WINDOW:]) >= BOUND:
            return len(returns), True
        s, _ = env.reset()
    return MAX_EPISODES, False


def main():
    trials = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    seeds = [10_000 + k for k in range(trials)]
    results = [trial(s) for s in seeds]
    print(json.dumps({
        "header": {"description": __doc__.split("\n\n")[0], "gymnasium": gym.__version__,
                   "numpy": np.__version__, "generator": "scripts/peer_taxi_qlearning_etc.py",
                   "alpha": ALPHA, "gamma": GAMMA, "eps_start": EPS_START, "eps_final": EPS_FINAL,
                   "eps_decay_frames": EPS_FRAMES, "window": WINDOW, "bound": BOUND,
                   "max_episodes": MAX_EPISODES, "seeds": seeds},
        "etc": [e for e, _ in results], "solved": [ok for _, ok in results]}))


if __name__ == "__main__":
    main()
