"""A peer sample for the weighted importance-sampling test (tests/tabular_learning.rs):
off-policy every-visit Monte Carlo prediction with weighted importance sampling (Sutton & Barto
§5.6, C += W, Q += W/C (G - Q), W /= b(a|s), stop at the first action the target policy would
not take) of q_pi(start, pi(start)) on Gymnasium's slippery 2x2 FrozenLake (desc SF/FG, 50-step
limit, gamma 0.9), pi greedy on value iteration of Gymnasium's own P, behaviour uniformly
random, written as a user would in plain Python with NumPy's generator. One estimate per seed
after EPISODES episodes. Writes tests/fixtures/weighted_is_peer.json.

    python scripts/peer_weighted_is.py [SEEDS] [EPISODES] > tests/fixtures/weighted_is_peer.json
"""
import json
import sys

import gymnasium as gym
import numpy as np

GAMMA, LIMIT, DESC = 0.9, 50, ["SF", "FG"]


def greedy_target(env):
    p = env.unwrapped.P
    n_s, n_a = env.observation_space.n, env.action_space.n
    q = np.zeros((n_s, n_a))
    for _ in range(10_000):
        v = q.max(axis=1)
        new = np.array([[sum(pr * (r + GAMMA * v[s2] * (not d)) for pr, s2, r, d in p[s][a])
                         for a in range(n_a)] for s in range(n_s)])
        if np.max(np.abs(new - q)) < 1e-14:
            break
        q = new
    return [int(np.flatnonzero(row == row.max())[0]) for row in q]


def estimate(seed, episodes, pi):
    env = gym.make("FrozenLake-v1", desc=DESC, is_slippery=True, max_episode_steps=LIMIT)
    rng = np.random.default_rng(seed)
    n_a = env.action_space.n
    c, q = 0.0, 0.0
    s, _ = env.reset(seed=seed)
    for _ in range(episodes):
        traj, done = [], False
        while not done:
            a = int(rng.integers(n_a))
            s2, r, term, trunc, _ = env.step(a)
            traj.append((s, a, r))
            s, done = s2, term or trunc
        g, w = 0.0, 1.0
        for s_k, a_k, r_k in reversed(traj):
            g = GAMMA * g + r_k
            if (s_k, a_k) == (0, pi[0]):
                c += w
                q += (w / c) * (g - q)
            if a_k != pi[s_k]:
                break
            w /= 1.0 / n_a
        s, _ = env.reset()
    return q


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
    pi = greedy_target(gym.make("FrozenLake-v1", desc=DESC, is_slippery=True))
    seeds = [20_000 + k for k in range(n)]
    print(json.dumps({
        "header": {"description": __doc__.split("\n\n")[0], "gymnasium": gym.__version__,
                   "numpy": np.__version__, "generator": "scripts/peer_weighted_is.py",
                   "gamma": GAMMA, "time_limit": LIMIT, "desc": DESC, "episodes": episodes,
                   "target_policy": pi, "seeds": seeds},
        "estimates": [estimate(s, episodes, pi) for s in seeds]}))


if __name__ == "__main__":
    main()
