//! TD3 and SAC learn Pendulum-v1, share through Focused ES with the same results on any
//! thread count, and refuse bad settings by key.

mod common;
use maces::experiment::{Experiment, Runner, TrialResult};

fn run(toml: &str, threads: usize) -> Vec<TrialResult> {
    let exp = Experiment::parse(toml).expect("valid config");
    Runner::new(&exp).threads(threads).run().expect("run")
}

/// Pendulum-v1 with `algorithm` and its `[agent]` table, until the mean of 10 ≥ −400.
fn pendulum(algorithm: &str, agent: &str, max_episodes: usize) -> String {
    format!(
        r#"
        name = "pendulum-{algorithm}"
        seed = 11
        trials = 1
        algorithm = "{algorithm}"
        env.id = "Pendulum-v1"
        goal = {{ window = 10, bound = -400.0, max_episodes = {max_episodes} }}
        agent = {agent}
        "#
    )
}

const SAC: &str = "{ hidden = [64, 64], batch_size = 64, buffer_size = 20000, lr = 1e-3 }";
const TD3: &str = "{ hidden = [64, 64], batch_size = 64, buffer_size = 20000, warmup_steps = 1000, gamma = 0.98 }";

/// Runs `algorithm` with `agent` for as many trials as the Stable-Baselines3 sample
/// `fixture` holds (made by `scripts/peer_sb3.py <algorithm>-etc`, seeds of its own), after
/// `check` has compared the settings with the peer's header; ETC (episodes until the mean of
/// the last 10 is ≥ −400, `max_episodes` if never) must not be told apart by a two-sided K-S
/// test at the 1 % level.
fn learns_as_fast_as_sb3(
    algorithm: &str,
    agent: &str,
    fixture: &str,
    check: impl Fn(&maces::experiment::Variant, &serde_json::Value),
) {
    let (peer, header) = common::peer_sample(fixture);
    let h = &header;
    let max = h["max_episodes"].as_u64().expect("max_episodes") as usize;
    let mut exp = Experiment::parse(&pendulum(algorithm, agent, max)).expect("config");
    let v = &mut exp.variants[0];
    assert_eq!(
        (v.goal.window as u64, v.goal.bound),
        (
            h["window"].as_u64().expect("window"),
            h["bound"].as_f64().expect("bound")
        ),
        "the peer's goal"
    );
    check(v, h);
    v.trials = peer.len();
    common::assert_etc_like_peer(&format!("{algorithm} ETC"), &exp, &peer);
}

/// The settings SAC and TD3 share are the peer's: networks, batch, buffer, warm-up, lr, γ, τ.
fn same_common(
    (hidden, batch, buffer, warmup): (&[usize], usize, usize, u64),
    (lr, gamma, tau): (f64, f64, f64),
    h: &serde_json::Value,
) {
    assert_eq!(
        hidden,
        common::header_sizes(h, "hidden"),
        "the peer's networks"
    );
    assert_eq!(
        (batch as f64, buffer as f64, warmup as f64),
        (
            common::header_num(h, "batch_size"),
            common::header_num(h, "buffer_size"),
            common::header_num(h, "warmup_steps")
        ),
        "the peer's batch, buffer and warm-up"
    );
    assert_eq!(
        (lr, gamma, tau),
        (
            common::header_num(h, "lr"),
            common::header_num(h, "gamma"),
            common::header_num(h, "tau")
        ),
        "the peer's rates"
    );
}

#[test]
fn sac_swings_up_pendulum_as_fast_as_stable_baselines3() {
    learns_as_fast_as_sb3("sac", SAC, "sac_pendulum_peer.json", |v, h| {
        let a = v.agent.get::<maces::agent::SacConfig>().expect("sac");
        same_common(
            (&a.hidden, a.batch_size, a.buffer_size, a.warmup_steps),
            (a.lr, a.gamma, a.tau),
            h,
        );
        assert!(
            a.ent_coef.is_none() && a.target_entropy.is_none(),
            "tuned temperature"
        );
    });
}

#[test]
fn td3_swings_up_pendulum_as_fast_as_stable_baselines3() {
    learns_as_fast_as_sb3("td3", TD3, "td3_pendulum_peer.json", |v, h| {
        let a = v.agent.get::<maces::agent::Td3Config>().expect("td3");
        same_common(
            (&a.hidden, a.batch_size, a.buffer_size, a.warmup_steps),
            (a.lr, a.gamma, a.tau),
            h,
        );
        assert_eq!(
            a.noise_std,
            common::header_num(h, "noise_std"),
            "the peer's noise"
        );
        assert!(matches!(a.noise, maces::agent::Noise::Gaussian));
        assert_eq!(
            (a.policy_delay as f64, a.target_noise, a.target_noise_clip),
            (
                common::header_num(h, "policy_delay"),
                common::header_num(h, "target_noise"),
                common::header_num(h, "target_noise_clip")
            )
        );
    });
}

#[test]
fn sac_and_td3_share_through_focused_es_identically_on_any_thread_count() {
    for (alg, agent) in [("sac", SAC), ("td3", TD3)] {
        let cfg = pendulum(alg, agent, 10).replace(
            "trials = 1",
            "trials = 2\nagents = 2\nsharing = { method = \"focused\", kappa = 64, bins = 4 }",
        );
        let (one, two) = (run(&cfg, 1), run(&cfg, 2));
        assert_eq!((one.len(), two.len()), (4, 4), "{alg}");
        for (a, b) in one.iter().zip(&two) {
            assert_eq!(a.episode_rewards, b.episode_rewards, "{alg}");
            assert_eq!(a.experiences_received, b.experiences_received, "{alg}");
        }
        assert!(
            one.iter()
                .all(|r| r.experiences_sent > 0 && r.experiences_received > 0),
            "{alg}: every agent teaches and receives"
        );
    }
}

#[test]
fn bad_sac_and_td3_settings_are_refused_by_key() {
    let bad = [
        ("sac", "{ ent_coef = \"manual\" }", "agent.ent_coef"),
        ("sac", "{ ent_coef = -0.1 }", "agent.ent_coef"),
        (
            "sac",
            "{ ent_coef = 0.2, target_entropy = -2.0 }",
            "agent.target_entropy",
        ),
        (
            "sac",
            "{ ent_coef = 0.2, ent_coef_init = 0.5 }",
            "agent.ent_coef_init",
        ),
        (
            "sac",
            "{ target_entropy = \"high\" }",
            "agent.target_entropy",
        ),
        ("sac", "{ tau = 0.0 }", "agent.tau"),
        (
            "sac",
            "{ batch_size = 512, buffer_size = 100 }",
            "agent.buffer_size",
        ),
        ("sac", "{ policy_delay = 2 }", "policy_delay"),
        ("td3", "{ policy_delay = 0 }", "agent.policy_delay"),
        ("td3", "{ target_noise = -0.2 }", "agent.target_noise"),
        (
            "td3",
            "{ target_noise_clip = -1.0 }",
            "agent.target_noise_clip",
        ),
        ("td3", "{ gamma = 1.5 }", "agent.gamma"),
        ("td3", "{ ou_theta = 0.2 }", "agent.ou_theta"),
        ("td3", "{ noise = \"pink\" }", "noise"),
        ("td3", "{ noise_std = -0.1 }", "agent.noise_std"),
        ("td3", "{ ent_coef = 0.1 }", "ent_coef"),
    ];
    for (alg, agent, key) in bad {
        let err = Experiment::parse(&pendulum(alg, agent, 10))
            .expect_err("refused")
            .to_string();
        assert!(err.contains(key), "{alg} {agent}: {err}");
    }
    for alg in ["sac", "td3"] {
        let cfg = pendulum(alg, "{ }", 10).replace("Pendulum-v1", "CartPole-v1");
        let err = Experiment::parse(&cfg).expect_err("refused").to_string();
        assert!(err.contains("env.id"), "{alg} on CartPole: {err}");
    }
}
