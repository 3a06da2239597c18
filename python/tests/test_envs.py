"""maces environments through Gymnasium: the checker, trajectory equality with Gymnasium's own
envs for the same seed and actions, and the vector env against single envs."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import maces


@pytest.mark.parametrize("env_id", maces.env_ids())
def test_check_env(env_id):
    env = gym.make(f"maces/{env_id}")
    check_env(env.unwrapped, skip_render_check=env_id != "FindTheGoal")


def lcg_actions(space, n, seed=12345):
    """Deterministic actions (the fixtures' LCG)."""
    x, out = seed, []
    for _ in range(n):
        x = (6364136223846793005 * x + 1442695040888963407) % 2**64
        u = (x >> 11) / 2**53
        if isinstance(space, gym.spaces.Discrete):
            out.append(int(u * space.n))
        else:
            out.append(np.asarray(space.low + u * (space.high - space.low), dtype=np.float32))
    return out


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Acrobot-v1", "MountainCar-v0", "Pendulum-v1",
                                    "MountainCarContinuous-v0"])
def test_same_trajectory_as_gymnasium(env_id):
    ours, theirs = gym.make(f"maces/{env_id}"), gym.make(env_id)
    for seed in (0, 7, 2**40 + 3):
        o1, _ = ours.reset(seed=seed)
        o2, _ = theirs.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        for a in lcg_actions(theirs.action_space, 300, seed + 1):
            s1, s2 = ours.step(a), theirs.step(a)
            np.testing.assert_array_equal(s1[0], s2[0])
            assert s1[1:4] == s2[1:4], (env_id, seed)
            if s1[2] or s1[3]:
                o1, _ = ours.reset()
                o2, _ = theirs.reset()
                np.testing.assert_array_equal(o1, o2)


def assert_same_info(ours, theirs):
    """Toy text's info as Gymnasium gives it: `prob` exactly, Taxi's `action_mask` as int8."""
    assert set(ours) == set(theirs), (ours, theirs)
    assert ours["prob"] == theirs["prob"]
    if "action_mask" in theirs:
        assert ours["action_mask"].dtype == theirs["action_mask"].dtype
        np.testing.assert_array_equal(ours["action_mask"], theirs["action_mask"])


@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "FrozenLake8x8-v1", "Taxi-v4", "CliffWalking-v1"])
def test_toy_text_trajectory_and_info_as_gymnasium(env_id):
    ours, theirs = gym.make(f"maces/{env_id}"), gym.make(env_id)
    for seed in (3, 2**33 + 1):
        (o1, i1), (o2, i2) = ours.reset(seed=seed), theirs.reset(seed=seed)
        assert o1 == o2
        assert_same_info(i1, i2)
        for a in lcg_actions(theirs.action_space, 400, seed + 1):
            s1, s2 = ours.step(a), theirs.step(a)
            assert s1[:4] == s2[:4], (env_id, seed)
            assert_same_info(s1[4], s2[4])
            if s1[2] or s1[3]:
                (o1, i1), (o2, i2) = ours.reset(), theirs.reset()
                assert o1 == o2
                assert_same_info(i1, i2)


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1", "FrozenLake-v1"])
def test_vector_env_equals_single_envs(env_id):
    n = 5
    vec = gym.make_vec(f"maces/{env_id}", num_envs=n)
    assert isinstance(vec, maces.MacesVectorEnv)
    singles = [gym.make(f"maces/{env_id}") for _ in range(n)]
    obs, _ = vec.reset(seed=11)
    for i, e in enumerate(singles):
        np.testing.assert_array_equal(obs[i], e.reset(seed=11 + i)[0])
    pending = [False] * n
    for t, a in enumerate(lcg_actions(vec.single_action_space, 400)):
        acts = np.stack([a] * n) if not np.isscalar(a) else np.full(n, a)
        obs, rew, term, trunc, _ = vec.step(acts)
        for i, e in enumerate(singles):
            if pending[i]:  # next-step autoreset: this step only resets env i
                o, _ = e.reset()
                np.testing.assert_array_equal(obs[i], o)
                assert rew[i] == 0 and not term[i] and not trunc[i]
                pending[i] = False
                continue
            o, r, te, tr, _ = e.step(acts[i])
            np.testing.assert_array_equal(obs[i], o)
            assert (rew[i], term[i], trunc[i]) == (r, te, tr), (env_id, t, i)
            pending[i] = te or tr


def test_bad_actions_raise_value_errors():
    env = gym.make("maces/CartPole-v1").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="outside Discrete"):
        env.step(7)
    pend = gym.make("maces/Pendulum-v1").unwrapped
    pend.reset(seed=0)
    with pytest.raises(ValueError, match="none NaN"):
        pend.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="none NaN"):
        pend.step(np.array([np.nan], dtype=np.float32))
    # ±inf is clipped to the torque bound, as Gymnasium's Pendulum does: the same step as 2.0.
    pend.reset(seed=5)
    with_inf = pend.step(np.array([np.inf], dtype=np.float32))
    pend.reset(seed=5)
    with_two = pend.step(np.array([2.0], dtype=np.float32))
    assert np.array_equal(with_inf[0], with_two[0]) and with_inf[1] == with_two[1]
    with pytest.raises(ValueError, match="unknown environment"):
        maces.MacesEnv("NoSuchEnv-v0")
    vec = maces.make_vec("CartPole-v1", 3)
    vec.reset(seed=0)
    with pytest.raises(ValueError):
        vec.step(np.array([0, 1]))


def test_find_the_goal_renders_rgb():
    env = gym.make("maces/FindTheGoal", render_mode="rgb_array")
    env.reset(seed=1)
    img = env.render()
    assert img.shape == (84, 84, 3) and img.dtype == np.uint8 and img.max() > img.min()


@pytest.mark.parametrize("env_id,shape", [("CartPole-v1", (400, 600, 3)), ("Acrobot-v1", (500, 500, 3)),
                                          ("MountainCar-v0", (400, 600, 3)), ("Pendulum-v1", (500, 500, 3)),
                                          ("Taxi-v4", (320, 320, 3)), ("FrozenLake-v1", (256, 256, 3))])
def test_every_env_renders_as_gymnasium_sizes_it(env_id, shape):
    env = gym.make(f"maces/{env_id}", render_mode="rgb_array")
    env.reset(seed=1)
    img = env.render()
    assert img.shape == shape and img.dtype == np.uint8 and img.max() > img.min()


def test_cartpole_picture_follows_the_state():
    env = gym.make("maces/CartPole-v1", render_mode="rgb_array")
    env.reset(seed=1)
    env.unwrapped._raw.set_state([1.0, 0.0, 0.0, 0.0])
    img = env.render()
    # Gymnasium's geometry: 125 px per unit from the centre, the cart's body 85–115 px up.
    assert (img[399 - 95, 425] == 0).all() and (img[399 - 95, 300] == 255).all()


def test_inputs_that_would_exhaust_memory_raise_value_error():
    with pytest.raises(ValueError, match="not allowed"):
        gym.make_vec("maces/CartPole-v1", num_envs=10**9)
    # 2^20 rooms of (4, 84, 84) frame stacks need far more than any machine has.
    with pytest.raises(ValueError, match="needs about"):
        maces.make_vec("FindTheGoal", 2**20)
    big = """
name = "big"
seed = 1
trials = 2
env.id = "CartPole-v0"
goal = { window = 5, bound = 1e9, max_episodes = 10 }
agents = 64
agent = { hidden = [16], lr = 1e-3, gamma = 0.99, batch_size = 32, buffer_size = 100000000,
          eps_start = 1.0, eps_final = 0.0, eps_decay_frames = 100 }
"""
    # 64 agents of 10^8-transition buffers: about 280 GB for one trial.
    with pytest.raises(ValueError, match="memory"):
        maces.run(big, threads=1, quiet=True)
