//! TD3 and SAC learn Pendulum-v1, share through Focused ES with the same results on any
//! thread count, and refuse bad settings by key.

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

#[test]
fn sac_learns_to_swing_up_pendulum() {
    let r = &run(&pendulum("sac", SAC, 40), 1)[0];
    assert!(r.solved, "returns {:?}", r.episode_rewards);
}

#[test]
fn td3_learns_to_swing_up_pendulum() {
    let r = &run(&pendulum("td3", TD3, 60), 1)[0];
    assert!(r.solved, "returns {:?}", r.episode_rewards);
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
