//! The report's rliable-style aggregates against rliable itself
//! (`rliable_aggregates.json`, made by `scripts/gen_rliable_fixture.py` with rliable's
//! `aggregate_iqm`, `get_interval_estimates` and `create_performance_profile`, 50 000
//! resamples): the IQM, the mean and the performance profile exactly, the 95 % bootstrap
//! intervals and bands within what resampling noise allows.

mod common;

use maces::rng::Rng;
use maces::stats::{bootstrap_band, bootstrap_ci, iqm, mean, performance_profile};

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol,
        "{what}: {a} vs rliable's {b} (tolerance {tol})"
    );
}

#[test]
fn iqm_mean_profiles_and_their_intervals_agree_with_rliable() {
    let fx = common::load_fixture("rliable_aggregates.json");
    let samples = fx["samples"].as_array().expect("samples");
    assert!(!samples.is_empty(), "a fixture with samples");
    for s in samples {
        let name = s["name"].as_str().expect("name");
        let x = common::f64s(&s["scores"]);
        let want_iqm = s["iqm"].as_f64().expect("iqm");
        close(
            iqm(&x),
            want_iqm,
            1e-12 * (1.0 + want_iqm.abs()),
            &format!("{name} IQM"),
        );
        let want_mean = s["mean"].as_f64().expect("mean");
        close(
            mean(&x),
            want_mean,
            1e-12 * (1.0 + want_mean.abs()),
            &format!("{name} mean"),
        );
        let taus = common::f64s(&s["taus"]);
        let want = common::f64s(&s["profile"]);
        let got = performance_profile(&x, &taus);
        assert_eq!(got.len(), want.len(), "{name}: one fraction per threshold");
        for ((g, w), t) in got.iter().zip(&want).zip(&taus) {
            close(*g, *w, 1e-12, &format!("{name} profile at τ = {t}"));
        }
        // Intervals: 10 000 resamples here against rliable's 50 000; percentile bounds move
        // by a few per cent of the interval's width between such runs.
        for (stat, key, f) in [
            ("IQM", "iqm_ci", iqm as fn(&[f64]) -> f64),
            ("mean", "mean_ci", mean as fn(&[f64]) -> f64),
        ] {
            let want = common::f64s(&s[key]);
            assert_eq!(want.len(), 2, "{name} {stat}: a lower and an upper bound");
            let (lo, hi) = bootstrap_ci(&x, f, 0.95, 10_000, &mut Rng::new(7));
            let tol = 0.05 * (want[1] - want[0]);
            close(lo, want[0], tol, &format!("{name} {stat} CI lower"));
            close(hi, want[1], tol, &format!("{name} {stat} CI upper"));
        }
        // Bands: fractions move in steps of 1/n; one step of resampling noise is allowed.
        let (lo, hi) = bootstrap_band(
            &x,
            |r| performance_profile(r, &taus),
            0.95,
            2_000,
            &mut Rng::new(9),
        );
        let step = 1.0 / x.len() as f64 + 1e-9;
        let (want_lo, want_hi) = (
            common::f64s(&s["profile_lower"]),
            common::f64s(&s["profile_upper"]),
        );
        assert_eq!((want_lo.len(), want_hi.len()), (taus.len(), taus.len()));
        for k in 0..taus.len() {
            close(
                lo[k],
                want_lo[k],
                step,
                &format!("{name} band lower at τ = {}", taus[k]),
            );
            close(
                hi[k],
                want_hi[k],
                step,
                &format!("{name} band upper at τ = {}", taus[k]),
            );
        }
    }
}
