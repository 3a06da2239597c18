//! One A2C update and one DDPG update against PyTorch (`a2c_update_torch.json`,
//! `ddpg_update_torch.json`, made by `scripts/gen_pg_ddpg_fixtures.py`), in f64 (to ~1e-10)
//! and in f32 (to ~1e-4 relative: PyTorch's summation order is not specified).

mod common;
use common::{cast, close, f64s, feature_major, load_fixture};
use maces::agent::{
    DdpgBatch, DdpgNets, Head, PgActions, PgBatch, PgCoefs, PgWork, PolicyNets, ValueNet,
    pg_gradient,
};
use maces::nn::{Adam, Mlp, Real, clip_grad_norm, padded};

fn a2c_case<T: Real>(key: &str, tol: f64) {
    let fx = load_fixture("a2c_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let nets = PolicyNets::new(4, &[16, 8], Head::Categorical(3), ValueNet::Separate).unwrap();
    let mut p: Vec<T> = cast(&f64s(&c["params_before"]));
    assert_eq!(p.len(), nets.n_params());
    let stride = padded(10);
    let (obs, n, _) = feature_major::<T>(&c["obs"], stride);
    let actions: Vec<usize> = c["actions"]
        .as_array()
        .expect("a")
        .iter()
        .map(|a| a.as_u64().expect("u") as usize)
        .collect();
    let returns: Vec<T> = cast(&f64s(&c["returns"]));
    let b = PgBatch {
        obs: &obs,
        stride,
        n,
        actions: PgActions::Discrete(&actions),
        returns: &returns,
    };
    let coefs = PgCoefs {
        ent_coef: h["ent_coef"].as_f64().expect("ent"),
        vf_coef: h["vf_coef"].as_f64().expect("vf"),
        normalize: false,
    };
    let mut grad = vec![T::zero(); nets.n_params()];
    let l = pg_gradient(&nets, &p, &b, &coefs, &mut PgWork::default(), &mut grad);
    close(
        "policy loss",
        &[l.policy],
        &[c["policy_loss"].as_f64().expect("l")],
        tol,
    );
    close(
        "entropy",
        &[l.entropy],
        &[c["entropy"].as_f64().expect("e")],
        tol,
    );
    close(
        "value loss",
        &[l.value],
        &[c["value_loss"].as_f64().expect("v")],
        tol,
    );
    close("gradient", &grad, &f64s(&c["grad"]), tol);
    let max = T::from(h["max_grad_norm"].as_f64().expect("m")).expect("m");
    let norm = clip_grad_norm(&mut grad, max);
    close(
        "grad norm",
        &[norm],
        &[c["grad_norm"].as_f64().expect("n")],
        tol,
    );
    let mut adam = Adam::<T>::new(p.len(), h["lr"].as_f64().expect("lr"));
    adam.step(&mut p, &grad);
    close("params after", &p, &f64s(&c["params_after"]), tol);
}

#[test]
fn a2c_update_matches_pytorch_f64() {
    a2c_case::<f64>("float64", 1e-10);
}

#[test]
fn a2c_update_matches_pytorch_f32() {
    a2c_case::<f32>("float32", 1e-4);
}

fn ddpg_case<T: Real>(key: &str, tol: f64) {
    let fx = load_fixture("ddpg_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let pb = &c["params_before"];
    let lr = h["lr"].as_f64().expect("lr");
    let mut nets = DdpgNets::<T>::from_params(
        Mlp::new(&[3, 16, 12, 1]).unwrap(),
        Mlp::new(&[4, 16, 12, 1]).unwrap(),
        cast(&f64s(&pb["actor"])),
        cast(&f64s(&pb["critic"])),
        lr,
        lr,
    );
    let stride = padded(12);
    let (mut s_a, n, _) = feature_major::<T>(&c["obs"], stride);
    let acts: Vec<T> = cast(&f64s(&c["actions"]));
    let mut arow = vec![T::zero(); stride];
    arow[..n].copy_from_slice(&acts);
    s_a.extend(arow);
    let (s2, _, _) = feature_major::<T>(&c["next_obs"], stride);
    let r: Vec<T> = cast(&f64s(&c["rewards"]));
    let d: Vec<T> = cast(&f64s(&c["dones"]));
    let b = DdpgBatch {
        n,
        stride,
        s_a: &s_a,
        r: &r,
        terminal: &d,
        s2: &s2,
    };
    let cf = |k: &str| T::from(h[k].as_f64().expect(k)).expect("cast");
    let l = nets.update(&b, cf("gamma"), cf("tau"));
    close(
        "critic loss",
        &[l.critic],
        &[c["critic_loss"].as_f64().expect("c")],
        tol,
    );
    close(
        "actor loss",
        &[l.actor],
        &[c["actor_loss"].as_f64().expect("a")],
        tol,
    );
    let after = &c["params_after"];
    close("actor", &nets.actor_p, &f64s(&after["actor"]), tol);
    close("critic", &nets.critic_p, &f64s(&after["critic"]), tol);
    close(
        "actor target",
        &nets.actor_t,
        &f64s(&after["actor_target"]),
        tol,
    );
    close(
        "critic target",
        &nets.critic_t,
        &f64s(&after["critic_target"]),
        tol,
    );
}

#[test]
fn ddpg_update_matches_pytorch_f64() {
    ddpg_case::<f64>("float64", 1e-10);
}

#[test]
fn ddpg_update_matches_pytorch_f32() {
    ddpg_case::<f32>("float32", 1e-4);
}
