"""A peer sample for the REINFORCE learning test (tests/policy_learning.rs): REINFORCE on
Gymnasium's CartPole-v0 written as a user would in plain PyTorch, with
experiments/cartpole-reinforce.toml's `reinforce` settings: a 4-128-2 ReLU policy (PyTorch's
default init), Adam lr 0.01, gamma 0.99, batches of 4 episodes, discounted reward-to-go
weights (no baseline, not normalised), loss -mean over the batch's steps of G_t log pi(a_t|s_t).
Each trial's ETC is the episode at which the mean return of the last 100 is first >= 195
(3000 at most, then unsolved). One thread. Writes tests/fixtures/reinforce_cartpole_peer.json.

With --baseline, the `reinforce-baseline` variant's settings instead: a separate 4-128-1 ReLU
value net V(s) (PyTorch's default init) in the same Adam, weights G_t - V(s_t) (V held
constant) normalised over the batch (mean, unbiased std + 1e-8), loss
-mean(w log pi) + 0.5 mean((V(s_t) - G_t)^2). Writes
tests/fixtures/reinforce_baseline_cartpole_peer.json.

    python scripts/peer_reinforce_cartpole.py [--baseline] [TRIALS] [FIRST_SEED] > part.json
    python scripts/peer_reinforce_cartpole.py merge part1.json part2.json … > tests/fixtures/reinforce_cartpole_peer.json
"""
import json
import sys

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

torch.set_num_threads(1)
HIDDEN, LR, GAMMA, BATCH = 128, 0.01, 0.99, 4
WINDOW, BOUND, MAX_EPISODES = 100, 195.0, 3000


BASELINE = "--baseline" in sys.argv
VF_COEF = 0.5


def trial(seed):
    torch.manual_seed(seed)
    env = gym.make("CartPole-v0")
    policy = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 2))
    params = list(policy.parameters())
    if BASELINE:
        value = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))
        params += list(value.parameters())
    opt = torch.optim.Adam(params, lr=LR)
    returns, batch_obs, batch_act, batch_g = [], [], [], []
    obs, _ = env.reset(seed=seed)
    while len(returns) < MAX_EPISODES:
        ep_obs, ep_act, ep_rew, done = [], [], [], False
        while not done:
            with torch.no_grad():
                logits = policy(torch.as_tensor(obs, dtype=torch.float32))
            a = int(torch.distributions.Categorical(logits=logits).sample())
            ep_obs.append(obs)
            ep_act.append(a)
            obs, r, term, trunc, _ = env.step(a)
            ep_rew.append(r)
            done = term or trunc
        obs, _ = env.reset()
        returns.append(sum(ep_rew))
        g, acc = [0.0] * len(ep_rew), 0.0
        for t in reversed(range(len(ep_rew))):
            acc = ep_rew[t] + GAMMA * acc
            g[t] = acc
        batch_obs += ep_obs
        batch_act += ep_act
        batch_g += g
        if len(returns) >= WINDOW and np.mean(returns[-WINDOW:]) >= BOUND:
            return len(returns), True
        if len(returns) % BATCH == 0:
            o = torch.as_tensor(np.array(batch_obs), dtype=torch.float32)
            logp = torch.distributions.Categorical(logits=policy(o)).log_prob(
                torch.as_tensor(batch_act))
            g_t = torch.as_tensor(batch_g, dtype=torch.float32)
            if BASELINE:
                v = value(o).squeeze(-1)
                w = g_t - v.detach()
                w = (w - w.mean()) / (w.std() + 1e-8)
                loss = -(w * logp).mean() + VF_COEF * ((v - g_t) ** 2).mean()
            else:
                loss = -(g_t * logp).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            batch_obs, batch_act, batch_g = [], [], []
    return MAX_EPISODES, False


def merge(paths):
    parts = [json.load(open(p)) for p in paths]
    out = parts[0]
    for p in parts[1:]:
        for k in ("etc", "solved"):
            out[k] += p[k]
        out["header"]["seeds"] += p["header"]["seeds"]
    assert len(set(out["header"]["seeds"])) == len(out["header"]["seeds"]), "a seed twice"
    print(json.dumps(out))


def main():
    if sys.argv[1:2] == ["merge"]:
        return merge(sys.argv[2:])
    args = [a for a in sys.argv[1:] if a != "--baseline"]
    n = int(args[0]) if len(args) > 0 else 30
    first = int(args[1]) if len(args) > 1 else 40_000
    seeds = [first + k for k in range(n)]
    results = [trial(s) for s in seeds]
    print(json.dumps({
        "header": {"description": __doc__.split("\n\n")[1 if BASELINE else 0], "gymnasium": gym.__version__,
                   "torch": torch.__version__, "generator": "scripts/peer_reinforce_cartpole.py",
                   "hidden": [HIDDEN], "lr": LR, "gamma": GAMMA, "batch_episodes": BATCH,
                   "reward_to_go": True, "baseline": BASELINE, "normalize": BASELINE,
                   "vf_coef": VF_COEF if BASELINE else None, "window": WINDOW, "bound": BOUND,
                   "max_episodes": MAX_EPISODES, "seeds": seeds},
        "etc": [e for e, _ in results], "solved": [ok for _, ok in results]}))


if __name__ == "__main__":
    main()
