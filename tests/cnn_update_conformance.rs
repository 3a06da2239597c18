//! Reproduces the two convolutional Double-DQN updates of `cnn_update_torch.json`.

mod common;
use common::{f64s, load_fixture};
use maces::agent::{BatchView, QLearner};
use maces::nn::{Cnn, ConvSpec, Real, padded};
use serde_json::Value;

fn flatten(v: &Value, out: &mut Vec<f64>) {
    match v {
        Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
        x => out.push(x.as_f64().expect("number")),
    }
}

/// PyTorch state dict → our flat layout (c0, c1, c2, l0, l1; weight then bias).
fn params(v: &Value) -> Vec<f64> {
    let mut out = Vec::new();
    for l in ["c0", "c1", "c2", "l0", "l1"] {
        flatten(&v[format!("{l}.weight")], &mut out);
        flatten(&v[format!("{l}.bias")], &mut out);
    }
    out
}

fn cast<T: Real>(v: &[f64]) -> Vec<T> {
    v.iter().map(|x| T::from(*x).expect("cast")).collect()
}

fn close<T: Real>(what: &str, got: &[T], want: &[f64], tol: f64, floor: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0.0f64, |m, w| m.max(w.abs()));
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let g = g.to_f64().expect("f64");
        let err = (g - w).abs() / w.abs().max(floor * scale);
        assert!(
            err <= tol,
            "{what}[{i}]: got {g:e}, want {w:e}, rel err {err:e}"
        );
    }
}

fn run<T: Real>(key: &str, tol: f64, floor: f64) {
    let fx = load_fixture("cnn_update_torch.json");
    let c = ConvSpec::new;
    let net = Cnn::new(
        (4, 36, 36),
        &[c(8, 8, 4), c(16, 4, 2), c(16, 3, 1)],
        &[32],
        4,
    )
    .expect("net");
    let online: Vec<T> = cast(&params(&fx["initial_online"]));
    let target: Vec<T> = cast(&params(&fx["initial_target"]));
    assert_eq!(online.len(), net.n_params());
    let b = &fx["batch"];
    let mut s = Vec::new();
    flatten(&b["s"], &mut s);
    let mut s2 = Vec::new();
    flatten(&b["s2"], &mut s2);
    let (s, s2): (Vec<T>, Vec<T>) = (cast(&s), cast(&s2));
    let a: Vec<usize> = b["a"]
        .as_array()
        .expect("a")
        .iter()
        .map(|v| v.as_u64().expect("a") as usize)
        .collect();
    let r: Vec<T> = cast(&f64s(&b["r"]));
    let term: Vec<T> = cast(&f64s(&b["terminated"]));
    let n = a.len();
    let stride = padded(n);
    // γ 0.97, τ 0.005, lr 2e-4: the generator's constants (gen_cnn_update_fixture.py).
    let mut learner = QLearner::new(net, online, target, 2e-4, 0.97, true, None);
    let tau = T::from(0.005).expect("tau");
    let updates = fx[key].as_array().expect("updates");
    assert!(!updates.is_empty());
    for (k, up) in updates.iter().enumerate() {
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
        assert_eq!(learner.a_star, want_a, "{key} update {k}: a*");
        close(
            &format!("{key} {k} td_target"),
            &learner.y,
            &f64s(&up["td_target"]),
            tol,
            floor,
        );
        let mut q = Vec::new();
        let q_rows = up["q_s"].as_array().expect("q_s");
        assert_eq!(q_rows.len(), a.len(), "one q_s row per sample");
        for (row, &act) in q_rows.iter().zip(&a) {
            q.push(f64s(row)[act]);
        }
        close(
            &format!("{key} {k} q_taken"),
            &learner.q_taken,
            &q,
            tol,
            floor,
        );
        close(
            &format!("{key} {k} loss"),
            &[loss],
            &[up["loss"].as_f64().expect("loss")],
            tol,
            floor,
        );
        close(
            &format!("{key} {k} grads"),
            &learner.grad,
            &params(&up["grads"]),
            tol,
            floor,
        );
        close(
            &format!("{key} {k} online"),
            &learner.online,
            &params(&up["online_after_adam"]),
            tol,
            floor,
        );
        learner.soft_update(tau);
        close(
            &format!("{key} {k} target"),
            &learner.target,
            &params(&up["target_after_soft_update"]),
            tol,
            floor,
        );
    }
}

#[test]
fn float64_cnn_updates_match_pytorch() {
    run::<f64>("float64_updates", 1e-10, 1e-6);
}

#[test]
fn float32_cnn_updates_match_pytorch() {
    // Values near zero (cancelling sums) are judged against 1e-3 of the largest magnitude.
    run::<f32>("float32_updates", 1e-4, 1e-3);
}
