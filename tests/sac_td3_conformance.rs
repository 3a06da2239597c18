//! TD3 and SAC updates against PyTorch (`td3_update_torch.json`, `sac_update_torch.json`,
//! made by `scripts/gen_sac_td3_fixtures.py`): losses, Adam steps of actor, critics and
//! temperature, and every parameter's change (the Polyak targets' included), relative with a
//! floor, in f64 (to 1e-9) and f32 (to 1e-5). Sizes and hyperparameters come from the fixture.

mod common;
use common::{cast, close_rel, f64s, feature_major, load_fixture, moved_as};
use maces::agent::{BoxBatch, SacNets, Td3Nets, Temperature};
use maces::nn::{Mlp, Real, padded};

/// The fixture's batch: `[s | a]` and s′ feature-major, rewards and dones.
struct Data<T> {
    n: usize,
    stride: usize,
    s_a: Vec<T>,
    s2: Vec<T>,
    r: Vec<T>,
    d: Vec<T>,
}

impl<T: Real> Data<T> {
    /// The batch of case `c` for networks of `critic_sizes` (`[s | a]` in).
    fn of(c: &serde_json::Value, critic_sizes: &[usize]) -> Self {
        let n = c["obs"].as_array().expect("obs").len();
        let stride = padded(n);
        let (mut s_a, n_read, od) = feature_major::<T>(&c["obs"], stride);
        assert_eq!(n_read, n);
        let ad = critic_sizes[0] - od;
        let acts = cast::<T>(&f64s(&c["actions"]));
        assert_eq!(acts.len(), n * ad, "actions: n × act_dim values");
        for j in 0..ad {
            let mut arow = vec![T::zero(); stride];
            for (k, x) in arow[..n].iter_mut().enumerate() {
                *x = acts[k * ad + j];
            }
            s_a.extend(arow);
        }
        let (s2, n2, _) = feature_major::<T>(&c["next_obs"], stride);
        assert_eq!(n2, n);
        Data {
            n,
            stride,
            s_a,
            s2,
            r: cast(&f64s(&c["rewards"])),
            d: cast(&f64s(&c["dones"])),
        }
    }
    fn batch(&self) -> BoxBatch<'_, T> {
        BoxBatch {
            n: self.n,
            stride: self.stride,
            s_a: &self.s_a,
            r: &self.r,
            terminal: &self.d,
            s2: &self.s2,
        }
    }
    /// One `[act][stride]` row from a JSON list of n values.
    fn lanes(&self, v: &serde_json::Value) -> Vec<T> {
        let mut row = vec![T::zero(); self.stride];
        let vals = cast::<T>(&f64s(v));
        assert_eq!(vals.len(), self.n, "one value per sample");
        row[..self.n].copy_from_slice(&vals);
        row
    }
}

fn num<T: Real>(v: &serde_json::Value) -> T {
    T::from(v.as_f64().expect("number")).expect("cast")
}

fn sizes(h: &serde_json::Value, key: &str) -> Vec<usize> {
    h[key]
        .as_array()
        .unwrap_or_else(|| panic!("header {key}"))
        .iter()
        .map(|x| x.as_u64().expect("size") as usize)
        .collect()
}

/// Relative tolerance, the floor for values, and the floor for parameter changes.
#[derive(Clone, Copy)]
struct Tol {
    rel: f64,
    floor: f64,
    step_floor: f64,
}

const F64: Tol = Tol {
    rel: 1e-9,
    floor: 1e-3,
    step_floor: 1e-6,
};
// A change in f32 is known to about one ulp of the parameter it moves (3e-8 at 0.5).
const F32: Tol = Tol {
    rel: 1e-5,
    floor: 1e-2,
    step_floor: 1e-2,
};

/// Values and their change from `before`, both against the fixture.
fn check_params<T: Real>(what: &str, before: &[f64], got: &[T], want: &[f64], t: Tol) {
    close_rel(what, got, want, t.rel, t.floor);
    moved_as(what, before, got, want, t.rel, t.step_floor);
}

fn td3_case<T: Real>(key: &str, t: Tol) {
    let fx = load_fixture("td3_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let csz = sizes(h, "critic_sizes");
    let (mut actor_b, mut critic_b) = (
        f64s(&c["params_before"]["actor"]),
        f64s(&c["params_before"]["critic"]),
    );
    let (mut actor_tb, mut critic_tb) = (actor_b.clone(), critic_b.clone());
    let mut nets = Td3Nets::<T>::from_params(
        Mlp::new(&sizes(h, "actor_sizes")).unwrap(),
        Mlp::new(&csz).unwrap(),
        cast(&actor_b),
        cast(&critic_b),
        h["lr"].as_f64().expect("lr"),
        h["policy_delay"].as_u64().expect("delay"),
    );
    let data = Data::<T>::of(c, &csz);
    let updates = c["updates"].as_array().expect("updates");
    assert!(!updates.is_empty());
    for (k, u) in updates.iter().enumerate() {
        let noise = data.lanes(&u["noise"]);
        let l = nets.update(&data.batch(), &noise, num(&h["gamma"]), num(&h["tau"]));
        let at = |what: &str| format!("update {}: {what}", k + 1);
        let want_c: f64 = num(&u["critic_loss"]);
        close_rel(&at("critic loss"), &[l.critic], &[want_c], t.rel, t.floor);
        assert_eq!(
            l.actor.is_some(),
            u.get("actor_loss").is_some(),
            "{}",
            at("actor moved on the delay's schedule")
        );
        if let Some(a) = l.actor {
            let want_a: f64 = num(&u["actor_loss"]);
            close_rel(&at("actor loss"), &[a], &[want_a], t.rel, t.floor);
        }
        let after = &u["params_after"];
        let (wa, wc) = (f64s(&after["actor"]), f64s(&after["critic"]));
        let (wat, wct) = (f64s(&after["actor_target"]), f64s(&after["critic_target"]));
        check_params(&at("critics"), &critic_b, &nets.critic.params, &wc, t);
        if l.actor.is_some() {
            check_params(&at("actor"), &actor_b, &nets.actor_p, &wa, t);
            check_params(&at("actor target"), &actor_tb, &nets.actor_t, &wat, t);
            check_params(
                &at("critic targets"),
                &critic_tb,
                &nets.critic.target,
                &wct,
                t,
            );
        } else {
            // Off the delay's schedule neither the actor nor any target moves (SB3's TD3).
            for (what, got, want, before) in [
                ("actor", &nets.actor_p, &wa, &actor_b),
                ("actor target", &nets.actor_t, &wat, &actor_tb),
                ("critic targets", &nets.critic.target, &wct, &critic_tb),
            ] {
                assert_eq!(
                    want,
                    before,
                    "{}",
                    at(&format!("the fixture's {what} stayed"))
                );
                close_rel(&at(what), got, want, 0.0, 1.0);
            }
        }
        (actor_b, critic_b, actor_tb, critic_tb) = (wa, wc, wat, wct);
    }
}

#[test]
fn td3_updates_match_pytorch_f64() {
    td3_case::<f64>("float64", F64);
}

#[test]
fn td3_updates_match_pytorch_f32() {
    td3_case::<f32>("float32", F32);
}

fn sac_case<T: Real>(key: &str, t: Tol) {
    let fx = load_fixture("sac_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let temperature = match c["fixed_alpha"].as_f64() {
        Some(a) => Temperature::Fixed(a),
        None => Temperature::Tuned {
            target: h["target_entropy"].as_f64().expect("target"),
        },
    };
    let csz = sizes(h, "critic_sizes");
    let (actor_b, critic_b) = (
        f64s(&c["params_before"]["actor"]),
        f64s(&c["params_before"]["critic"]),
    );
    let mut nets = SacNets::<T>::from_params(
        Mlp::new(&sizes(h, "actor_sizes")).unwrap(),
        Mlp::new(&csz).unwrap(),
        cast(&actor_b),
        cast(&critic_b),
        h["lr"].as_f64().expect("lr"),
        temperature,
        1.0,
    );
    let data = Data::<T>::of(c, &csz);
    let (eps_pi, eps_next) = (data.lanes(&c["eps_pi"]), data.lanes(&c["eps_next"]));
    let l = nets.update(
        &data.batch(),
        &eps_pi,
        &eps_next,
        num(&h["gamma"]),
        num(&h["tau"]),
    );
    let (rel, floor) = (t.rel, t.floor);
    close_rel("alpha used", &[l.alpha], &[num(&c["alpha"])], rel, floor);
    let want_al: f64 = num(&c["alpha_loss"]);
    close_rel("alpha loss", &[l.alpha_loss], &[want_al], rel, floor);
    close_rel(
        "critic loss",
        &[l.critic],
        &[num(&c["critic_loss"])],
        rel,
        floor,
    );
    close_rel(
        "actor loss",
        &[l.actor],
        &[num(&c["actor_loss"])],
        rel,
        floor,
    );
    let (ga, logp) = nets.last_actor_step();
    close_rel("log pi", logp, &f64s(&c["log_prob"]), rel, floor);
    close_rel("actor grad", ga, &f64s(&c["actor_grad"]), rel, floor);
    let after = &c["params_after"];
    check_params("actor", &actor_b, &nets.actor_p, &f64s(&after["actor"]), t);
    check_params(
        "critics",
        &critic_b,
        &nets.critic.params,
        &f64s(&after["critic"]),
        t,
    );
    let ct = f64s(&after["critic_target"]);
    check_params("critic targets", &critic_b, &nets.critic.target, &ct, t);
    if matches!(temperature, Temperature::Tuned { .. }) {
        let want: f64 = num(&after["log_alpha"]);
        close_rel("log alpha", &nets.log_alpha, &[want], rel, floor);
        // log α starts at 0 (α = 1): its first step is the whole value.
        moved_as(
            "log alpha",
            &[0.0],
            &nets.log_alpha,
            &[want],
            rel,
            t.step_floor,
        );
    }
}

#[test]
fn sac_update_matches_pytorch_f64() {
    sac_case::<f64>("float64", F64);
}

#[test]
fn sac_update_matches_pytorch_f32() {
    sac_case::<f32>("float32", F32);
}

#[test]
fn sac_update_with_fixed_alpha_and_clamped_log_std_matches_pytorch() {
    sac_case::<f64>("float64_fixed_clamped", F64);
}
