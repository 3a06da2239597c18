//! Reproduces the three PyTorch Double-DQN updates of `dqn_update_torch.json` in f64 and f32.

mod common;
use common::{f64s, load_fixture};
use maces::agent::{BatchView, QLearner};
use maces::nn::{Activations, Mlp, Real, padded};
use serde_json::Value;

const LAYERS: [&str; 3] = ["l0", "l1", "l2"];

/// Flattens a PyTorch state dict into our layout (per layer: W[out][in], then b).
fn flat(params: &Value) -> Vec<f64> {
    let mut out = Vec::new();
    for l in LAYERS {
        for row in params[format!("{l}.weight")].as_array().expect("weight") {
            out.extend(f64s(row));
        }
        out.extend(f64s(&params[format!("{l}.bias")]));
    }
    out
}

/// Rows of a 2-D array into feature-major `[col][stride]`.
fn feature_major<T: Real>(rows: &Value, stride: usize) -> Vec<T> {
    let rows = rows.as_array().expect("rows");
    let d = rows[0].as_array().expect("row").len();
    let mut out = vec![T::zero(); d * stride];
    for (b, r) in rows.iter().enumerate() {
        for (k, v) in f64s(r).into_iter().enumerate() {
            out[k * stride + b] = T::from(v).expect("cast");
        }
    }
    out
}

fn cast<T: Real>(v: &[f64]) -> Vec<T> {
    v.iter().map(|x| T::from(*x).expect("cast")).collect()
}

/// Asserts |got − want| ≤ tol · max(|want|, floor) elementwise.
fn close<T: Real>(what: &str, got: &[T], want: &[f64], tol: f64, floor: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let g = g.to_f64().expect("f64");
        let err = (g - w).abs() / w.abs().max(floor);
        assert!(
            err <= tol,
            "{what}[{i}]: got {g:e}, want {w:e}, rel err {err:e} > {tol:e}"
        );
    }
}

fn run<T: Real>(key: &str, tol: f64, floor: f64) {
    let fx = load_fixture("dqn_update_torch.json");
    let hp = &fx["header"]["hyperparameters"];
    let net = Mlp::new(&[4, 16, 8, 2]).expect("net");
    let online: Vec<T> = cast(&flat(&fx["initial_online"]));
    let target: Vec<T> = cast(&flat(&fx["initial_target"]));
    assert_eq!(online.len(), net.n_params());
    let lr = hp["lr"].as_f64().expect("lr");
    let gamma = hp["gamma"].as_f64().expect("gamma");
    let tau = T::from(hp["tau"].as_f64().expect("tau")).expect("tau");
    let mut learner = QLearner::new(net.clone(), online, target, lr, gamma, true, None);
    let updates = fx[key].as_array().expect("updates");
    let batches = fx["batches"].as_array().expect("batches");
    assert_eq!(updates.len(), 3);
    for (k, (up, b)) in updates.iter().zip(batches).enumerate() {
        let n = b["a"].as_array().expect("a").len();
        let stride = padded(n);
        let s: Vec<T> = feature_major(&b["s"], stride);
        let s2: Vec<T> = feature_major(&b["s2"], stride);
        let a: Vec<usize> = b["a"]
            .as_array()
            .expect("a")
            .iter()
            .map(|v| v.as_u64().expect("a") as usize)
            .collect();
        let r: Vec<T> = cast(&f64s(&b["r"]));
        let term: Vec<T> = cast(&f64s(&b["terminated"]));

        // Q values before the update, from the same forward code the learner uses.
        let mut acts = Activations::default();
        let q_s = net.forward(&learner.online, &s, stride, &mut acts).to_vec();
        let want_q: Vec<Vec<f64>> = up["q_s"]
            .as_array()
            .expect("q_s")
            .iter()
            .map(f64s)
            .collect();
        for (bi, row) in want_q.iter().enumerate() {
            let got: Vec<T> = (0..2).map(|o| q_s[o * stride + bi]).collect();
            close(
                &format!("{key} update {k} q_s row {bi}"),
                &got,
                row,
                tol,
                floor,
            );
        }

        let view = BatchView {
            n,
            stride,
            s: &s,
            a: &a,
            r: &r,
            terminal: &term,
            s2: &s2,
            w: None,
        };
        let loss = learner.update(&view);
        let want_a: Vec<usize> = up["a_star"]
            .as_array()
            .expect("a*")
            .iter()
            .map(|v| v.as_u64().expect("a*") as usize)
            .collect();
        assert_eq!(learner.a_star, want_a, "{key} update {k} a*");
        close(
            &format!("{key} update {k} td_target"),
            &learner.y,
            &f64s(&up["td_target"]),
            tol,
            floor,
        );
        close(
            &format!("{key} update {k} q_taken"),
            &learner.q_taken,
            &f64s(&up["q_taken"]),
            tol,
            floor,
        );
        close(
            &format!("{key} update {k} loss"),
            &[loss],
            &[up["loss"].as_f64().expect("loss")],
            tol,
            floor,
        );
        close(
            &format!("{key} update {k} grads"),
            &learner.grad,
            &flat(&up["grads"]),
            tol,
            floor,
        );
        close(
            &format!("{key} update {k} online"),
            &learner.online,
            &flat(&up["online_after_adam"]),
            tol,
            floor,
        );
        learner.soft_update(tau);
        close(
            &format!("{key} update {k} target"),
            &learner.target,
            &flat(&up["target_after_soft_update"]),
            tol,
            floor,
        );
    }
}

#[test]
fn float64_updates_match_pytorch() {
    run::<f64>("float64_updates", 1e-12, 1e-8);
}

#[test]
fn float32_updates_match_pytorch() {
    // Values near zero come from cancelling sums of O(0.1) terms: judge them against 1e-2.
    run::<f32>("float32_updates", 1e-5, 1e-2);
}
