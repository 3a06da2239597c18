//! Reproduces the three PyTorch Double-DQN updates of `dqn_update_torch.json` in f64 and f32.

mod common;
use common::{cast, close_rel as close, f64s, flat_state_dict as flat, load_fixture};
use common::{feature_major, mlp_sizes as sizes};
use maces::agent::{BatchView, QLearner};
use maces::nn::{Activations, Mlp, Real, padded};

fn run<T: Real>(key: &str, tol: f64, floor: f64) {
    let fx = load_fixture("dqn_update_torch.json");
    let hp = &fx["header"]["hyperparameters"];
    let sz = sizes(&fx["initial_online"]);
    assert_eq!(sz, sizes(&fx["initial_target"]));
    let n_actions = *sz.last().expect("sizes");
    let net = Mlp::new(&sz).expect("net");
    let online: Vec<T> = cast(&flat(&fx["initial_online"]));
    let target: Vec<T> = cast(&flat(&fx["initial_target"]));
    assert_eq!(online.len(), net.n_params());
    let lr = hp["lr"].as_f64().expect("lr");
    let gamma = hp["gamma"].as_f64().expect("gamma");
    let tau = T::from(hp["tau"].as_f64().expect("tau")).expect("tau");
    let mut learner = QLearner::new(net.clone(), online, target, lr, gamma, true, None);
    let updates = fx[key].as_array().expect("updates");
    let batches = fx["batches"].as_array().expect("batches");
    assert!(!updates.is_empty());
    assert_eq!(updates.len(), batches.len(), "one batch per update");
    for (k, (up, b)) in updates.iter().zip(batches).enumerate() {
        let n = b["a"].as_array().expect("a").len();
        let stride = padded(n);
        let s: Vec<T> = feature_major(&b["s"], stride).0;
        let s2: Vec<T> = feature_major(&b["s2"], stride).0;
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
        assert_eq!(want_q.len(), n, "{key} update {k}: one q_s row per sample");
        for (bi, row) in want_q.iter().enumerate() {
            let got: Vec<T> = (0..n_actions).map(|o| q_s[o * stride + bi]).collect();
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
