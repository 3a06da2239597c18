//! DQN's options against PyTorch (`dqn_options_torch.json`, made by
//! `scripts/gen_dqn_options_fixture.py`): the Huber loss, the dueling head, plain-DQN targets
//! with a linear learning-rate schedule, Huber with importance weights, and 3-step returns
//! (our sums of each sample's rewards, its γ^k bootstrap), each three
//! consecutive updates in f64 and f32. Every case's sizes and settings come from the fixture.

mod common;
use common::{cast, close_rel as close, f64s, feature_major, flat_state_dict as flat};
use common::{load_fixture, mlp_sizes, moved_as};
use maces::agent::{BatchView, QLearner, Schedule, TdLoss, bootstrap_share, n_step_return};
use maces::nn::{Mlp, Real, padded};
use serde_json::Value;

fn ints(v: &Value) -> Vec<usize> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_u64().expect("an integer") as usize)
        .collect()
}

/// How close is close: relative `tol` with `floor` (values), and for parameter changes,
/// relative `step_tol` with `step_floor` (a step is far smaller than the parameters it
/// moves, so its error is the parameters' rounding).
struct Tol {
    tol: f64,
    floor: f64,
    step_tol: f64,
    step_floor: f64,
}

/// Replays every case of the fixture's `key` updates (`float64_updates` or
/// `float32_updates`) in `T`.
fn run<T: Real>(key: &str, t: Tol) {
    let Tol {
        tol,
        floor,
        step_tol,
        step_floor,
    } = t;
    let fx = load_fixture("dqn_options_torch.json");
    let cases = fx["cases"].as_array().expect("cases");
    assert!(!cases.is_empty(), "the fixture holds cases");
    for case in cases {
        let cfg = &case["config"];
        let name = cfg["name"].as_str().expect("name");
        let f = |k: &str| cfg[k].as_f64().unwrap_or_else(|| panic!("{name}: {k}"));
        let b = |k: &str| cfg[k].as_bool().unwrap_or_else(|| panic!("{name}: {k}"));
        let dueling = b("dueling");
        let loss = match cfg["loss"].as_str() {
            Some("huber") => TdLoss::Huber,
            Some("mse") => TdLoss::Mse,
            other => panic!("{name}: unknown loss {other:?}"),
        };
        let sizes = mlp_sizes(&case["initial_online"]);
        assert_eq!(sizes, mlp_sizes(&case["initial_target"]), "{name}");
        let want_sizes: Vec<usize> = ints(&cfg["sizes"]);
        let n_actions = *want_sizes.last().expect("sizes");
        // A dueling net's last layer has the value output beside the advantages.
        assert_eq!(
            sizes.last(),
            Some(&(n_actions + usize::from(dueling))),
            "{name}"
        );
        let net = Mlp::new(&sizes).expect("net");
        let online: Vec<T> = cast(&flat(&case["initial_online"]));
        let target: Vec<T> = cast(&flat(&case["initial_target"]));
        let lr = f("lr");
        let mut l = QLearner::new(net, online, target, lr, f("gamma"), b("double"), None)
            .with_loss(loss)
            .with_dueling(dueling);
        assert_eq!(l.n_actions(), n_actions, "{name}");
        let tau = T::from(f("tau")).expect("tau");
        let updates = case[key].as_array().expect("updates");
        let batches = case["batches"].as_array().expect("batches");
        assert!(!updates.is_empty(), "{name}: updates");
        assert_eq!(updates.len(), batches.len(), "{name}: one batch per update");
        for (k, (up, bt)) in updates.iter().zip(batches).enumerate() {
            let what = |x: &str| format!("{name} {key} update {k} {x}");
            let n = bt["a"].as_array().expect("a").len();
            let stride = padded(n);
            let s: Vec<T> = feature_major(&bt["s"], stride).0;
            let s2: Vec<T> = feature_major(&bt["s2"], stride).0;
            let a = ints(&bt["a"]);
            let mut r: Vec<T> = cast(&f64s(&bt["r"]));
            let mut term: Vec<T> = cast(&f64s(&bt["terminated"]));
            // n-step returns: our sums of the rewards each sample holds, and the γ^k
            // bootstrap carried by the terminal column.
            if let Some(ks) = bt.get("k").filter(|k| !k.is_null()) {
                let (ks, gamma) = (ints(ks), f("gamma"));
                let seqs = bt["rewards"].as_array().expect("rewards");
                assert_eq!((ks.len(), seqs.len()), (n, n), "{}", what("k"));
                let sums: Vec<f64> = seqs
                    .iter()
                    .map(|q| n_step_return(gamma, &f64s(q)))
                    .collect();
                assert!(seqs.iter().zip(&ks).all(|(q, k)| f64s(q).len() == *k));
                close(&what("n-step r"), &sums, &f64s(&bt["r"]), 1e-13, 1e-12);
                r = cast(&sums);
                let shares: Vec<f64> = ks
                    .iter()
                    .zip(f64s(&bt["terminated"]))
                    .map(|(&k, d)| bootstrap_share(gamma, k, d != 0.0))
                    .collect();
                term = cast(&shares);
            }
            let w: Option<Vec<T>> = (!bt["w"].is_null()).then(|| cast(&f64s(&bt["w"])));
            // The learning rate of this step: the schedule's value at the fixture's step.
            let step_lr = match cfg["schedule"].as_object() {
                None => lr,
                Some(sch) => {
                    let total = sch["total"].as_u64().expect("total");
                    let at = ints(&sch["steps"])[k] as u64;
                    Schedule::Linear.at(lr, at, total)
                }
            };
            close(
                &what("lr"),
                &[step_lr],
                &[up["lr"].as_f64().expect("lr")],
                1e-15,
                1e-8,
            );
            l.adam.set_lr(step_lr);
            // Q(s, ·) before the update, sample by sample through the acting path.
            let rows = up["q_s"].as_array().expect("q_s");
            assert_eq!(rows.len(), n, "{}", what("q_s rows"));
            for (i, row) in rows.iter().enumerate() {
                let obs: Vec<T> = (0..sizes[0]).map(|d| s[d * stride + i]).collect();
                let got = l.q_values(&obs);
                close(&what(&format!("q_s[{i}]")), &got, &f64s(row), tol, floor);
            }
            let before_online: Vec<f64> = l.online.iter().map(|x| x.to_f64().expect("f")).collect();
            let before_target: Vec<f64> = l.target.iter().map(|x| x.to_f64().expect("f")).collect();
            let view = BatchView {
                n,
                stride,
                s: &s,
                a: &a,
                r: &r,
                terminal: &term,
                s2: &s2,
                w: w.as_deref(),
            };
            let got_loss = l.update(&view);
            assert_eq!(l.a_star, ints(&up["a_star"]), "{}", what("a*"));
            close(
                &what("td_target"),
                &l.y,
                &f64s(&up["td_target"]),
                tol,
                floor,
            );
            close(
                &what("q_taken"),
                &l.q_taken,
                &f64s(&up["q_taken"]),
                tol,
                floor,
            );
            let want_loss = up["loss"].as_f64().expect("loss");
            close(&what("loss"), &[got_loss], &[want_loss], tol, floor);
            close(&what("grads"), &l.grad, &flat(&up["grads"]), tol, floor);
            let want_online = flat(&up["online_after_adam"]);
            close(&what("online"), &l.online, &want_online, tol, floor);
            let (o, bo) = (&l.online, &before_online);
            moved_as(&what("online"), bo, o, &want_online, step_tol, step_floor);
            l.soft_update(tau);
            let want_target = flat(&up["target_after_soft_update"]);
            close(&what("target"), &l.target, &want_target, tol, floor);
            let (tg, bt) = (&l.target, &before_target);
            moved_as(&what("target"), bt, tg, &want_target, step_tol, step_floor);
        }
    }
}

#[test]
fn float64_updates_match_pytorch() {
    let t = Tol {
        tol: 1e-12,
        floor: 1e-8,
        step_tol: 1e-10,
        step_floor: 1e-6,
    };
    run::<f64>("float64_updates", t);
}

#[test]
fn float32_updates_match_pytorch() {
    // Values near zero come from cancelling sums of O(1) terms (the dueling head's
    // V + A − mean(A) most of all), whose f32 error follows their terms: judged against 0.1.
    let t = Tol {
        tol: 1e-5,
        floor: 1e-1,
        step_tol: 1e-4,
        step_floor: 1e-3,
    };
    run::<f32>("float32_updates", t);
}
