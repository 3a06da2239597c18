//! PPO learns CartPole and Pendulum through the one runner and config, reproduces whatever
//! the thread count, and refuses bad settings by key.

mod common;
use maces::experiment::{Experiment, Runner, TrialResult};

fn run(toml: &str, threads: usize) -> Vec<TrialResult> {
    let exp = Experiment::parse(toml).expect("valid config");
    Runner::new(&exp).threads(threads).run().expect("run")
}

/// PPO on `env` with `agent` keys, `trials` trials, until the mean of `window` ≥ `bound`.
fn ppo(env: &str, agent: &str, goal: (usize, f64, usize), trials: usize) -> String {
    let (window, bound, max_episodes) = goal;
    format!(
        r#"
        name = "ppo"
        seed = 5
        trials = {trials}
        algorithm = "ppo"
        env.id = "{env}"
        goal = {{ window = {window}, bound = {bound}, max_episodes = {max_episodes} }}
        agent = {agent}
        "#
    )
}

/// The RL Zoo's CartPole setting (8 envs × 32 steps, 20 epochs of 256, γ 0.98, λ 0.8,
/// lr 1e-3), without its schedules.
const ZOO_CARTPOLE: &str = "{ n_envs = 8, n_steps = 32, batch_size = 256, n_epochs = 20, \
                            gamma = 0.98, gae_lambda = 0.8, lr = 1e-3 }";

/// PPO with that setting solves CartPole-v0 in as many of its own environment's episodes as
/// Stable-Baselines3's PPO with the same setting (`ppo_cartpole_peer.json`, made by
/// `scripts/peer_sb3.py ppo-etc`, seeds of its own): ETC (episodes of environment 0 until
/// the mean of its last 20 is ≥ 195) must not be told apart by a two-sided K-S test at the
/// 1 % level.
#[test]
fn ppo_solves_cartpole_v0_as_fast_as_stable_baselines3() {
    let (peer, h) = common::peer_sample("ppo_cartpole_peer.json");
    let num = |k: &str| common::header_num(&h, k);
    let goal = (
        num("window") as usize,
        num("bound"),
        num("max_episodes") as usize,
    );
    let exp =
        Experiment::parse(&ppo("CartPole-v0", ZOO_CARTPOLE, goal, peer.len())).expect("config");
    let a = exp.variants[0]
        .agent
        .get::<maces::agent::PgConfig>()
        .expect("ppo");
    assert_eq!(
        (
            a.n_envs as f64,
            a.n_steps as f64,
            a.batch_size as f64,
            a.n_epochs as f64
        ),
        (
            num("n_envs"),
            num("n_steps"),
            num("batch_size"),
            num("n_epochs")
        ),
        "the peer's rollout and epochs"
    );
    assert_eq!(
        (a.gamma, a.gae_lambda, a.lr, a.ent_coef, a.clip_range),
        (
            num("gamma"),
            num("gae_lambda"),
            num("lr"),
            num("ent_coef"),
            num("clip_range")
        ),
        "the peer's coefficients"
    );
    // The rest is Stable-Baselines3's PPO defaults, as the peer's.
    assert!(a.normalize && a.ortho_init && a.max_grad_norm == Some(0.5) && a.vf_coef == 0.5);
    common::assert_etc_like_peer("ppo ETC", &exp, &peer);
}

#[test]
fn gaussian_ppo_improves_on_pendulum() {
    // SB3's defaults but 4 envs × 256 steps and γ 0.9 (the RL Zoo's Pendulum setting
    // without its gSDE): the mean of 10 episodes rises from about −1200 to above −900.
    let agent = "{ n_envs = 4, n_steps = 256, batch_size = 64, gamma = 0.9, lr = 1e-3 }";
    let r = &run(&ppo("Pendulum-v1", agent, (10, -900.0, 150), 1), 1)[0];
    assert!(r.solved, "returns {:?}", r.episode_rewards);
}

#[test]
fn ppo_reproduces_across_thread_counts() {
    let agent = "{ n_envs = 3, n_steps = 16, batch_size = 12, n_epochs = 2 }";
    let cfg = ppo("CartPole-v1", agent, (5, 1e9, 12), 3);
    let (a, b) = (run(&cfg, 1), run(&cfg, 2));
    assert_eq!((a.len(), b.len()), (3, 3));
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.episode_rewards, y.episode_rewards);
        assert_eq!((x.steps, x.updates), (y.steps, y.updates));
    }
    assert!(a.iter().all(|r| r.updates > 0), "PPO updated");
}

#[test]
fn bad_ppo_settings_are_refused_by_key() {
    let bad = [
        ("{ clip_range = 0.0 }", "agent.clip_range"),
        ("{ clip_range = -0.2 }", "agent.clip_range"),
        ("{ clip_range_vf = 0.0 }", "agent.clip_range_vf"),
        ("{ gae_lambda = 1.5 }", "agent.gae_lambda"),
        ("{ gae_lambda = -0.1 }", "agent.gae_lambda"),
        (
            "{ n_steps = 100, n_envs = 3, batch_size = 64 }",
            "agent.batch_size",
        ),
        ("{ n_steps = 8, batch_size = 16 }", "agent.batch_size"),
        ("{ n_steps = 8, batch_size = 1 }", "agent.batch_size"),
        ("{ n_epochs = 0 }", "agent.n_epochs"),
        ("{ lr_schedule = \"linear\" }", "agent.schedule_steps"),
        ("{ schedule_steps = 1000 }", "agent.schedule_steps"),
        (
            "{ lr_schedule = \"cosine\", schedule_steps = 10 }",
            "lr_schedule",
        ),
        ("{ activation = \"gelu\" }", "activation"),
        ("{ adam_eps = 0.0 }", "agent.adam_eps"),
        ("{ batch_episodes = 4 }", "agent.batch_episodes"),
        ("{ ent_coef = -0.01 }", "agent.ent_coef"),
    ];
    for (agent, key) in bad {
        let err = Experiment::parse(&ppo("CartPole-v1", agent, (5, 100.0, 10), 1))
            .expect_err("refused")
            .to_string();
        assert!(err.contains(key), "{agent}: {err}");
    }
    // PPO is on-policy: sharing replayed experiences is refused.
    let shared = ppo("CartPole-v1", "{ }", (5, 100.0, 10), 1).replace(
        "trials = 1",
        "trials = 1\nagents = 2\nsharing = { method = \"naive\" }",
    );
    let err = Experiment::parse(&shared).expect_err("refused").to_string();
    assert!(err.contains("sharing.method"), "{err}");
    // The other policy learners do not take PPO's keys.
    let a2c = ppo(
        "CartPole-v1",
        "{ lr = 1e-3, clip_range = 0.2 }",
        (5, 100.0, 10),
        1,
    )
    .replace("\"ppo\"", "\"a2c\"");
    let err = Experiment::parse(&a2c).expect_err("refused").to_string();
    assert!(err.contains("agent.clip_range"), "{err}");
}
