//! One A2C update and one DDPG update against PyTorch (`a2c_update_torch.json`,
//! `ddpg_update_torch.json`, made by `scripts/gen_pg_ddpg_fixtures.py`): losses, every
//! gradient, the gradient norm, and every parameter's change (targets included), relative
//! with a floor, in f64 and f32 (PyTorch's summation order is not specified). Network sizes,
//! batch sizes and hyperparameters come from the fixture.

mod common;
use common::{cast, close_rel, f64s, feature_major, load_fixture, moved_as};
use maces::agent::{
    DdpgBatch, DdpgNets, Head, PgActions, PgBatch, PgCoefs, PgWork, PolicyNets, ValueNet,
    pg_gradient,
};
use maces::nn::{Activation, Adam, Mlp, Optimizer, Real, RmsProp, clip_grad_norm, padded};
use serde_json::Value;

/// Relative tolerance and the scale below which errors are judged absolutely.
#[derive(Clone, Copy)]
struct Tol {
    rel: f64,
    floor: f64,
    /// For parameter changes (a step is far smaller than the parameters it moves): the
    /// relative tolerance and the floor.
    step_rel: f64,
    step_floor: f64,
}

fn sizes(h: &Value, key: &str) -> Vec<usize> {
    h[key]
        .as_array()
        .unwrap_or_else(|| panic!("header {key}"))
        .iter()
        .map(|x| x.as_u64().expect("size") as usize)
        .collect()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key}"))
}

fn rows(v: &Value) -> usize {
    v.as_array().expect("rows").len()
}

/// The policy and value nets of an A2C fixture's header (sizes and activation).
fn a2c_nets(h: &Value) -> PolicyNets {
    let (ps, vs) = (sizes(h, "policy_sizes"), sizes(h, "value_sizes"));
    let (obs_dim, hidden) = (ps[0], &ps[1..ps.len() - 1]);
    assert_eq!(
        vs,
        [&[obs_dim][..], hidden, &[1]].concat(),
        "a separate value net with the policy's hidden layers"
    );
    let activation = match h["activation"].as_str() {
        None | Some("relu") => Activation::Relu,
        Some("tanh") => Activation::Tanh,
        Some(other) => panic!("unknown activation {other}"),
    };
    let head = Head::Categorical(*ps.last().expect("sizes"));
    PolicyNets::new(obs_dim, hidden, head, ValueNet::Separate)
        .unwrap()
        .with_activation(activation)
}

/// The optimiser of an A2C fixture's header: Adam (the default) or RMSprop.
fn a2c_optimizer<T: Real>(h: &Value, n: usize) -> Optimizer<T> {
    let lr = num(h, "lr");
    match h["optimizer"].as_str() {
        None | Some("adam") => Optimizer::Adam(Adam::new(n, lr)),
        Some("rmsprop") => {
            Optimizer::RmsProp(RmsProp::new(n, lr, num(h, "rms_alpha"), num(h, "rms_eps")))
        }
        Some(other) => panic!("unknown optimizer {other}"),
    }
}

/// One A2C update `c` from parameters `p` (which must be the fixture's `params_before`):
/// losses, gradient, its norm, the optimiser's step.
fn a2c_update<T: Real>(
    h: &Value,
    c: &Value,
    nets: &PolicyNets,
    p: &mut [T],
    opt: &mut Optimizer<T>,
    t: Tol,
) {
    let before = f64s(&c["params_before"]);
    let (rel, floor) = (t.rel, t.floor);
    close_rel("params before", p, &before, rel, floor);
    assert_eq!(p.len(), nets.n_params());
    let n = rows(&c["obs"]);
    let stride = padded(n);
    let obs_dim = sizes(h, "policy_sizes")[0];
    let (obs, n_read, dim) = feature_major::<T>(&c["obs"], stride);
    assert_eq!((n_read, dim), (n, obs_dim));
    let actions: Vec<usize> = c["actions"]
        .as_array()
        .expect("a")
        .iter()
        .map(|a| a.as_u64().expect("u") as usize)
        .collect();
    let returns: Vec<T> = cast(&f64s(&c["returns"]));
    assert_eq!((actions.len(), returns.len()), (n, n));
    let b = PgBatch {
        obs: &obs,
        stride,
        n,
        actions: PgActions::Discrete(&actions),
        returns: &returns,
        sample_weights: None,
    };
    let coefs = PgCoefs {
        ent_coef: num(h, "ent_coef"),
        vf_coef: num(h, "vf_coef"),
        normalize: false,
    };
    let mut grad = vec![T::zero(); nets.n_params()];
    let l = pg_gradient(nets, p, &b, &coefs, &mut PgWork::default(), &mut grad);
    close_rel(
        "policy loss",
        &[l.policy],
        &[num(c, "policy_loss")],
        rel,
        floor,
    );
    close_rel("entropy", &[l.entropy], &[num(c, "entropy")], rel, floor);
    close_rel(
        "value loss",
        &[l.value],
        &[num(c, "value_loss")],
        rel,
        floor,
    );
    close_rel("gradient", &grad, &f64s(&c["grad"]), rel, floor);
    let max = T::from(num(h, "max_grad_norm")).expect("m");
    let norm = clip_grad_norm(&mut grad, max);
    close_rel("grad norm", &[norm], &[num(c, "grad_norm")], rel, floor);
    opt.step(p, &grad);
    let after = f64s(&c["params_after"]);
    close_rel("params after", p, &after, rel, floor);
    moved_as("params", &before, p, &after, t.step_rel, t.step_floor);
}

fn a2c_case<T: Real>(key: &str, t: Tol) {
    let fx = load_fixture("a2c_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let nets = a2c_nets(h);
    let mut p: Vec<T> = cast(&f64s(&c["params_before"]));
    let mut opt = a2c_optimizer::<T>(h, p.len());
    a2c_update(h, c, &nets, &mut p, &mut opt, t);
}

/// Stable-Baselines3's A2C (`a2c_sb3_update_torch.json`, `scripts/gen_a2c_sb3_fixture.py`):
/// tanh networks and RMSprop, consecutive updates carrying the optimiser's state.
fn a2c_sb3_case<T: Real>(key: &str, t: Tol) {
    let fx = load_fixture("a2c_sb3_update_torch.json");
    let h = &fx["header"];
    let updates = fx[key].as_array().expect("updates");
    assert!(updates.len() >= 2, "consecutive updates");
    let nets = a2c_nets(h);
    let mut p: Vec<T> = cast(&f64s(&updates[0]["params_before"]));
    let mut opt = a2c_optimizer::<T>(h, p.len());
    assert!(
        matches!(opt, Optimizer::RmsProp(_)),
        "the fixture's optimiser"
    );
    for c in updates {
        a2c_update(h, c, &nets, &mut p, &mut opt, t);
    }
}

#[test]
fn a2c_sb3_updates_match_pytorch_f64() {
    a2c_sb3_case::<f64>(
        "float64",
        Tol {
            rel: 1e-10,
            floor: 1e-6,
            step_rel: 1e-10,
            step_floor: 1e-6,
        },
    );
}

#[test]
fn a2c_sb3_updates_match_pytorch_f32() {
    // RMSprop's first steps are ≈ lr/√(1 − α) = 10·lr, about 1 % of the parameters they
    // move, so a change carries the parameters' own f32 rounding ×100: 1e-4 relative.
    a2c_sb3_case::<f32>(
        "float32",
        Tol {
            rel: 1e-5,
            floor: 1e-2,
            step_rel: 1e-4,
            step_floor: 1e-3,
        },
    );
}

#[test]
fn a2c_update_matches_pytorch_f64() {
    a2c_case::<f64>(
        "float64",
        Tol {
            rel: 1e-10,
            floor: 1e-6,
            step_rel: 1e-10,
            step_floor: 1e-6,
        },
    );
}

#[test]
fn a2c_update_matches_pytorch_f32() {
    a2c_case::<f32>(
        "float32",
        Tol {
            rel: 1e-5,
            floor: 1e-2,
            step_rel: 1e-5,
            step_floor: 1e-3,
        },
    );
}

fn ddpg_case<T: Real>(key: &str, t: Tol) {
    let fx = load_fixture("ddpg_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let (asz, csz) = (sizes(h, "actor_sizes"), sizes(h, "critic_sizes"));
    let (obs_dim, act_dim) = (asz[0], *asz.last().expect("sizes"));
    assert_eq!(csz[0], obs_dim + act_dim, "the critic reads [s | a]");
    let pb = &c["params_before"];
    let (actor_b, critic_b) = (f64s(&pb["actor"]), f64s(&pb["critic"]));
    let lr = num(h, "lr");
    let mut nets = DdpgNets::<T>::from_params(
        Mlp::new(&asz).unwrap(),
        Mlp::new(&csz).unwrap(),
        cast(&actor_b),
        cast(&critic_b),
        lr,
        lr,
    );
    let n = rows(&c["obs"]);
    let stride = padded(n);
    let (mut s_a, n_read, dim) = feature_major::<T>(&c["obs"], stride);
    assert_eq!((n_read, dim), (n, obs_dim));
    let acts: Vec<T> = cast(&f64s(&c["actions"]));
    assert_eq!(acts.len(), n * act_dim);
    for j in 0..act_dim {
        let mut arow = vec![T::zero(); stride];
        for k in 0..n {
            arow[k] = acts[k * act_dim + j];
        }
        s_a.extend(arow);
    }
    let (s2, n2, _) = feature_major::<T>(&c["next_obs"], stride);
    assert_eq!(n2, n);
    let r: Vec<T> = cast(&f64s(&c["rewards"]));
    let d: Vec<T> = cast(&f64s(&c["dones"]));
    assert_eq!((r.len(), d.len()), (n, n));
    let b = DdpgBatch {
        n,
        stride,
        s_a: &s_a,
        r: &r,
        terminal: &d,
        s2: &s2,
    };
    let cf = |k: &str| T::from(num(h, k)).expect("cast");
    let l = nets.update(&b, cf("gamma"), cf("tau"));
    let (rel, floor) = (t.rel, t.floor);
    close_rel(
        "critic loss",
        &[l.critic],
        &[num(c, "critic_loss")],
        rel,
        floor,
    );
    close_rel(
        "actor loss",
        &[l.actor],
        &[num(c, "actor_loss")],
        rel,
        floor,
    );
    let (ga, gc) = nets.gradients();
    close_rel("critic grad", gc, &f64s(&c["critic_grad"]), rel, floor);
    close_rel("actor grad", ga, &f64s(&c["actor_grad"]), rel, floor);
    let after = &c["params_after"];
    for (what, before, got) in [
        ("actor", &actor_b, &nets.actor_p),
        ("critic", &critic_b, &nets.critic_p),
        ("actor target", &actor_b, &nets.actor_t),
        ("critic target", &critic_b, &nets.critic_t),
    ] {
        let want = f64s(&after[what.replace(' ', "_")]);
        close_rel(what, got, &want, rel, floor);
        moved_as(what, before, got, &want, t.step_rel, t.step_floor);
    }
}

#[test]
fn ddpg_update_matches_pytorch_f64() {
    ddpg_case::<f64>(
        "float64",
        Tol {
            rel: 1e-10,
            floor: 1e-6,
            step_rel: 1e-10,
            step_floor: 1e-6,
        },
    );
}

#[test]
fn ddpg_update_matches_pytorch_f32() {
    ddpg_case::<f32>(
        "float32",
        Tol {
            rel: 1e-5,
            floor: 1e-2,
            step_rel: 1e-5,
            step_floor: 1e-3,
        },
    );
}
