"""A peer sample for the actor-critic learning test (tests/policy_learning.rs): one-step
actor-critic on Gymnasium's CartPole-v0 written as a user would in plain PyTorch, with the
test's settings: separate 4-64-2 policy and 4-64-1 value ReLU nets (PyTorch's default init),
one Adam over both at lr 1e-3, gamma 0.99, updated after every step on that step: target
r + gamma V(s') (r at termination; a time-limit cut bootstraps), advantage target - V(s)
(detached), loss -A log pi(a|s) - 0.01 H + 0.5 (target - V(s))^2, no gradient clipping.
400 episodes per trial; records each trial's mean return over its last 20 episodes. One
thread. Writes tests/fixtures/actor_critic_cartpole_peer.json (parts merged with `merge`).

    python scripts/peer_actor_critic_cartpole.py TRIALS FIRST_SEED > part.json
    python scripts/peer_actor_critic_cartpole.py merge part1.json part2.json … > tests/fixtures/actor_critic_cartpole_peer.json
"""
import json
import sys

import gymnasium as gym
import torch
import torch.nn as nn

torch.set_num_threads(1)
HIDDEN, LR, GAMMA, ENT, VF, EPISODES, LAST = 64, 1e-3, 0.99, 0.01, 0.5, 400, 20


def trial(seed):
    torch.manual_seed(seed)
    env = gym.make("CartPole-v0")
    pi = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 2))
    vf = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))
    opt = torch.optim.Adam(list(pi.parameters()) + list(vf.parameters()), lr=LR)
    returns = []
    obs, _ = env.reset(seed=seed)
    for _ in range(EPISODES):
        total, done = 0.0, False
        while not done:
            s = torch.as_tensor(obs, dtype=torch.float32)
            with torch.no_grad():
                a = int(torch.distributions.Categorical(logits=pi(s)).sample())
            obs, r, term, trunc, _ = env.step(a)
            total += r
            done = term or trunc
            with torch.no_grad():
                target = r if term else r + GAMMA * float(vf(torch.as_tensor(obs, dtype=torch.float32)))
            dist = torch.distributions.Categorical(logits=pi(s))
            v = vf(s).squeeze()
            adv = (target - v).detach()
            loss = -(adv * dist.log_prob(torch.tensor(a))) - ENT * dist.entropy() + VF * (target - v) ** 2
            opt.zero_grad()
            loss.backward()
            opt.step()
        returns.append(total)
        obs, _ = env.reset()
    return sum(returns[-LAST:]) / LAST


def merge(paths):
    parts = [json.load(open(p)) for p in paths]
    out = parts[0]
    for p in parts[1:]:
        out["last20_mean"] += p["last20_mean"]
        out["header"]["seeds"] += p["header"]["seeds"]
    assert len(set(out["header"]["seeds"])) == len(out["header"]["seeds"]), "a seed twice"
    print(json.dumps(out))


def main():
    if sys.argv[1:2] == ["merge"]:
        return merge(sys.argv[2:])
    n, first = int(sys.argv[1]), int(sys.argv[2])
    seeds = [first + k for k in range(n)]
    print(json.dumps({
        "header": {"description": __doc__.split("\n\n")[0], "gymnasium": gym.__version__,
                   "torch": torch.__version__, "generator": "scripts/peer_actor_critic_cartpole.py",
                   "hidden": [HIDDEN], "lr": LR, "gamma": GAMMA, "ent_coef": ENT, "vf_coef": VF,
                   "episodes": EPISODES, "last": LAST, "seeds": seeds},
        "last20_mean": [trial(s) for s in seeds]}))


if __name__ == "__main__":
    main()
