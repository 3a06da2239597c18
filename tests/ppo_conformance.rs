//! PPO mini-batch updates against PyTorch (`ppo_update_torch.json`, made by
//! `scripts/gen_ppo_fixture.py`, SB3's PPO.train loss): the clipped surrogate, the entropy
//! and (clipped) value losses, the clipped gradient and the Adam step, for a categorical and
//! a Gaussian head, in f64 (to 1e-9) and f32 (to 1e-5 relative).

mod common;
use common::{cast, close, f64s, feature_major, load_fixture};
use maces::agent::{
    Head, PgActions, PgWork, PolicyNets, PpoBatch, PpoCoefs, ValueNet, ppo_gradient,
};
use maces::nn::{Activation, Adam, Real, clip_grad_norm, padded};

fn ppo_case<T: Real>(key: &str, tol: f64) {
    let fx = load_fixture("ppo_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let k = c["k"].as_u64().expect("k") as usize;
    let gaussian = c["head"] == "gaussian";
    let head = if gaussian {
        Head::Gaussian(k)
    } else {
        Head::Categorical(k)
    };
    let nets = PolicyNets::new(4, &[16, 8], head, ValueNet::Separate)
        .unwrap()
        .with_activation(Activation::Tanh);
    let mut p: Vec<T> = cast(&f64s(&c["params_before"]));
    assert_eq!(p.len(), nets.n_params(), "{key}: parameter count");
    let stride = padded(10);
    let (obs, n, _) = feature_major::<T>(&c["obs"], stride);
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
        feature_major::<T>(&c["actions"], stride).0
    } else {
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
    close(
        &format!("{key}: policy loss"),
        &[l.policy],
        &[num("policy_loss")],
        tol,
    );
    close(
        &format!("{key}: value loss"),
        &[l.value],
        &[num("value_loss")],
        tol,
    );
    close(
        &format!("{key}: entropy"),
        &[l.entropy],
        &[num("entropy")],
        tol,
    );
    let norm = clip_grad_norm(&mut grad, T::from(f("max_grad_norm")).expect("cast"));
    close(
        &format!("{key}: grad norm"),
        &[norm],
        &[num("grad_norm")],
        tol,
    );
    close(
        &format!("{key}: clipped grad"),
        &grad,
        &f64s(&c["grad_clipped"]),
        tol,
    );
    let mut adam = Adam::<T>::with_eps(p.len(), f("lr"), f("adam_eps"));
    adam.step(&mut p, &grad);
    close(
        &format!("{key}: params after"),
        &p,
        &f64s(&c["params_after"]),
        tol,
    );
}

#[test]
fn ppo_categorical_update_with_value_clip_matches_pytorch_f64() {
    ppo_case::<f64>("categorical_float64", 1e-9);
}

#[test]
fn ppo_categorical_update_with_value_clip_matches_pytorch_f32() {
    ppo_case::<f32>("categorical_float32", 1e-5);
}

#[test]
fn ppo_gaussian_update_matches_pytorch_f64() {
    ppo_case::<f64>("gaussian_float64", 1e-9);
}

#[test]
fn ppo_gaussian_update_matches_pytorch_f32() {
    ppo_case::<f32>("gaussian_float32", 1e-5);
}
