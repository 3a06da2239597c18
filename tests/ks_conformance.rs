//! Every case of `ks_scipy.json`: statistic exactly, p-values to 1e-10 relative, location
//! and sign of the statistic, for each alternative and method.

mod common;
use common::{f64s, load_fixture};
use maces::stats::{Alternative, Method, ks_2samp};

#[test]
fn every_scipy_case_matches() {
    let fx = load_fixture("ks_scipy.json");
    let cases = fx["cases"].as_array().expect("cases");
    assert_eq!(
        cases.len() as u64,
        fx["header"]["n_cases"].as_u64().expect("n_cases")
    );
    let mut checked = 0;
    for c in cases {
        let name = c["name"].as_str().expect("name");
        let (x, y) = (f64s(&c["x"]), f64s(&c["y"]));
        for (alt_name, res) in c["results"].as_object().expect("results") {
            let alt = match alt_name.as_str() {
                "two-sided" => Alternative::TwoSided,
                "less" => Alternative::Less,
                "greater" => Alternative::Greater,
                other => panic!("unknown alternative {other}"),
            };
            for (m_name, method) in [
                ("exact", Method::Exact),
                ("asymp", Method::Asymp),
                ("auto", Method::Auto),
            ] {
                let want = &res[m_name];
                let r = ks_2samp(&x, &y, alt, method).expect("test runs");
                let ws = want["statistic"].as_f64().expect("statistic");
                let wp = want["pvalue"].as_f64().expect("pvalue");
                let tag = format!("{name} {alt_name} {m_name}");
                assert_eq!(r.statistic, ws, "{tag}: statistic");
                let err = (r.pvalue - wp).abs() / wp.abs().max(1e-300);
                assert!(
                    err <= 1e-10 || (wp == 0.0 && r.pvalue < 1e-300),
                    "{tag}: p {:e} vs scipy {wp:e} (rel {err:e})",
                    r.pvalue
                );
                assert_eq!(
                    r.location,
                    want["statistic_location"].as_f64().expect("loc"),
                    "{tag}: location"
                );
                assert_eq!(
                    i64::from(r.sign),
                    want["statistic_sign"].as_i64().expect("sign"),
                    "{tag}: sign"
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 48, "only {checked} combinations checked");
}
