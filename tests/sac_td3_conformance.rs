//! TD3 and SAC updates against PyTorch (`td3_update_torch.json`, `sac_update_torch.json`,
//! made by `scripts/gen_sac_td3_fixtures.py`): losses, Adam steps of actor, critics and
//! temperature, and the target moves, in f64 (to 1e-9) and f32 (to 1e-5 relative).

mod common;
use common::{cast, close, f64s, feature_major, load_fixture};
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
    fn of(c: &serde_json::Value) -> Self {
        let stride = padded(12);
        let (mut s_a, n, _) = feature_major::<T>(&c["obs"], stride);
        let mut arow = vec![T::zero(); stride];
        arow[..n].copy_from_slice(&cast::<T>(&f64s(&c["actions"])));
        s_a.extend(arow);
        let (s2, _, _) = feature_major::<T>(&c["next_obs"], stride);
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
        row[..self.n].copy_from_slice(&cast::<T>(&f64s(v)));
        row
    }
}

fn num<T: Real>(v: &serde_json::Value) -> T {
    T::from(v.as_f64().expect("number")).expect("cast")
}

fn td3_case<T: Real>(key: &str, tol: f64) {
    let fx = load_fixture("td3_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let mut nets = Td3Nets::<T>::from_params(
        Mlp::new(&[3, 16, 12, 1]).unwrap(),
        Mlp::new(&[4, 16, 12, 1]).unwrap(),
        cast(&f64s(&c["params_before"]["actor"])),
        cast(&f64s(&c["params_before"]["critic"])),
        h["lr"].as_f64().expect("lr"),
        h["policy_delay"].as_u64().expect("delay"),
    );
    let data = Data::<T>::of(c);
    for (k, u) in c["updates"].as_array().expect("updates").iter().enumerate() {
        let noise = data.lanes(&u["noise"]);
        let l = nets.update(&data.batch(), &noise, num(&h["gamma"]), num(&h["tau"]));
        let at = |what: &str| format!("update {}: {what}", k + 1);
        close(
            &at("critic loss"),
            &[l.critic],
            &[num(&u["critic_loss"])],
            tol,
        );
        assert_eq!(
            l.actor.is_some(),
            u.get("actor_loss").is_some(),
            "{}",
            at("actor moved on the delay's schedule")
        );
        if let Some(a) = l.actor {
            close(&at("actor loss"), &[a], &[num(&u["actor_loss"])], tol);
        }
        let after = &u["params_after"];
        close(&at("actor"), &nets.actor_p, &f64s(&after["actor"]), tol);
        close(
            &at("critics"),
            &nets.critic.params,
            &f64s(&after["critic"]),
            tol,
        );
        close(
            &at("actor target"),
            &nets.actor_t,
            &f64s(&after["actor_target"]),
            tol,
        );
        let ct = f64s(&after["critic_target"]);
        close(&at("critic targets"), &nets.critic.target, &ct, tol);
    }
}

#[test]
fn td3_updates_match_pytorch_f64() {
    td3_case::<f64>("float64", 1e-9);
}

#[test]
fn td3_updates_match_pytorch_f32() {
    td3_case::<f32>("float32", 1e-5);
}

fn sac_case<T: Real>(key: &str, tol: f64) {
    let fx = load_fixture("sac_update_torch.json");
    let (h, c) = (&fx["header"], &fx[key]);
    let temperature = match c["fixed_alpha"].as_f64() {
        Some(a) => Temperature::Fixed(a),
        None => Temperature::Tuned {
            target: h["target_entropy"].as_f64().expect("target"),
        },
    };
    let mut nets = SacNets::<T>::from_params(
        Mlp::new(&[3, 16, 12, 2]).unwrap(),
        Mlp::new(&[4, 16, 12, 1]).unwrap(),
        cast(&f64s(&c["params_before"]["actor"])),
        cast(&f64s(&c["params_before"]["critic"])),
        h["lr"].as_f64().expect("lr"),
        temperature,
        1.0,
    );
    let data = Data::<T>::of(c);
    let (eps_pi, eps_next) = (data.lanes(&c["eps_pi"]), data.lanes(&c["eps_next"]));
    let l = nets.update(
        &data.batch(),
        &eps_pi,
        &eps_next,
        num(&h["gamma"]),
        num(&h["tau"]),
    );
    close("alpha used", &[l.alpha], &[num(&c["alpha"])], tol);
    close("alpha loss", &[l.alpha_loss], &[num(&c["alpha_loss"])], tol);
    close("critic loss", &[l.critic], &[num(&c["critic_loss"])], tol);
    close("actor loss", &[l.actor], &[num(&c["actor_loss"])], tol);
    let after = &c["params_after"];
    close("actor", &nets.actor_p, &f64s(&after["actor"]), tol);
    close("critics", &nets.critic.params, &f64s(&after["critic"]), tol);
    let ct = f64s(&after["critic_target"]);
    close("critic targets", &nets.critic.target, &ct, tol);
    if matches!(temperature, Temperature::Tuned { .. }) {
        close(
            "log alpha",
            &nets.log_alpha,
            &[num(&after["log_alpha"])],
            tol,
        );
    }
}

#[test]
fn sac_update_matches_pytorch_f64() {
    sac_case::<f64>("float64", 1e-9);
}

#[test]
fn sac_update_matches_pytorch_f32() {
    sac_case::<f32>("float32", 1e-5);
}

#[test]
fn sac_update_with_fixed_alpha_and_clamped_log_std_matches_pytorch() {
    sac_case::<f64>("float64_fixed_clamped", 1e-9);
}
