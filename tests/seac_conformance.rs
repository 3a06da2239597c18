//! One SEAC update against PyTorch (`seac_update_torch.json`, made by
//! `scripts/gen_seac_fixture.py` as the authors' `seac/a2c.py` computes it): an A2C agent
//! learns from its own rollout and from two peers' rollouts weighted by
//! λ·π_self/(π_peer + 10⁻⁷); the loss, the clipped gradient and the parameters after Adam's
//! step, in f32. Sizes and coefficients come from the fixture's header.

mod common;
use common::{close_rel, f64s, feature_major, load_fixture, moved_as};
use maces::agent::on_policy::{RolloutSharer, SharedRollout};
use maces::agent::{Learner, PgAgent, PgAlgorithm, PgConfig, Tensors};
use maces::env::Space;
use maces::nn::padded;
use serde_json::Value;

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key}"))
}

fn usize_of(v: &Value, key: &str) -> usize {
    v[key].as_u64().unwrap_or_else(|| panic!("{key}")) as usize
}

/// A rollout of the fixture as a peer hands it out.
fn rollout(r: &Value, obs_dim: usize) -> SharedRollout {
    let n = r["obs"].as_array().expect("obs").len();
    let stride = padded(n);
    let (obs, rows, dim) = feature_major::<f32>(&r["obs"], stride);
    assert_eq!((rows, dim), (n, obs_dim));
    let discrete: Vec<usize> = f64s(&r["actions"]).iter().map(|a| *a as usize).collect();
    let returns: Vec<f32> = f64s(&r["returns"]).iter().map(|x| *x as f32).collect();
    let log_probs: Vec<f32> = f64s(&r["behaviour_log_probs"])
        .iter()
        .map(|x| *x as f32)
        .collect();
    assert_eq!((discrete.len(), returns.len(), log_probs.len()), (n, n, n));
    SharedRollout {
        obs,
        stride,
        n,
        discrete,
        continuous: Vec::new(),
        returns,
        log_probs,
    }
}

#[test]
fn a_seac_update_matches_pytorch() {
    let fx = load_fixture("seac_update_torch.json");
    let h = &fx["header"];
    let (obs_dim, actions) = (usize_of(h, "obs_dim"), usize_of(h, "actions"));
    let mut cfg = PgConfig::defaults(PgAlgorithm::A2c);
    cfg.hidden = f64s(&h["hidden"]).iter().map(|x| *x as usize).collect();
    cfg.lr = num(h, "lr");
    cfg.adam_eps = num(h, "adam_eps");
    cfg.ent_coef = num(h, "ent_coef");
    cfg.vf_coef = num(h, "vf_coef");
    cfg.max_grad_norm = Some(num(h, "max_grad_norm"));
    cfg.n_steps = usize_of(h, "steps");
    let observation = Space::vector(vec![-1.0; obs_dim], vec![1.0; obs_dim]);
    let mut agent = PgAgent::new(
        cfg,
        &observation,
        &Space::Discrete(actions),
        0,
        0,
        Vec::new(),
    )
    .expect("agent");
    assert!(agent.hold_updates(), "A2C holds its updates for SEAC");
    // The fixture's parameters, in maces's layout (policy then value, W row-major then b).
    let before = f64s(&fx["params_before"]);
    let slots = agent.save().expect("tensors");
    let mut t = Tensors::default();
    let p: Vec<f32> = before.iter().map(|x| *x as f32).collect();
    assert_eq!(p.len(), agent.params().len(), "the fixture's network sizes");
    let names: Vec<String> = slots.names().iter().map(|s| s.to_string()).collect();
    let mut off = 0;
    for name in &names {
        let shape = slots.get(name).expect("slot").shape.clone();
        let size: usize = shape.iter().product();
        t.push_f32(name.clone(), shape, &p[off..off + size]);
        off += size;
    }
    agent.load(&t).expect("load");
    close_rel("params before", agent.params(), &before, 1e-7, 1e-6);

    let rolls: Vec<SharedRollout> = fx["rollouts"]
        .as_array()
        .expect("rollouts")
        .iter()
        .map(|r| rollout(r, obs_dim))
        .collect();
    assert_eq!(rolls.len(), usize_of(h, "agents"));
    let peers: Vec<&SharedRollout> = rolls[1..].iter().collect();
    agent.learn_with_peers(&rolls[0], &peers, num(h, "seac_coef"));

    let loss = agent.scalars().loss.expect("loss");
    close_rel("loss", &[loss], &[num(&fx, "loss")], 1e-5, 1e-3);
    close_rel(
        "clipped gradient",
        agent.gradient(),
        &f64s(&fx["clipped_grad"]),
        1e-5,
        1e-4,
    );
    let after = f64s(&fx["params_after"]);
    close_rel("params after", agent.params(), &after, 1e-6, 1e-3);
    moved_as("params", &before, agent.params(), &after, 1e-4, 1e-5);
}
