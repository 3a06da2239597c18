"""Optimal values of Gymnasium's toy-text worlds from an independent solver, for
tests/fixtures/toytext_optimal.json: Q* by value iteration in NumPy on Gymnasium 1.4's own
`env.unwrapped.P` (terminal transitions not bootstrapped), iterated until the largest change
is below 1e-14, and V^π of a fixed policy (π(s) = s mod |A|) solved exactly as the linear
system (I − γ P_π) v = r_π with `numpy.linalg.solve`.

    python scripts/gen_value_iteration_fixture.py > tests/fixtures/toytext_optimal.json
"""
import json

import gymnasium as gym
import numpy as np

CASES = [
    ("FrozenLake-v1", {"is_slippery": False}, 0.9),
    ("FrozenLake-v1", {"is_slippery": False}, 0.95),
    ("FrozenLake-v1", {"is_slippery": True}, 0.95),
    ("FrozenLake8x8-v1", {"is_slippery": True}, 0.95),
    ("Taxi-v4", {}, 0.95),
    ("CliffWalking-v1", {}, 0.9),
    ("CliffWalking-v1", {"is_slippery": True}, 0.95),
]


def model(P, n, m):
    """Expected reward, transition matrix (terminal outcomes lead nowhere) per (s, a)."""
    r = np.zeros((n, m))
    T = np.zeros((n, m, n))
    for s in range(n):
        for a in range(m):
            for prob, s2, rew, done in P[s][a]:
                r[s, a] += prob * rew
                if not done:
                    T[s, a, s2] += prob
    return r, T


def main():
    out = {"header": {"gymnasium": gym.__version__, "numpy": np.__version__,
                      "generator": "scripts/gen_value_iteration_fixture.py",
                      "policy": "pi(s) = s mod n_actions", "tolerance": 1e-14},
           "cases": []}
    for env_id, kwargs, gamma in CASES:
        env = gym.make(env_id, **kwargs).unwrapped
        n, m = int(env.observation_space.n), int(env.action_space.n)
        r, T = model(env.P, n, m)
        v = np.zeros(n)
        while True:
            q = r + gamma * T @ v
            v2 = q.max(axis=1)
            done = np.abs(v2 - v).max() < 1e-14
            v = v2
            if done:
                break
        q = r + gamma * T @ v
        pi = np.arange(n) % m
        P_pi, r_pi = T[np.arange(n), pi], r[np.arange(n), pi]
        v_pi = np.linalg.solve(np.eye(n) - gamma * P_pi, r_pi)
        out["cases"].append({"env_id": env_id, "kwargs": kwargs, "gamma": gamma,
                             "n_states": n, "n_actions": m,
                             "q_star": q.ravel().tolist(), "v_pi": v_pi.tolist()})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
