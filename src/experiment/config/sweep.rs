//! `[sweep]`: hyperparameter points expanded into variants before the variants are
//! resolved, so each point is checked, run, sharded, resumed and reported as any variant.
//!
//! ```toml
//! [sweep]
//! grid = { "agent.lr" = [1e-3, 5e-4], "agent.batch_size" = [32, 64] }   # the product
//! random = { samples = 20, "agent.tau" = { log_uniform = [1e-3, 1e-1] } } # seeded draws
//! max_variants = 10000                                                    # the default
//! ```
//!
//! A point is named by its coordinates, `batch_size=32,lr=0.001` (keys in sorted order, by
//! their last segment unless two keys share it); with `[[variants]]` each variant is swept
//! and named `<variant>@<point>`. With both `grid` and `random`, every grid point is joined
//! with every draw (the draws are made once). Random draws come from a generator seeded by
//! the experiment seed and are rounded to 4 significant digits, so a point's name is its
//! exact value. Draws: `uniform = [lo, hi]`, `log_uniform = [lo, hi]` (0 < lo < hi) and
//! `choice = [v, …]`.
//!
//! Invariant: the expansion depends only on the file and its seed; every point's name is a
//! valid variant name and names differ.

use super::types::{ConfigError, valid_name};
use crate::rng::{Rng, splitmix64};
use toml::{Table, Value};

/// Most variants a sweep may expand to unless `sweep.max_variants` says otherwise.
pub const MAX_SWEEP_VARIANTS: usize = 10_000;

/// Keys a sweep may not set (they name, seed or relate variants).
const FORBIDDEN: [&str; 5] = ["name", "seed", "variants", "sweep", "baseline"];

fn err(message: String) -> ConfigError {
    ConfigError::File(message)
}

/// How one key of `sweep.random` is drawn.
#[derive(Debug, Clone, PartialEq)]
enum Draw {
    Uniform(f64, f64),
    LogUniform(f64, f64),
    Choice(Vec<Value>),
}

/// A parsed `[sweep]`: the grid's keys and values, the random keys and draws, the limit.
#[derive(Debug, Clone, PartialEq)]
struct Sweep {
    grid: Vec<(String, Vec<Value>)>,
    random: Vec<(String, Draw)>,
    samples: usize,
    max_variants: usize,
}

fn check_path(key: &str, at: &str) -> Result<(), ConfigError> {
    let segs: Vec<&str> = key.split('.').collect();
    if segs.iter().any(|s| s.is_empty()) {
        return Err(err(format!(
            "{at}: `{key}` is not a key path (dot-separated keys, e.g. \"agent.lr\")"
        )));
    }
    if FORBIDDEN.contains(&segs[0]) {
        return Err(err(format!(
            "{at}: `{key}` cannot be swept (a sweep names its own variants and keeps the seed)"
        )));
    }
    Ok(())
}

fn pair(v: &Value, at: &str) -> Result<(f64, f64), ConfigError> {
    let num = |x: &Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
    match v.as_array().map(|a| a.as_slice()) {
        Some([a, b]) => match (num(a), num(b)) {
            (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo < hi => Ok((lo, hi)),
            _ => Err(err(format!(
                "{at} = {v}: two finite numbers, the first below the second"
            ))),
        },
        _ => Err(err(format!("{at} = {v}: [low, high]"))),
    }
}

fn parse_draw(key: &str, v: &Value) -> Result<Draw, ConfigError> {
    let at = format!("sweep.random.\"{key}\"");
    let t = v.as_table().filter(|t| t.len() == 1).ok_or_else(|| {
        err(format!(
            "{at} = {v}: one of {{ uniform = [lo, hi] }}, {{ log_uniform = [lo, hi] }}, {{ choice = [v, …] }}"
        ))
    })?;
    let (kind, arg) = t.iter().next().ok_or_else(|| err(format!("{at}: empty")))?;
    match kind.as_str() {
        "uniform" => {
            let (lo, hi) = pair(arg, &format!("{at}.uniform"))?;
            Ok(Draw::Uniform(lo, hi))
        }
        "log_uniform" => {
            let (lo, hi) = pair(arg, &format!("{at}.log_uniform"))?;
            if lo <= 0.0 {
                return Err(err(format!(
                    "{at}.log_uniform = {arg}: both bounds must be > 0"
                )));
            }
            Ok(Draw::LogUniform(lo, hi))
        }
        "choice" => match arg.as_array() {
            Some(a) if !a.is_empty() => Ok(Draw::Choice(a.clone())),
            _ => Err(err(format!("{at}.choice = {arg}: a non-empty list"))),
        },
        other => Err(err(format!(
            "{at}: unknown draw `{other}` (uniform, log_uniform or choice)"
        ))),
    }
}

fn count(v: &Value, at: &str) -> Result<usize, ConfigError> {
    match v.as_integer() {
        Some(n) if n >= 1 => Ok(n as usize),
        _ => Err(err(format!("{at} = {v}: an integer ≥ 1"))),
    }
}

fn parse(v: Value) -> Result<Sweep, ConfigError> {
    let Value::Table(t) = v else {
        return Err(err("`sweep` must be a table ([sweep])".into()));
    };
    let mut s = Sweep {
        grid: Vec::new(),
        random: Vec::new(),
        samples: 0,
        max_variants: MAX_SWEEP_VARIANTS,
    };
    for (k, v) in t {
        match k.as_str() {
            "grid" => {
                let g = v.as_table().ok_or_else(|| {
                    err(format!("sweep.grid = {v}: a table of key paths to lists"))
                })?;
                for (key, vals) in g {
                    let at = format!("sweep.grid.\"{key}\"");
                    check_path(key, &at)?;
                    match vals.as_array() {
                        Some(a) if !a.is_empty() => s.grid.push((key.clone(), a.clone())),
                        _ => return Err(err(format!("{at} = {vals}: a non-empty list of values"))),
                    }
                }
            }
            "random" => {
                let r = v.as_table().ok_or_else(|| {
                    err(format!(
                        "sweep.random = {v}: a table with `samples` and key paths"
                    ))
                })?;
                for (key, d) in r {
                    if key == "samples" {
                        s.samples = count(d, "sweep.random.samples")?;
                        continue;
                    }
                    check_path(key, &format!("sweep.random.\"{key}\""))?;
                    s.random.push((key.clone(), parse_draw(key, d)?));
                }
                if s.samples == 0 {
                    return Err(err("sweep.random needs `samples` (an integer ≥ 1)".into()));
                }
                if s.random.is_empty() {
                    return Err(err("sweep.random draws no key".into()));
                }
            }
            "max_variants" => s.max_variants = count(&v, "sweep.max_variants")?,
            other => {
                return Err(err(format!(
                    "sweep.{other}: unknown key (grid, random, max_variants)"
                )));
            }
        }
    }
    if let Some((k, _)) = s
        .grid
        .iter()
        .find(|(k, _)| s.random.iter().any(|(r, _)| r == k))
    {
        return Err(err(format!(
            "sweep: `{k}` is in both grid and random; give it in one"
        )));
    }
    if s.grid.is_empty() && s.random.is_empty() {
        return Err(err("sweep: neither grid nor random names a key".into()));
    }
    Ok(s)
}

/// `x` rounded to 4 significant digits.
fn round4(x: f64) -> f64 {
    format!("{x:.3e}").parse().unwrap_or(x)
}

fn draw(d: &Draw, rng: &mut Rng) -> Value {
    match d {
        Draw::Uniform(lo, hi) => Value::Float(round4(lo + (hi - lo) * rng.uniform())),
        Draw::LogUniform(lo, hi) => {
            let (a, b) = (lo.ln(), hi.ln());
            Value::Float(round4((a + (b - a) * rng.uniform()).exp()))
        }
        Draw::Choice(vs) => vs[rng.below(vs.len() as u64) as usize].clone(),
    }
}

/// A value as it appears in a point's name.
fn spell(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Integer(i) => i.to_string(),
        Value::Float(f) => format!("{f}"),
        Value::Boolean(b) => b.to_string(),
        Value::Array(a) => a.iter().map(spell).collect::<Vec<_>>().join("x"),
        other => other.to_string(),
    }
}

/// The points: each a list of (key path, value) in key order.
fn points(s: &Sweep, seed: u64) -> Vec<Vec<(String, Value)>> {
    let mut grid: Vec<Vec<(String, Value)>> = vec![Vec::new()];
    for (k, vals) in &s.grid {
        grid = grid
            .into_iter()
            .flat_map(|p| {
                vals.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((k.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    let draws: Vec<Vec<(String, Value)>> = if s.random.is_empty() {
        vec![Vec::new()]
    } else {
        let mut rng = Rng::new(splitmix64(seed ^ 0x5357_4545_5021));
        (0..s.samples)
            .map(|_| {
                s.random
                    .iter()
                    .map(|(k, d)| (k.clone(), draw(d, &mut rng)))
                    .collect()
            })
            .collect()
    };
    let mut out = Vec::new();
    for g in &grid {
        for d in &draws {
            let mut p: Vec<(String, Value)> = g.iter().chain(d).cloned().collect();
            p.sort_by(|a, b| a.0.cmp(&b.0));
            out.push(p);
        }
    }
    out
}

/// The short names of the swept keys: the last segment, or the whole path where two keys
/// share their last segment.
fn short_names(keys: &[&str]) -> Vec<String> {
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    keys.iter()
        .map(|k| {
            let l = last(k);
            if keys.iter().filter(|o| last(o) == l).count() > 1 {
                k.to_string()
            } else {
                l
            }
        })
        .collect()
}

/// The description of the point whose values are the file's own.
pub const OWN_POINT: &str = "sweep point: the file's own values";

/// The value at the dotted `path` of `t`, if set.
fn lookup<'a>(t: &'a Table, path: &str) -> Option<&'a Value> {
    let mut segs = path.split('.');
    let first = segs.next()?;
    segs.try_fold(t.get(first)?, |v, s| v.as_table()?.get(s))
}

/// Sets `v` at the dotted `path` of `t`, creating tables on the way.
fn set_path(t: &mut Table, path: &str, v: Value, variant: &str) -> Result<(), ConfigError> {
    let mut segs: Vec<&str> = path.split('.').collect();
    let leaf = segs.pop().unwrap_or(path);
    let mut cur = t;
    for s in segs {
        let next = cur
            .entry(s.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        cur = next.as_table_mut().ok_or_else(|| {
            err(format!(
                "sweep: variant `{variant}` sets `{s}` to a value, so `{path}` cannot be swept in it"
            ))
        })?;
    }
    cur.insert(leaf.to_string(), v);
    Ok(())
}

/// Expands `sweep` (the file's `[sweep]`, if any) over the variant tables; `names` are the
/// variants' names (as `variant_name` gives them), `has_variants` whether the file has
/// `[[variants]]`. Returns the tables, each with its `name` set, or the tables unchanged.
pub(crate) fn expand(
    shared: &Table,
    variants: Vec<Table>,
    names: Vec<String>,
    sweep: Option<Value>,
    seed: u64,
    has_variants: bool,
) -> Result<Vec<Table>, ConfigError> {
    let Some(sweep) = sweep else {
        return Ok(variants);
    };
    let s = parse(sweep)?;
    if let Some((_, n)) = variants
        .iter()
        .zip(&names)
        .find(|(vt, _)| vt.contains_key("baseline"))
    {
        return Err(err(format!(
            "variant `{n}` has a baseline, but a sweep expands every variant into its points, so the baseline \
             would name no variant; compare the points in the report's ranking instead"
        )));
    }
    // Counted before anything is built: a grid of 10¹² points is refused, not allocated.
    let n_points = s
        .grid
        .iter()
        .fold(s.samples.max(1), |n, (_, v)| n.saturating_mul(v.len()));
    let total = n_points.saturating_mul(variants.len());
    if total > s.max_variants {
        return Err(err(format!(
            "the sweep expands to {total} variants ({n_points} points × {} variant(s)), more than \
             sweep.max_variants = {}; raise sweep.max_variants to run it",
            variants.len(),
            s.max_variants
        )));
    }
    let pts = points(&s, seed);
    let keys: Vec<&str> = pts
        .first()
        .map(|p| p.iter().map(|(k, _)| k.as_str()).collect())
        .unwrap_or_default();
    let short = short_names(&keys);
    let mut out = Vec::with_capacity(total);
    let mut seen = std::collections::BTreeSet::new();
    for (vt, base) in variants.iter().zip(&names) {
        for p in &pts {
            let point: Vec<String> = p
                .iter()
                .zip(&short)
                .map(|((_, v), k)| format!("{k}={}", spell(v)))
                .collect();
            let point = point.join(",");
            let name = if has_variants {
                format!("{base}@{point}")
            } else {
                point
            };
            if !valid_name(&name) {
                return Err(err(format!(
                    "sweep: the point name `{name}` is not a valid variant name (letters, digits and -_.=,@ only, \
                     at most 200 characters): use values without other characters, or fewer keys"
                )));
            }
            if !seen.insert(name.clone()) {
                // Two draws rounded alike, or a grid list with a value twice.
                continue;
            }
            // The point whose values the file itself sets is marked: where the chosen
            // values land among the others.
            let own = p
                .iter()
                .all(|(k, v)| lookup(vt, k).or_else(|| lookup(shared, k)) == Some(v));
            let mut t = vt.clone();
            for (k, v) in p {
                set_path(&mut t, k, v.clone(), &name)?;
            }
            t.insert("name".into(), Value::String(name));
            if !t.contains_key("description") {
                let d = if own { OWN_POINT } else { "sweep point" };
                t.insert("description".into(), Value::String(d.into()));
            }
            out.push(t);
        }
    }
    Ok(out)
}

/// A sweep point's coordinates read back from its variant name (`[base@]k=v,k=v`), or
/// `None` for a variant that is not a point.
pub fn point_of(name: &str) -> Option<Vec<(String, String)>> {
    let point = name.rsplit_once('@').map_or(name, |(_, p)| p);
    let coords: Option<Vec<(String, String)>> = point
        .split(',')
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
        })
        .collect();
    coords.filter(|c| !c.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(s: &str) -> Value {
        Value::Table(toml::from_str::<Table>(s).expect("toml"))
    }

    /// The file `s`'s sweep over one empty variant named `default`.
    fn expand_text(s: &str, seed: u64) -> Result<Vec<Table>, ConfigError> {
        let sweep = table(s).as_table().expect("t")["sweep"].clone();
        expand(
            &Table::new(),
            vec![Table::new()],
            vec!["default".into()],
            Some(sweep),
            seed,
            false,
        )
    }

    fn names(s: &str, seed: u64) -> Vec<String> {
        expand_text(s, seed)
            .expect("expands")
            .iter()
            .map(|t| t["name"].as_str().expect("name").to_string())
            .collect()
    }

    #[test]
    fn a_grid_is_the_product_named_by_its_points() {
        let n = names(
            "[sweep]\ngrid = { \"agent.lr\" = [1e-3, 5e-4], \"agent.batch_size\" = [32, 64] }",
            1,
        );
        assert_eq!(
            n,
            [
                "batch_size=32,lr=0.001",
                "batch_size=32,lr=0.0005",
                "batch_size=64,lr=0.001",
                "batch_size=64,lr=0.0005"
            ]
        );
        assert_eq!(
            point_of(&n[1]),
            Some(vec![
                ("batch_size".into(), "32".into()),
                ("lr".into(), "0.0005".into())
            ])
        );
        assert_eq!(point_of("dqn"), None);
    }

    #[test]
    fn random_draws_follow_the_seed_stay_in_range_and_are_rounded() {
        let s = "[sweep]\nrandom = { samples = 20, \"agent.lr\" = { log_uniform = [1e-4, 1e-2] } }";
        let a = names(s, 7);
        assert_eq!(a, names(s, 7), "same seed, same draws");
        assert_ne!(a, names(s, 8), "another seed, other draws");
        assert!(a.len() >= 19, "{} distinct of 20", a.len());
        for n in &a {
            let v: f64 = n.strip_prefix("lr=").expect("lr").parse().expect("number");
            assert!((1e-4..=1e-2).contains(&v), "{v}");
            assert_eq!(round4(v), v, "{v} has at most 4 significant digits");
        }
        // Draws spread over the decades, as log-uniform should: some below 1e-3, some above.
        let below = a
            .iter()
            .filter(|n| n["lr=".len()..].parse::<f64>().expect("n") < 1e-3)
            .count();
        assert!(below > 3 && below < 17, "{below} of {}", a.len());
    }

    #[test]
    fn bad_sweeps_are_refused_with_the_key() {
        let cases = [
            (
                "[sweep]\ngrid = { \"agent.lr\" = [] }",
                "sweep.grid.\"agent.lr\"",
            ),
            ("[sweep]\ngrid = { \"seed\" = [1, 2] }", "cannot be swept"),
            (
                "[sweep]\nrandom = { \"agent.lr\" = { uniform = [1, 0] } }",
                "uniform",
            ),
            (
                "[sweep]\nrandom = { samples = 3, \"agent.lr\" = { log_uniform = [0, 1] } }",
                "> 0",
            ),
            (
                "[sweep]\nrandom = { samples = 3, \"agent.lr\" = { gauss = [0, 1] } }",
                "unknown draw",
            ),
            ("[sweep]\nrandom = { samples = 3 }", "draws no key"),
            ("[sweep]\ngrd = {}", "sweep.grd"),
            (
                "[sweep]\ngrid = { \"agent.lr\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11] }\nmax_variants = 10",
                "max_variants",
            ),
        ];
        for (s, want) in cases {
            let e = expand_text(s, 1).expect_err(s).to_string();
            assert!(e.contains(want), "{s}: {e}");
        }
    }

    #[test]
    fn the_default_limit_is_ten_thousand() {
        let big = "[sweep]\ngrid = { \"agent.a\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], \"agent.b\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], \"agent.c\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], \"agent.d\" = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11] }";
        let e = expand_text(big, 1).expect_err("11000 points").to_string();
        assert!(e.contains("11000 variants") && e.contains("10000"), "{e}");
    }
}
