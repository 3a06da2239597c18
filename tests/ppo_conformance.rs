//! PPO mini-batch updates against PyTorch (`ppo_update_torch.json`, made by
//! `scripts/gen_ppo_fixture.py`, SB3's PPO.train loss): the clipped surrogate, the entropy
//! and (clipped) value losses, the clipped gradient and the Adam step, for a categorical and
//! a Gaussian head, in f64 (to 1e-9) and f32 (to 1e-5), relative with a floor, the Adam
//! step as a change of every parameter. Sizes and hyperparameters come from the fixture.

mod common;
use common::{cast, close_rel, f64s, feature_major, load_fixture, moved_as};
use maces::agent::{
    Head, PgActions, PgWork, PolicyNets, PpoBatch, PpoCoefs, ValueNet, ppo_gradient,
};
use maces::nn::{Activation, Adam, Real, clip_grad_norm, padded};

/// Relative tolerance, the floor for values, and the floor for parameter changes.
struct Tol(f64, f64, f64);

fn ppo_case<T: Real>(key: &str, Tol(tol, floor, step_floor): Tol) {
    let fx = load_fixture("ppo_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let k = c["k"].as_u64().expect("k") as usize;
    let gaussian = c["head"] == "gaussian";
    let head = if gaussian {
        Head::Gaussian(k)
    } else {
        Head::Categorical(k)
    };
    let obs_dim = h["obs_dim"].as_u64().expect("obs_dim") as usize;
    let hidden: Vec<usize> = f64s(&h["hidden"]).iter().map(|x| *x as usize).collect();
    assert_eq!(h["activation"], "tanh", "the fixture's hidden activation");
    let nets = PolicyNets::new(obs_dim, &hidden, head, ValueNet::Separate)
        .unwrap()
        .with_activation(Activation::Tanh);
    let before = f64s(&c["params_before"]);
    let mut p: Vec<T> = cast(&before);
    assert_eq!(p.len(), nets.n_params(), "{key}: parameter count");
    let n = c["obs"].as_array().expect("obs").len();
    let stride = padded(n);
    let (obs, n_read, dim) = feature_major::<T>(&c["obs"], stride);
    assert_eq!((n_read, dim), (n, obs_dim));
    let discrete: Vec<usize> = if gaussian {
        Vec::new()
    } else {
        c["actions"]
            .as_array()
            .expect("actions")
            .iter()
            .map(|a| a.as_u64().expect("index") as usize)
            .collect()
    };
    let continuous = if gaussian {
        let (a, na, ad) = feature_major::<T>(&c["actions"], stride);
        assert_eq!((na, ad), (n, k));
        a
    } else {
        assert_eq!(discrete.len(), n);
        Vec::new()
    };
    let actions = if gaussian {
        PgActions::Continuous(&continuous)
    } else {
        PgActions::Discrete(&discrete)
    };
    let v = |name: &str| cast::<T>(&f64s(&c[name]));
    let (old_log_prob, advantages, returns, old_values) = (
        v("old_log_prob"),
        v("advantages"),
        v("returns"),
        v("old_values"),
    );
    for (what, x) in [
        ("old_log_prob", &old_log_prob),
        ("advantages", &advantages),
        ("returns", &returns),
        ("old_values", &old_values),
    ] {
        assert_eq!(x.len(), n, "{key}: {what}");
    }
    let b = PpoBatch {
        obs: &obs,
        stride,
        n,
        actions,
        old_log_prob: &old_log_prob,
        advantages: &advantages,
        returns: &returns,
        old_values: &old_values,
    };
    let f = |name: &str| h[name].as_f64().expect(name);
    let coefs = PpoCoefs {
        clip: f("clip_range"),
        clip_vf: c["clip_range_vf"].as_f64(),
        ent_coef: f("ent_coef"),
        vf_coef: f("vf_coef"),
        normalize: true,
    };
    let mut grad = vec![T::zero(); nets.n_params()];
    let l = ppo_gradient(&nets, &p, &b, &coefs, &mut PgWork::default(), &mut grad);
    let num = |name: &str| c[name].as_f64().expect(name);
    close_rel(
        &format!("{key}: policy loss"),
        &[l.policy],
        &[num("policy_loss")],
        tol,
        floor,
    );
    close_rel(
        &format!("{key}: value loss"),
        &[l.value],
        &[num("value_loss")],
        tol,
        floor,
    );
    close_rel(
        &format!("{key}: entropy"),
        &[l.entropy],
        &[num("entropy")],
        tol,
        floor,
    );
    let norm = clip_grad_norm(&mut grad, T::from(f("max_grad_norm")).expect("cast"));
    close_rel(
        &format!("{key}: grad norm"),
        &[norm],
        &[num("grad_norm")],
        tol,
        floor,
    );
    close_rel(
        &format!("{key}: clipped grad"),
        &grad,
        &f64s(&c["grad_clipped"]),
        tol,
        floor,
    );
    let mut adam = Adam::<T>::with_eps(p.len(), f("lr"), f("adam_eps"));
    adam.step(&mut p, &grad);
    let after = f64s(&c["params_after"]);
    close_rel(&format!("{key}: params after"), &p, &after, tol, floor);
    moved_as(
        &format!("{key}: params"),
        &before,
        &p,
        &after,
        tol,
        step_floor,
    );
}

const F64: Tol = Tol(1e-9, 1e-3, 1e-6);
// A change in f32 is known to about one ulp of the parameter it moves.
const F32: Tol = Tol(1e-5, 1e-2, 1e-2);

#[test]
fn ppo_categorical_update_with_value_clip_matches_pytorch_f64() {
    ppo_case::<f64>("categorical_float64", F64);
}

#[test]
fn ppo_categorical_update_with_value_clip_matches_pytorch_f32() {
    ppo_case::<f32>("categorical_float32", F32);
}

#[test]
fn ppo_gaussian_update_matches_pytorch_f64() {
    ppo_case::<f64>("gaussian_float64", F64);
}

#[test]
fn ppo_gaussian_update_matches_pytorch_f32() {
    ppo_case::<f32>("gaussian_float32", F32);
}
