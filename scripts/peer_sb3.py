#!/usr/bin/env python3
"""Stable-Baselines3 peer runs for maces issue 12, one core (torch.set_num_threads(1)).

  peer_sb3.py ddpg SEEDS STEPS OUT.json   DDPG on Pendulum-v1 with SB3's default
      hyperparameters plus NormalActionNoise(0, 0.1) (SB3 adds no noise by default; its RL
      Zoo uses 0.1 for Pendulum), STEPS environment steps per seed. Records each episode's
      return, the mean of the last 10 and the wall time per environment step.
  peer_sb3.py ddpg-etc SEEDS MAX_STEPS OUT.json   DDPG on Pendulum-v1 with the settings of
      experiments/pendulum-ddpg.toml's `ddpg` variant (SB3's defaults but 64-64 networks,
      batch 64, 1000 random warm-up steps, NormalActionNoise(0, 0.1)); stops when the mean
      return of the last 10 episodes is >= -200 and records the episodes that took (its ETC,
      MAX_STEPS / 200 episodes if never), for tests/policy_learning.rs.
  peer_sb3.py a2c SEEDS MAX_STEPS OUT.json   A2C on CartPole-v1 with SB3's defaults over 8
      environments (make_vec_env); stops when the mean return of the last 100 finished
      episodes of environment 0 is >= 475 (maces's goal: its trial's own environment) and
      records the environment steps of all 8 that took (or MAX_STEPS).
  peer_sb3.py a2c-all ...   the same with the last 100 episodes of any of the 8 environments
      (what SB3's ep_rew_mean reports).
  peer_sb3.py sac|td3 SEEDS STEPS OUT.json   SAC or TD3 on Pendulum-v1 with the RL Zoo's
      tuned settings (experiments/pendulum-sac.toml, experiments/pendulum-td3.toml), STEPS
      environment steps per seed; records as ddpg does.
  peer_sb3.py speed STEPS [small] [ddpg|td3|sac]   µs per environment step of SB3's DDPG
      (default), TD3 or SAC on Pendulum-v1 while learning (after 300 warm-up steps), SB3's
      defaults or (`small`) 64-64 networks (DDPG also batch 64); prints one JSON line
      {"us_per_step": ...} (used by `maces bench`).
  peer_sb3.py ppo-speed ROLLOUTS   env steps per second of SB3's PPO (its defaults) on 8
      CartPole-v1 environments while learning, timed over ROLLOUTS rollouts of 8 × 2048
      steps after a first; prints {"steps_per_s": ...}.
  peer_sb3.py ppo SEEDS MAX_STEPS OUT.json   PPO on CartPole-v1 with the RL Zoo's setting
      (experiments/cartpole-ppo.toml) over 8 environments, stopping as `a2c` does.
  peer_sb3.py ppo-pendulum SEEDS STEPS OUT.json   PPO on Pendulum-v1 with the RL Zoo's
      setting (experiments/pendulum-ppo.toml: 4 envs x 1024 steps, 10 epochs of 64, gamma 0.9,
      lambda 0.95, lr 1e-3, clip 0.2, no entropy bonus) but without gSDE (maces has none),
      STEPS env steps of all 4; records environment 0's episode returns (maces's trial env)
      and the mean of its last 10.
  peer_sb3.py sac-etc|td3-etc SEEDS MAX_STEPS OUT.json   SAC or TD3 on Pendulum-v1 with the
      settings of tests/sac_td3_learning.rs (64-64 nets, batch 64, buffer 20000; SAC lr 1e-3;
      TD3 1000 warm-up steps, gamma 0.98, NormalActionNoise(0, 0.1)); ETC = episodes until
      the mean of the last 10 is >= -400, as ddpg-etc.
  peer_sb3.py ppo-etc SEEDS MAX_STEPS OUT.json   PPO on CartPole-v0 with tests/ppo_learning.rs's
      setting (the RL Zoo's CartPole-v1 one without its schedules: 8 envs x 32 steps, 20
      epochs of 256, gamma 0.98, lambda 0.8, lr 1e-3, no entropy bonus); ETC = environment
      0's episodes until the mean of its last 20 is >= 195 (MAX_STEPS / 8 / 200 if never).
  peer_sb3.py etc-fixture ALGO OUT.json IN.json...   merges `<ALGO>-etc` outputs (seeds run
      in parallel processes) into a fixture (tests/fixtures/<algo>_..._peer.json): a header
      with the settings the test compares with its config, and the ETCs.
SEEDS is a comma-separated list.
"""
import atexit
import json
import os
import shutil
import sys
import tempfile
import time

import numpy as np
import torch

torch.set_num_threads(1)
# SB3 makes a log folder in the temp dir ("SB3-<date>") at every learn() even when it logs
# nothing; one folder of our own, removed at exit, takes them all.
_logdir = tempfile.mkdtemp(prefix="maces-sb3-")
atexit.register(shutil.rmtree, _logdir, True)
os.environ["SB3_LOGDIR"] = _logdir

from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.noise import NormalActionNoise  # noqa: E402
import gymnasium as gym  # noqa: E402


class Returns(BaseCallback):
    """Collects finished episodes' returns; stops at a mean of the last `window` >= bound."""

    def __init__(self, window=None, bound=None, first_env_only=False):
        super().__init__()
        self.returns, self.window, self.bound, self.solved_at = [], window, bound, None
        self.first_env_only = first_env_only

    def _on_step(self):
        infos = self.locals.get("infos", [])
        for info in infos[:1] if self.first_env_only else infos:
            if "episode" in info:
                self.returns.append(float(info["episode"]["r"]))
        if self.bound is not None and len(self.returns) >= self.window:
            if np.mean(self.returns[-self.window:]) >= self.bound:
                self.solved_at = self.num_timesteps
                return False
        return True


def ddpg(seed, steps):
    env = Monitor(gym.make("Pendulum-v1"))
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    model = DDPG("MlpPolicy", env, action_noise=noise, seed=seed, device="cpu", verbose=0)
    cb = Returns()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb)
    wall = time.perf_counter() - t0
    return {"seed": seed, "returns": cb.returns, "final_mean10": float(np.mean(cb.returns[-10:])),
            "wall_s": wall, "us_per_step": wall / steps * 1e6}


def ddpg_etc(seed, max_steps):
    env = Monitor(gym.make("Pendulum-v1"))
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    model = DDPG("MlpPolicy", env, action_noise=noise, batch_size=64, learning_starts=1000,
                 policy_kwargs=dict(net_arch=[64, 64]), seed=seed, device="cpu", verbose=0)
    cb = Returns(window=10, bound=-200.0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=cb)
    wall = time.perf_counter() - t0
    solved = cb.solved_at is not None
    return {"seed": seed, "solved": solved, "etc": len(cb.returns) if solved else max_steps // 200,
            "returns": cb.returns, "wall_s": wall}


def box_etc(algo, seed, max_steps):
    env = Monitor(gym.make("Pendulum-v1"))
    kw = dict(batch_size=64, buffer_size=20_000, policy_kwargs=dict(net_arch=[64, 64]), seed=seed,
              device="cpu", verbose=0)
    if algo == "sac":
        model = SAC("MlpPolicy", env, learning_rate=1e-3, **kw)
    else:
        noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
        model = TD3("MlpPolicy", env, learning_starts=1000, gamma=0.98, action_noise=noise, **kw)
    cb = Returns(window=10, bound=-400.0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=cb)
    solved = cb.solved_at is not None
    return {"seed": seed, "solved": solved, "etc": len(cb.returns) if solved else max_steps // 200,
            "returns": cb.returns, "wall_s": time.perf_counter() - t0}


def ppo_etc(seed, max_steps):
    env = make_vec_env("CartPole-v0", n_envs=8, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
                ent_coef=0.0, learning_rate=1e-3, seed=seed, device="cpu", verbose=0)
    cb = Returns(window=20, bound=195.0, first_env_only=True)
    t0 = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=cb)
    solved = cb.solved_at is not None
    return {"seed": seed, "solved": solved, "etc": len(cb.returns) if solved else max_steps // 8 // 200,
            "returns": cb.returns, "wall_s": time.perf_counter() - t0}


def zoo(algo, seed, steps):
    """SAC or TD3 with the RL Zoo's Pendulum-v1 hyperparameters."""
    env = Monitor(gym.make("Pendulum-v1"))
    if algo == "sac":
        model = SAC("MlpPolicy", env, learning_rate=1e-3, seed=seed, device="cpu", verbose=0)
    else:
        noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
        model = TD3("MlpPolicy", env, gamma=0.98, buffer_size=200_000, learning_starts=10_000,
                    action_noise=noise, learning_rate=1e-3, policy_kwargs=dict(net_arch=[400, 300]),
                    seed=seed, device="cpu", verbose=0)
    cb = Returns()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb)
    wall = time.perf_counter() - t0
    return {"seed": seed, "returns": cb.returns, "final_mean10": float(np.mean(cb.returns[-10:])),
            "wall_s": wall, "us_per_step": wall / steps * 1e6}


def a2c(seed, max_steps, first_env_only):
    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    model = A2C("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    cb = Returns(window=100, bound=475.0, first_env_only=first_env_only)
    t0 = time.perf_counter()
    model.learn(total_timesteps=max_steps, callback=cb)
    wall = time.perf_counter() - t0
    return {"seed": seed, "solved": cb.solved_at is not None,
            "steps_to_solve": cb.solved_at or max_steps, "episodes": len(cb.returns),
            "wall_s": wall, "us_per_step": wall / model.num_timesteps * 1e6}


def ppo_speed(rollouts):
    env = make_vec_env("CartPole-v1", n_envs=8, seed=0)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0)
    per = 8 * model.n_steps
    model.learn(total_timesteps=per)
    t0 = time.perf_counter()
    model.learn(total_timesteps=per * rollouts, reset_num_timesteps=False)
    print(json.dumps({"steps_per_s": per * rollouts / (time.perf_counter() - t0)}))


def ppo_zoo(seed, max_steps, first_env_only=True):
    """The RL Zoo's CartPole-v1 PPO: lin_0.001 and lin_0.2 over 1e5 steps."""
    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    lin = lambda v: (lambda progress: progress * v)  # noqa: E731
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
                ent_coef=0.0, learning_rate=lin(1e-3), clip_range=lin(0.2), seed=seed, device="cpu", verbose=0)
    cb = Returns(window=100, bound=475.0, first_env_only=first_env_only)
    t0 = time.perf_counter()
    # The schedules fall to 0 at 1e5 steps (the Zoo's n_timesteps); learning may go on
    # past it at lr 0 until the goal's window fills, as maces's schedule_steps does.
    model.learn(total_timesteps=100_000, callback=cb)
    if cb.solved_at is None and max_steps > 100_000:
        model.lr_schedule = lambda _: 0.0  # SB3 would restart its progress; maces stays at 0
        model.learn(total_timesteps=max_steps - 100_000, callback=cb, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    return {"seed": seed, "solved": cb.solved_at is not None,
            "steps_to_solve": cb.solved_at or max_steps, "episodes": len(cb.returns),
            "returns": cb.returns, "wall_s": wall}


def ppo_pendulum(seed, steps):
    env = make_vec_env("Pendulum-v1", n_envs=4, seed=seed)
    model = PPO("MlpPolicy", env, n_steps=1024, batch_size=64, gae_lambda=0.95, gamma=0.9, n_epochs=10,
                ent_coef=0.0, learning_rate=1e-3, clip_range=0.2, seed=seed, device="cpu", verbose=0)
    cb = Returns(first_env_only=True)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb)
    wall = time.perf_counter() - t0
    return {"seed": seed, "returns": cb.returns, "final_mean10": float(np.mean(cb.returns[-10:])),
            "episodes": len(cb.returns), "wall_s": wall}


def speed(steps, small, algo):
    env = gym.make("Pendulum-v1")
    noise = NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))
    kw = dict(policy_kwargs=dict(net_arch=[64, 64])) if small else {}
    if algo == "sac":
        model = SAC("MlpPolicy", env, seed=0, device="cpu", verbose=0, **kw)
    else:
        if small and algo == "ddpg":
            kw["batch_size"] = 64
        cls = DDPG if algo == "ddpg" else TD3
        model = cls("MlpPolicy", env, action_noise=noise, seed=0, device="cpu", verbose=0, **kw)
    model.learn(total_timesteps=300)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    print(json.dumps({"us_per_step": (time.perf_counter() - t0) / steps * 1e6}))


ETC_HEADERS = {
    "ddpg": dict(
        what="DDPG on Gymnasium's Pendulum-v1 with the settings of experiments/pendulum-ddpg.toml's "
        "`ddpg` variant; ETC = episodes until the mean return of the last 10 is >= -200 (100 if never)",
        hidden=[64, 64], batch_size=64, buffer_size=1_000_000, warmup_steps=1000, noise="gaussian",
        noise_std=0.1, actor_lr=1e-3, critic_lr=1e-3, gamma=0.99, tau=0.005, window=10, bound=-200.0,
        max_episodes=100),
    "sac": dict(
        what="SAC on Gymnasium's Pendulum-v1 with tests/sac_td3_learning.rs's settings (SB3's "
        "defaults, automatic entropy temperature from 1, but 64-64 nets, batch 64, buffer 20000, lr "
        "1e-3); ETC = episodes until the mean of the last 10 is >= -400 (40 if never)",
        hidden=[64, 64], batch_size=64, buffer_size=20_000, warmup_steps=100, lr=1e-3, gamma=0.99,
        tau=0.005, window=10, bound=-400.0, max_episodes=40),
    "td3": dict(
        what="TD3 on Gymnasium's Pendulum-v1 with tests/sac_td3_learning.rs's settings (SB3's "
        "defaults but 64-64 nets, batch 64, buffer 20000, 1000 warm-up steps, gamma 0.98, "
        "NormalActionNoise(0, 0.1)); ETC = episodes until the mean of the last 10 is >= -400 (60 "
        "if never)",
        hidden=[64, 64], batch_size=64, buffer_size=20_000, warmup_steps=1000, lr=1e-3, gamma=0.98,
        tau=0.005, noise="gaussian", noise_std=0.1, policy_delay=2, target_noise=0.2,
        target_noise_clip=0.5, window=10, bound=-400.0, max_episodes=60),
    "ppo": dict(
        what="PPO on Gymnasium's CartPole-v0 with tests/ppo_learning.rs's setting (the RL Zoo's "
        "CartPole-v1 setting without its schedules; SB3's other defaults); ETC = environment 0's "
        "episodes until the mean of its last 20 is >= 195 (300 if never)",
        n_envs=8, n_steps=32, batch_size=256, n_epochs=20, gamma=0.98, gae_lambda=0.8, lr=1e-3,
        ent_coef=0.0, clip_range=0.2, window=20, bound=195.0, max_episodes=300),
}


def etc_fixture(algo, out, inputs):
    import gymnasium
    import stable_baselines3
    runs = [r for path in inputs for r in json.load(open(path))["runs"]]
    runs.sort(key=lambda r: r["seed"])
    header = dict(ETC_HEADERS[algo])
    header["description"] = ("Stable-Baselines3's " + header.pop("what") + ". One torch thread, "
                             f"seeds of its own. Made by scripts/peer_sb3.py {algo}-etc, merged by "
                             "etc-fixture.")
    header.update(gymnasium=gymnasium.__version__, stable_baselines3=stable_baselines3.__version__,
                  torch=torch.__version__)
    with open(out, "w") as f:
        json.dump({"header": header, "seeds": [r["seed"] for r in runs],
                   "etc": [r["etc"] for r in runs], "solved": [r["solved"] for r in runs]}, f)


def main():
    if sys.argv[1] == "etc-fixture":
        return etc_fixture(sys.argv[2], sys.argv[3], sys.argv[4:])
    if sys.argv[1] == "ppo-speed":
        return ppo_speed(int(sys.argv[2]))
    if sys.argv[1] == "speed":
        rest = sys.argv[3:]
        algo = next((a for a in rest if a in ("ddpg", "td3", "sac")), "ddpg")
        return speed(int(sys.argv[2]), "small" in rest, algo)
    mode, seeds, steps, out = sys.argv[1], [int(s) for s in sys.argv[2].split(",")], int(sys.argv[3]), sys.argv[4]
    runs = []
    for s in seeds:
        if mode == "ddpg":
            r = ddpg(s, steps)
        elif mode == "ddpg-etc":
            r = ddpg_etc(s, steps)
        elif mode in ("sac-etc", "td3-etc"):
            r = box_etc(mode[:3], s, steps)
        elif mode == "ppo-etc":
            r = ppo_etc(s, steps)
        elif mode in ("sac", "td3"):
            r = zoo(mode, s, steps)
        elif mode == "ppo":
            r = ppo_zoo(s, steps)
        elif mode == "ppo-pendulum":
            r = ppo_pendulum(s, steps)
        else:
            r = a2c(s, steps, mode == "a2c")
        runs.append(r)
        print(json.dumps({k: v for k, v in r.items() if k != "returns"}), flush=True)
        with open(out, "w") as f:
            json.dump({"mode": mode, "steps": steps, "runs": runs}, f)


if __name__ == "__main__":
    main()
