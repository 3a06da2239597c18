"""A peer sample for the CEM learning test (tests/policy_learning.rs): the cross-entropy method
on Gymnasium's CartPole-v0 written as a user would in plain PyTorch, with
experiments/cartpole-cem.toml's settings: a 4-128-2 ReLU policy (PyTorch's default init),
Adam lr 0.01, batches of 16 episodes; the elite are the episodes whose return is at or above
the batch's 70th percentile (NumPy's linear percentile); one Adam step on -mean over the elite
steps of log pi(a_t|s_t). Each trial's ETC is the episode at which the mean return of the last
100 is first >= 195 (3000 at most, then unsolved). One thread. Writes
tests/fixtures/cem_cartpole_peer.json.

    python scripts/peer_cem_cartpole.py [TRIALS] > tests/fixtures/cem_cartpole_peer.json
"""
import json
import sys

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)
HIDDEN, LR, BATCH, PERCENTILE = 128, 0.01, 16, 70.0
WINDOW, BOUND, MAX_EPISODES = 100, 195.0, 3000


def trial(seed):
    torch.manual_seed(seed)
    env = gym.make("CartPole-v0")
    policy = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 2))
    opt = torch.optim.Adam(policy.parameters(), lr=LR)
    returns, batch = [], []
    obs, _ = env.reset(seed=seed)
    while len(returns) < MAX_EPISODES:
        ep_obs, ep_act, total, done = [], [], 0.0, False
        while not done:
            with torch.no_grad():
                logits = policy(torch.as_tensor(obs, dtype=torch.float32))
            a = int(torch.distributions.Categorical(logits=logits).sample())
            ep_obs.append(obs)
            ep_act.append(a)
            obs, r, term, trunc, _ = env.step(a)
            total += r
            done = term or trunc
        obs, _ = env.reset()
        returns.append(total)
        batch.append((ep_obs, ep_act, total))
        if len(returns) >= WINDOW and np.mean(returns[-WINDOW:]) >= BOUND:
            return len(returns), True
        if len(batch) == BATCH:
            bound = np.percentile([b[2] for b in batch], PERCENTILE)
            elite = [b for b in batch if b[2] >= bound]
            o = torch.as_tensor(np.array([x for b in elite for x in b[0]]), dtype=torch.float32)
            a = torch.as_tensor([x for b in elite for x in b[1]])
            loss = -torch.distributions.Categorical(logits=policy(o)).log_prob(a).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            batch = []
    return MAX_EPISODES, False


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    seeds = [50_000 + k for k in range(n)]
    results = [trial(s) for s in seeds]
    print(json.dumps({
        "header": {"description": __doc__.split("\n\n")[0], "gymnasium": gym.__version__,
                   "torch": torch.__version__, "generator": "scripts/peer_cem_cartpole.py",
                   "hidden": [HIDDEN], "lr": LR, "batch_episodes": BATCH,
                   "elite_percentile": PERCENTILE, "window": WINDOW, "bound": BOUND,
                   "max_episodes": MAX_EPISODES, "seeds": seeds},
        "etc": [e for e, _ in results], "solved": [ok for _, ok in results]}))


if __name__ == "__main__":
    main()
