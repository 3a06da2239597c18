//! Policy-gradient learners and DDPG learn, through the one runner and config, with fixed
//! seeds; their results reproduce whatever the thread count; keys they do not use are refused.

mod common;
use maces::env::{Action, Env, Space, Step};
use maces::experiment::{Experiment, Runner, TrialResult};

fn run(toml: &str, threads: usize) -> Vec<TrialResult> {
    let exp = Experiment::parse(toml).expect("valid config");
    Runner::new(&exp).threads(threads).run().expect("run")
}

fn cartpole(algorithm: &str, agent: &str, max_episodes: usize) -> String {
    format!(
        r#"
        name = "pg"
        seed = 7
        trials = 2
        algorithm = "{algorithm}"
        env.id = "CartPole-v0"
        goal = {{ window = 100, bound = 195.0, max_episodes = {max_episodes} }}
        agent = {agent}
        "#
    )
}

fn assert_solved(results: &[TrialResult], max_etc: usize) {
    for r in results {
        assert!(
            r.solved,
            "trial {} not solved in {} episodes",
            r.trial, r.episodes
        );
        assert!(
            r.etc <= max_etc,
            "trial {} took {} episodes",
            r.trial,
            r.etc
        );
    }
}

#[test]
fn cem_solves_cartpole_v0() {
    let cfg = cartpole(
        "cem",
        "{ hidden = [128], lr = 0.01, batch_episodes = 16, elite_percentile = 70.0 }",
        2000,
    );
    assert_solved(&run(&cfg, 2), 1500);
}

#[test]
fn reinforce_with_and_without_baseline_solves_cartpole_v0() {
    for agent in [
        "{ hidden = [128], lr = 0.01, batch_episodes = 4 }",
        "{ hidden = [128], lr = 0.01, batch_episodes = 4, baseline = true, normalize = true }",
    ] {
        assert_solved(&run(&cartpole("reinforce", agent, 2000), 2), 1200);
    }
}

/// A2C with these settings learns CartPole-v0 but is unstable: over 20 seeds, 11 solve it
/// within 2000 episodes and the rest collapse after learning (measured on the code before
/// and after a summation-order change: 11 of 20 both times). So this smoke test asks of 10
/// seeded trials that every one learns (its best 100-episode mean at least 60, against a
/// random policy's ≈ 22), that at least 2 solve, and that every env step is counted. How
/// fast A2C learns is judged against Stable-Baselines3 in
/// `a2c_with_the_sb3_preset_needs_the_steps_stable_baselines3_needs`.
#[test]
fn a2c_learns_cartpole_v0_and_counts_every_env_step() {
    let cfg = cartpole(
        "a2c",
        "{ hidden = [64, 64], lr = 7e-4, n_envs = 4, n_steps = 5 }",
        2000,
    )
    .replace("trials = 2", "trials = 10");
    let res = run(&cfg, 2);
    assert_eq!(res.len(), 10);
    for r in &res {
        let e = &r.episode_rewards;
        assert!(e.len() >= 100, "trial {} ran {} episodes", r.trial, e.len());
        let best = (0..=e.len() - 100)
            .map(|i| e[i..i + 100].iter().sum::<f64>() / 100.0)
            .fold(f64::MIN, f64::max);
        assert!(
            best >= 60.0,
            "trial {}: best 100-episode mean {best}",
            r.trial
        );
        let own: f64 = e.iter().sum();
        // CartPole rewards 1 per step: the trial's env alone made `own` steps; four envs
        // in lock-step make four times as many.
        assert!(r.steps as f64 >= 3.9 * own, "{} steps vs {own}", r.steps);
    }
    let solved = res.iter().filter(|r| r.solved && r.etc <= 2000).count();
    assert!(solved >= 2, "{solved} of 10 trials solved");
}

/// One-step actor-critic learns CartPole-v0 as an independent plain-PyTorch one-step
/// actor-critic with the same settings does (`actor_critic_cartpole_peer.json`, made by
/// `scripts/peer_actor_critic_cartpole.py`, seeds of its own): over 400 episodes (a goal no
/// trial reaches), the trials' mean returns of their last 20 episodes must not be told apart
/// by a two-sided K-S test at the 1 % level, and on average they improve on random play.
/// With the 60-trial sample a discount 5 % short (γ 0.94) is told apart (p 1e-4).
#[test]
fn actor_critic_learns_cartpole_as_a_pytorch_peer_does() {
    let fx = common::load_fixture("actor_critic_cartpole_peer.json");
    let peer = common::f64s(&fx["last20_mean"]);
    let h = &fx["header"];
    assert!(peer.len() >= 20, "a peer sample of at least 20 trials");
    let (episodes, last) = (
        h["episodes"].as_u64().expect("episodes") as usize,
        h["last"].as_u64().expect("last") as usize,
    );
    let agent = format!(
        "{{ hidden = [{}], lr = {}, gamma = {}, ent_coef = {}, vf_coef = {} }}",
        h["hidden"][0], h["lr"], h["gamma"], h["ent_coef"], h["vf_coef"]
    );
    let cfg = cartpole("actor_critic", &agent, episodes)
        .replace("bound = 195.0", "bound = 1000.0")
        .replace("trials = 2", &format!("trials = {}", peer.len()));
    let rs = run(&cfg, 2);
    assert_eq!(rs.len(), peer.len());
    let window = |r: &maces::experiment::TrialResult, from: usize| {
        r.episode_rewards[from..from + last].iter().sum::<f64>() / last as f64
    };
    assert!(
        rs.iter().all(|r| r.episodes == episodes),
        "every episode played"
    );
    let firsts: Vec<f64> = rs.iter().map(|r| window(r, 0)).collect();
    let ours: Vec<f64> = rs.iter().map(|r| window(r, episodes - last)).collect();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    assert!(
        mean(&ours) > 2.0 * mean(&firsts),
        "{} vs {}",
        mean(&ours),
        mean(&firsts)
    );
    common::assert_not_told_apart("actor-critic last-20 mean", &ours, &peer);
}

/// Kept beside the peer test (whose first, 20-trial sample was too spread to see a discount
/// 5 % short): two seeded trials that must improve on random play.
#[test]
fn actor_critic_improves_on_random_play() {
    let cfg = cartpole(
        "actor_critic",
        "{ hidden = [64], lr = 1e-3, ent_coef = 0.01 }",
        400,
    );
    for r in run(&cfg, 2) {
        let first: f64 = r.episode_rewards[..20].iter().sum::<f64>() / 20.0;
        let last = r.episode_rewards[r.episodes - 20..].iter().sum::<f64>() / 20.0;
        assert!(
            last > 2.0 * first && last > 60.0,
            "first {first}, last {last}"
        );
    }
}

/// One-step episodes: the reward is −(a − 0.5)², whatever the observation.
struct Target {
    obs: [f32; 1],
}

impl Env for Target {
    fn observation_space(&self) -> Space {
        Space::vector(vec![-1.0], vec![1.0])
    }
    fn action_space(&self) -> Space {
        Space::vector(vec![-2.0], vec![2.0])
    }
    fn reset(&mut self, _seed: Option<u64>) -> &[f32] {
        &self.obs
    }
    fn step(&mut self, a: Action<'_>) -> Step<'_> {
        let Action::Continuous(v) = a else {
            panic!("continuous actions expected")
        };
        let e = f64::from(v[0]) - 0.5;
        Step {
            obs: &self.obs,
            reward: -e * e,
            terminated: true,
            truncated: false,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

/// Runs two trials of `algorithm` with `agent` keys on the one-step target env and asserts
/// that each solves (mean of the last 50 rewards ≥ −0.05 within 3000 episodes).
fn assert_finds_target(algorithm: &str, agent: &str, seed: u64) {
    let exp = Experiment::parse(&format!(
        r#"
        name = "target"
        seed = {seed}
        trials = 2
        algorithm = "{algorithm}"
        env.id = "custom"
        goal = {{ window = 50, bound = -0.05, max_episodes = 3000 }}
        agent = {agent}
        "#
    ))
    .expect("config");
    let res = Runner::new(&exp)
        .threads(1)
        .env_factory(|_| Target { obs: [0.0] })
        .run()
        .expect("run");
    for r in res {
        assert!(
            r.solved,
            "{algorithm}: mean of the last 50 ≥ −0.05 within 3000 episodes"
        );
    }
}

#[test]
fn gaussian_reinforce_finds_the_target_action() {
    assert_finds_target(
        "reinforce",
        "{ hidden = [16], lr = 0.01, batch_episodes = 8, baseline = true, log_std_init = 0.0 }",
        3,
    );
}

#[test]
fn gaussian_cem_finds_the_target_action() {
    assert_finds_target(
        "cem",
        "{ hidden = [16], lr = 0.01, batch_episodes = 16, elite_percentile = 70.0, log_std_init = 0.0 }",
        4,
    );
}

const PENDULUM: &str = r#"
    name = "pendulum"
    seed = 11
    trials = 1
    algorithm = "ddpg"
    env.id = "Pendulum-v1"
    goal = { window = 10, bound = -400.0, max_episodes = 60 }
    agent = { hidden = [64, 64], batch_size = 64, buffer_size = 20000, warmup_steps = 1000 }
"#;

/// DDPG (experiments/pendulum-ddpg.toml's `ddpg`) swings Pendulum-v1 up in as many
/// episodes as Stable-Baselines3's DDPG with the same settings (`ddpg_pendulum_peer.json`,
/// made by `scripts/peer_sb3.py ddpg-etc`, seeds of its own): ETC, the episodes until the
/// mean of the last 10 is ≥ −200, must not be told apart by a two-sided K-S test at the 1 %
/// level (an unsolved trial counts `max_episodes` on both sides).
#[test]
fn ddpg_swings_up_pendulum_as_fast_as_stable_baselines3() {
    let (peer, header) = common::peer_sample("ddpg_pendulum_peer.json");
    let h = &header;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/pendulum-ddpg.toml"
    );
    let mut exp = Experiment::load(std::path::Path::new(path)).expect("config");
    exp.variants.retain(|v| v.name == "ddpg");
    assert_eq!(exp.variants.len(), 1, "the ddpg variant");
    let v = &mut exp.variants[0];
    let a = v.agent.get::<maces::agent::DdpgConfig>().expect("ddpg");
    let num = |k: &str| common::header_num(h, k);
    assert_eq!(
        a.hidden,
        common::header_sizes(h, "hidden"),
        "the peer's networks"
    );
    assert_eq!(
        (
            a.batch_size as f64,
            a.buffer_size as f64,
            a.warmup_steps as f64
        ),
        (num("batch_size"), num("buffer_size"), num("warmup_steps")),
        "the peer's batch, buffer and warm-up"
    );
    assert_eq!(
        (a.actor_lr, a.critic_lr, a.gamma, a.tau, a.noise_std),
        (
            num("actor_lr"),
            num("critic_lr"),
            num("gamma"),
            num("tau"),
            num("noise_std")
        ),
        "the peer's rates, discount and noise"
    );
    assert_eq!(h["noise"].as_str(), Some("gaussian"));
    assert!(matches!(a.noise, maces::agent::Noise::Gaussian));
    assert_eq!(
        (
            v.goal.window as f64,
            v.goal.bound,
            v.goal.max_episodes as f64
        ),
        (num("window"), num("bound"), num("max_episodes")),
        "the peer's goal"
    );
    v.trials = peer.len();
    common::assert_etc_like_peer("ddpg ETC", &exp, &peer);
}

#[test]
fn ddpg_shares_through_focused_es_identically_on_any_thread_count() {
    let cfg = PENDULUM
        .replace("max_episodes = 60", "max_episodes = 12")
        .replace(
            "trials = 1",
            "trials = 2\nagents = 2\nsharing = { method = \"focused\", kappa = 64, bins = 4 }",
        );
    let (one, two) = (run(&cfg, 1), run(&cfg, 2));
    assert_eq!((one.len(), two.len()), (4, 4));
    for (a, b) in one.iter().zip(&two) {
        assert_eq!(a.episode_rewards, b.episode_rewards);
        assert_eq!(a.experiences_received, b.experiences_received);
    }
    assert!(
        one.iter()
            .all(|r| r.experiences_sent > 0 && r.experiences_received > 0)
    );
}

#[test]
fn a2c_reproduces_across_thread_counts() {
    let cfg = cartpole("a2c", "{ hidden = [32], lr = 1e-3, n_envs = 3 }", 100);
    let (a, b) = (run(&cfg, 1), run(&cfg, 2));
    assert!(!a.is_empty());
    assert_eq!(a.len(), b.len(), "the same trials on 1 and 2 threads");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.episode_rewards, y.episode_rewards);
        assert_eq!(x.steps, y.steps);
    }
}

#[test]
fn keys_an_algorithm_does_not_use_are_refused() {
    let bad = [
        (
            cartpole("a2c", "{ lr = 1e-3, elite_percentile = 70.0 }", 100),
            "agent.elite_percentile",
        ),
        (
            cartpole("cem", "{ lr = 1e-3, n_envs = 4 }", 100),
            "agent.n_envs",
        ),
        (
            cartpole("reinforce", "{ lr = 1e-3, vf_coef = 0.5 }", 100),
            "agent.vf_coef",
        ),
        (
            cartpole("reinforce", "{ lr = 1e-3, log_std_init = 0.0 }", 100),
            "agent.log_std_init",
        ),
        (cartpole("ddpg", "{ }", 100), "env.id"),
        (
            cartpole(
                "a2c",
                "{ lr = 1e-3 }\nsharing = { method = \"naive\" }",
                100,
            ),
            "sharing.method",
        ),
        (
            PENDULUM.replace(
                "trials = 1",
                "trials = 1\nsharing = { method = \"focused_prioritized\" }",
            ),
            "sharing.method",
        ),
    ];
    for (cfg, key) in bad {
        let err = Experiment::parse(&cfg).expect_err("refused").to_string();
        assert!(err.contains(key), "{key}: {err}");
    }
}

#[test]
fn dqn_reaches_continuous_actions_through_action_bins() {
    let cfg = |bins: &str| {
        format!(
            r#"
            name = "binned"
            seed = 5
            trials = 1
            env = {{ id = "Pendulum-v1"{bins} }}
            goal = {{ window = 3, bound = 0.0, max_episodes = 3 }}
            agent = {{ hidden = [32], lr = 1e-3, gamma = 0.98, batch_size = 32, buffer_size = 5000,
                       eps_start = 1.0, eps_final = 0.05, eps_decay_frames = 500 }}
            "#
        )
    };
    let err = Experiment::parse(&cfg("")).expect_err("DQN needs discrete actions");
    assert!(err.to_string().contains("env.action_bins"), "{err}");
    let r = &run(&cfg(", action_bins = 5"), 1)[0];
    assert_eq!((r.episodes, r.steps), (3, 600));
    assert!(r.updates > 0);
    let err = Experiment::parse(&cfg(", action_bins = 1")).expect_err("one bin");
    assert!(err.to_string().contains("env.action_bins"), "{err}");
}

/// A2C with `compat = "sb3"` (experiments/cartpole-a2c.toml's `a2c-sb3`) needs the env steps
/// Stable-Baselines3's own A2C needs on CartPole-v1 (`sb3_a2c_cartpole.json`: SB3's A2C with
/// its defaults on 8 environments, seeds of its own, made by `scripts/peer_sb3.py a2c`):
/// steps of all 8 environments until the trial's own environment's 100-episode mean is ≥ 475.
/// The two samples must not be told apart by a two-sample K-S test at the 1 % level (the
/// Adam + ReLU A2C of the same file is: D 0.9, p 2.2e-4), and every trial solves.
#[test]
fn a2c_with_the_sb3_preset_needs_the_steps_stable_baselines3_needs() {
    let fx = common::load_fixture("sb3_a2c_cartpole.json");
    assert_eq!(
        fx["mode"].as_str(),
        Some("a2c"),
        "SB3's A2C, the trial's own env's window"
    );
    let runs = fx["runs"].as_array().expect("runs");
    assert!(runs.len() >= 10, "at least 10 SB3 seeds");
    assert!(
        runs.iter().all(|r| r["solved"] == true),
        "SB3 solved every seed"
    );
    let peer: Vec<f64> = runs
        .iter()
        .map(|r| r["steps_to_solve"].as_f64().expect("steps"))
        .collect();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/cartpole-a2c.toml");
    let mut exp = Experiment::load(std::path::Path::new(path)).expect("config");
    exp.variants.retain(|v| v.name == "a2c-sb3");
    assert_eq!(exp.variants.len(), 1, "the a2c-sb3 variant");
    let v = &mut exp.variants[0];
    assert_eq!(
        (v.goal.window, v.goal.bound),
        (100, 475.0),
        "SB3's side stops at a 100-episode mean of 475"
    );
    v.trials = peer.len();
    let rs = Runner::new(&exp).threads(2).run().expect("run");
    assert!(rs.iter().all(|r| r.solved), "every maces trial solves");
    let ours: Vec<f64> = rs.iter().map(|r| r.steps as f64).collect();
    common::assert_not_told_apart("a2c-sb3 steps to solve", &ours, &peer);
}

/// Runs `variant` of the shipped `config` with as many trials as the peer sample `fixture`
/// holds, after `check` has compared the agent's settings with the peer's header and the
/// goal is the peer's; asserts a two-sided K-S test on ETC at the 1 % level does not tell the
/// samples apart (an unsolved trial's ETC is `max_episodes` on both sides, so a learner that
/// stops solving is told apart).
fn learns_as_fast_as_the_peer(
    config: &str,
    variant: &str,
    fixture: &str,
    check: impl Fn(&maces::agent::PgConfig, &serde_json::Value),
) {
    let (peer, header) = common::peer_sample(fixture);
    let h = &header;
    let path = format!("{}/experiments/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut exp = Experiment::load(std::path::Path::new(&path)).expect("config");
    exp.variants.retain(|v| v.name == variant);
    assert_eq!(exp.variants.len(), 1, "the variant {variant}");
    let v = &mut exp.variants[0];
    check(v.agent.get::<maces::agent::PgConfig>().expect("pg"), h);
    let hidden = common::header_sizes(h, "hidden");
    let a = v.agent.get::<maces::agent::PgConfig>().expect("pg");
    assert_eq!((&a.hidden, a.lr), (&hidden, h["lr"].as_f64().expect("lr")));
    assert_eq!(v.goal.window as u64, h["window"].as_u64().expect("window"));
    assert_eq!(v.goal.bound, h["bound"].as_f64().expect("bound"));
    assert_eq!(
        v.goal.max_episodes as u64,
        h["max_episodes"].as_u64().expect("max")
    );
    v.trials = peer.len();
    common::assert_etc_like_peer(&format!("{variant} ETC"), &exp, &peer);
}

/// The peer's γ and batch of episodes are the REINFORCE variant's.
fn same_returns_and_batches(a: &maces::agent::PgConfig, h: &serde_json::Value) {
    assert_eq!(a.gamma, h["gamma"].as_f64().expect("γ"));
    assert_eq!(
        a.batch_episodes as u64,
        h["batch_episodes"].as_u64().expect("batch")
    );
}

/// REINFORCE (experiments/cartpole-reinforce.toml's `reinforce`) learns CartPole-v0 as fast
/// as an independent plain-PyTorch REINFORCE with the same settings
/// (`reinforce_cartpole_peer.json`, made by `scripts/peer_reinforce_cartpole.py`, seeds of
/// its own).
#[test]
fn reinforce_learns_cartpole_as_fast_as_a_pytorch_peer() {
    learns_as_fast_as_the_peer(
        "cartpole-reinforce",
        "reinforce",
        "reinforce_cartpole_peer.json",
        |a, h| {
            same_returns_and_batches(a, h);
            assert!(a.reward_to_go && !a.baseline && !a.normalize && a.ent_coef == 0.0);
        },
    );
}

/// REINFORCE with a learned baseline (experiments/cartpole-reinforce.toml's
/// `reinforce-baseline`) learns CartPole-v0 as fast as an independent plain-PyTorch
/// REINFORCE with the same value net, normalisation and loss
/// (`reinforce_baseline_cartpole_peer.json`, made by `scripts/peer_reinforce_cartpole.py
/// --baseline`, seeds of its own).
#[test]
fn reinforce_with_a_baseline_learns_cartpole_as_fast_as_a_pytorch_peer() {
    learns_as_fast_as_the_peer(
        "cartpole-reinforce",
        "reinforce-baseline",
        "reinforce_baseline_cartpole_peer.json",
        |a, h| {
            same_returns_and_batches(a, h);
            assert_eq!(h["baseline"].as_bool(), Some(true), "the peer's baseline");
            assert_eq!(
                h["normalize"].as_bool(),
                Some(true),
                "the peer's normalisation"
            );
            assert_eq!(a.vf_coef, h["vf_coef"].as_f64().expect("vf_coef"));
            assert!(a.reward_to_go && a.baseline && a.normalize && a.ent_coef == 0.0);
            assert!(!a.shared_trunk, "the peer's value net is separate");
        },
    );
}

/// The cross-entropy method (experiments/cartpole-cem.toml) learns CartPole-v0 as fast as an
/// independent plain-PyTorch CEM with the same settings (`cem_cartpole_peer.json`, made by
/// `scripts/peer_cem_cartpole.py`, seeds of its own).
#[test]
fn cem_learns_cartpole_as_fast_as_a_pytorch_peer() {
    learns_as_fast_as_the_peer("cartpole-cem", "cem", "cem_cartpole_peer.json", |a, h| {
        assert_eq!(
            a.batch_episodes as u64,
            h["batch_episodes"].as_u64().expect("batch")
        );
        assert_eq!(
            a.elite_percentile,
            h["elite_percentile"].as_f64().expect("elite")
        );
    });
}
