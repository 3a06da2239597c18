//! Heterogeneous teams: `agents = [ {...}, ... ]` (`[[variants.agents]]`) in place of a
//! count, each entry a group of agents with its own learner keys (algorithm included), its
//! own view of the environment, and an optional handicap.
//!
//! Invariant: every member is resolved by its family exactly as a variant of identical
//! agents would be (the same checks, the same errors with the key path under
//! `agents[k]`), so a team of one kind resolves to the variant without a team.

use super::kit::Parsed;
use super::types::{ConfigError, Perturbation, TeamMember, Variant, valid_name};
use crate::agent::registry;
use crate::sharing::ShareMethod;
use toml::{Table, Value};

/// Keys an entry of `agents = [...]` takes.
const ENTRY_KEYS: &str =
    "name, count, algorithm, agent, env, reward_scale, obs_noise = { index, std }, baseline";

/// The `[sharing]` keys of the occupancy grid.
const GRID_KEYS: [&str; 8] = [
    "bins",
    "bounds",
    "tilings",
    "tile_offsets",
    "occupancy",
    "hash_bits",
    "hash_tables",
    "dedup_tiles",
];

/// The `env` keys an entry may set: how its learner sees the shared environment.
const VIEW_KEYS: [&str; 3] = ["state_bins", "state_bounds", "action_bins"];

/// One entry of `agents = [...]`, read.
struct Entry {
    name: String,
    count: usize,
    algorithm: Option<String>,
    agent: Option<Table>,
    env: Option<Table>,
    perturb: Perturbation,
    baseline: Option<String>,
}

/// Takes `agents` out of a merged variant table when it is an array of tables, leaving
/// the total count in its place; `None` for a plain count.
fn take_entries(merged: &mut Table, vname: &str) -> Result<Option<Vec<Entry>>, ConfigError> {
    let Some(Value::Array(items)) = merged.get("agents") else {
        return Ok(None);
    };
    let items = items.clone();
    let bad = |k: usize, message: String| {
        ConfigError::File(format!("variant `{vname}`: agents[{k}]: {message}"))
    };
    if items.is_empty() {
        return Err(ConfigError::File(format!(
            "variant `{vname}`: `agents` = [] is not allowed: a count (1..=64) or a non-empty \
             list of agent tables"
        )));
    }
    let mut out: Vec<Entry> = Vec::new();
    for (k, item) in items.into_iter().enumerate() {
        let Value::Table(mut t) = item else {
            return Err(bad(
                k,
                format!("must be a table ({ENTRY_KEYS}), found {}", item.type_str()),
            ));
        };
        let name = match t.remove("name") {
            None => format!("agent{k}"),
            Some(Value::String(s)) if valid_name(&s) && !s.contains('/') => s,
            Some(v) => {
                return Err(bad(
                    k,
                    format!(
                        "`name` = {v} is not allowed: letters, digits and -_.=,@ only, 1 to 200 characters"
                    ),
                ));
            }
        };
        if out.iter().any(|e| e.name == name) {
            return Err(bad(
                k,
                format!(
                    "`name` = \"{name}\" is used by an earlier entry: give each entry its own name \
                 (`count` makes several agents of one entry)"
                ),
            ));
        }
        let count = match t.remove("count") {
            None => 1,
            Some(Value::Integer(c)) if (1..=64).contains(&c) => c as usize,
            Some(v) => {
                return Err(bad(
                    k,
                    format!("`count` = {v} is not allowed: an integer in 1..=64"),
                ));
            }
        };
        let algorithm = match t.remove("algorithm") {
            None => None,
            Some(Value::String(s)) => Some(s),
            Some(v) => {
                return Err(bad(
                    k,
                    format!("`algorithm` = {v} is not allowed: a string"),
                ));
            }
        };
        let table_of = |t: &mut Table, key: &str| -> Result<Option<Table>, ConfigError> {
            match t.remove(key) {
                None => Ok(None),
                Some(Value::Table(x)) => Ok(Some(x)),
                Some(v) => Err(bad(
                    k,
                    format!("`{key}` must be a table, found {}", v.type_str()),
                )),
            }
        };
        let agent = table_of(&mut t, "agent")?;
        let env = table_of(&mut t, "env")?;
        if let Some(key) = env
            .iter()
            .flat_map(|e| e.keys())
            .find(|key| !VIEW_KEYS.contains(&key.as_str()))
        {
            return Err(bad(
                k,
                format!(
                    "`env.{key}` cannot differ between agents: an entry's env sets only {} (how its \
                 learner sees the one environment every agent plays)",
                    VIEW_KEYS.join(", ")
                ),
            ));
        }
        let perturb = perturbation(&mut t).map_err(|m| bad(k, m))?;
        let baseline = match t.remove("baseline") {
            None => None,
            Some(Value::String(s)) => Some(s),
            Some(v) => {
                return Err(bad(
                    k,
                    format!("`baseline` = {v} is not allowed: a variant name"),
                ));
            }
        };
        if let Some(key) = t.keys().next() {
            return Err(bad(
                k,
                format!("unknown key `{key}`: an entry takes {ENTRY_KEYS}"),
            ));
        }
        out.push(Entry {
            name,
            count,
            algorithm,
            agent,
            env,
            perturb,
            baseline,
        });
    }
    let total: usize = out.iter().map(|e| e.count).sum();
    if total > 64 {
        return Err(ConfigError::File(format!(
            "variant `{vname}`: `agents` lists {total} agents: at most 64"
        )));
    }
    merged.insert("agents".into(), Value::Integer(total as i64));
    Ok(Some(out))
}

/// `reward_scale` and `obs_noise` of an entry.
fn perturbation(t: &mut Table) -> Result<Perturbation, String> {
    let mut p = Perturbation::default();
    match t.remove("reward_scale") {
        None => {}
        Some(v) => match v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
            Some(x) if x.is_finite() && x > 0.0 => p.reward_scale = x,
            _ => return Err(format!("`reward_scale` = {v} is not allowed: a number > 0")),
        },
    }
    match t.remove("obs_noise") {
        None => {}
        Some(Value::Table(mut n)) => {
            let index = match n.remove("index") {
                Some(Value::Integer(i)) if i >= 0 => i as usize,
                v => {
                    return Err(format!(
                        "`obs_noise.index` = {} is not allowed: the observation variable, an integer ≥ 0",
                        v.map_or("(missing)".into(), |v| v.to_string())
                    ));
                }
            };
            let std = match n.remove("std") {
                Some(v) => match v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
                    Some(x) if x.is_finite() && x >= 0.0 => x,
                    _ => {
                        return Err(format!(
                            "`obs_noise.std` = {v} is not allowed: a number ≥ 0"
                        ));
                    }
                },
                None => {
                    return Err("`obs_noise.std` is missing: the noise's standard deviation".into());
                }
            };
            if let Some(key) = n.keys().next() {
                return Err(format!(
                    "`obs_noise.{key}` is unknown: obs_noise takes index and std"
                ));
            }
            p.obs_noise = Some((index, std));
        }
        Some(v) => {
            return Err(format!(
                "`obs_noise` must be a table {{ index, std }}, found {}",
                v.type_str()
            ));
        }
    }
    Ok(p)
}

/// The merged table of one member: the variant's keys with the entry's over them. An entry
/// whose algorithm is of another family than the variant's takes its own `agent` keys only.
fn member_table(merged: &Table, e: &Entry) -> Table {
    let mut t = merged.clone();
    if let Some(a) = &e.algorithm {
        let family = |a: Option<&str>| registry::find(a).map(|f| f.name);
        let own = family(merged.get("algorithm").and_then(Value::as_str));
        if family(Some(a)) != own {
            t.remove("agent");
        }
        t.insert("algorithm".into(), Value::String(a.clone()));
    }
    for (key, over) in [("agent", &e.agent), ("env", &e.env)] {
        let Some(over) = over else { continue };
        match t.get_mut(key) {
            Some(Value::Table(base)) => {
                for (k, v) in over {
                    base.insert(k.clone(), v.clone());
                }
            }
            _ => {
                t.insert(key.into(), Value::Table(over.clone()));
            }
        }
    }
    t
}

/// True when the member's learner refuses even Naive ES: it cannot take experiences at all
/// (other refusals of `sharing.method`, such as a prioritized method without prioritized
/// replay, are the user's to fix).
fn refuses_experiences(
    table: &Table,
    resolve: &impl Fn(Table) -> Result<Parsed, ConfigError>,
) -> bool {
    let mut naive = table.clone();
    let mut sh = Table::new();
    sh.insert("method".into(), Value::String("naive".into()));
    naive.insert("sharing".into(), Value::Table(sh));
    matches!(resolve(naive), Err(ConfigError::Range { key, .. }) if key == "sharing.method")
}

/// An error of member `e` (entry `k`) with its key under `agents[k]`.
fn within(k: usize, e: &Entry, err: ConfigError) -> ConfigError {
    let at = format!("agents[{k}] (`{}`)", e.name);
    match err {
        ConfigError::Key {
            variant,
            key,
            message,
        } => ConfigError::Key {
            variant,
            key: format!("{at}.{key}"),
            message,
        },
        ConfigError::Range {
            variant,
            key,
            value,
            allowed,
        } => ConfigError::Range {
            variant,
            key: format!("{at}.{key}"),
            value,
            allowed,
        },
        ConfigError::File(m) => ConfigError::File(format!("{at}: {m}")),
        other => other,
    }
}

/// Resolves a merged variant table: a variant of identical agents through `resolve`, or a
/// team whose every member goes through `resolve` with its entry's keys over the variant's.
pub(super) fn resolve(
    mut merged: Table,
    vname: &str,
    resolve: impl Fn(Table) -> Result<Parsed, ConfigError>,
) -> Result<Parsed, ConfigError> {
    let Some(entries) = take_entries(&mut merged, vname)? else {
        return resolve(merged);
    };
    let tables: Vec<Table> = entries.iter().map(|e| member_table(&merged, e)).collect();
    // Members that aggregate states differently share raw rows on the grid of a member
    // that sees raw states: the grid keys are not theirs to resolve.
    // The same test as `Variant::shares_raw_states`, on the unresolved tables.
    let env_key = |t: &Table, k: &str| t.get("env").and_then(|e| e.get(k)).cloned();
    let bins = |t: &Table| env_key(t, "state_bins");
    let view = |t: &Table| (bins(t), env_key(t, "state_bounds"));
    let raw = tables.iter().any(|t| view(t) != view(&tables[0]));
    let mut parsed = Vec::new();
    let mut team = Vec::new();
    for ((k, e), mut table) in entries.iter().enumerate().zip(tables) {
        if raw
            && bins(&table).is_some()
            && let Some(Value::Table(sh)) = table.get_mut("sharing")
        {
            for key in GRID_KEYS {
                sh.remove(key);
            }
        }
        // A learner that refuses `[sharing]` (it cannot take experiences) still teaches.
        let (p, teach_only) = match resolve(table.clone()) {
            Err(err @ ConfigError::Range { .. }) if refuses_experiences(&table, &resolve) => {
                let mut alone = table;
                alone.remove("sharing");
                match resolve(alone) {
                    Ok(p) => (p, true),
                    Err(_) => return Err(within(k, e, err)),
                }
            }
            other => (other.map_err(|err| within(k, e, err))?, false),
        };
        let v = &p.variant;
        let member = TeamMember {
            name: e.name.clone(),
            agent: v.agent.clone(),
            env: v.env.clone(),
            init_weights: v.init_weights,
            perturb: e.perturb,
            baseline: e.baseline.clone(),
            teach_only,
        };
        team.extend(std::iter::repeat_n(member, e.count));
        parsed.push((k, p, teach_only));
    }
    if team.iter().all(|m| m.teach_only) {
        return Err(ConfigError::File(format!(
            "variant `{vname}`: no agent of the team can take shared experiences (every one \
             refuses `[sharing]`): set sharing.method = \"none\" or add a learner with a replay buffer"
        )));
    }
    // The variant's own keys are those of its first member that takes experiences (and
    // sees raw states, where the team shares raw rows).
    let learners: Vec<&(usize, Parsed, bool)> = parsed.iter().filter(|(_, _, t)| !t).collect();
    let base = learners
        .iter()
        .find(|(_, p, _)| !raw || p.variant.env.state_bins.is_none())
        .or(learners.first());
    let Some(&&(k0, ref first, _)) = base else {
        unreachable!("some member takes experiences");
    };
    check_views(vname, raw, &first.variant, &team)?;
    // The grid of a member on aggregated states is the raw rows' (the base's).
    let grid_free = |s: &crate::sharing::SharingConfig| crate::sharing::SharingConfig {
        bins: Vec::new(),
        bounds: None,
        tile_offsets: Vec::new(),
        occupancy: Default::default(),
        hash_bits: 0,
        hash_tables: 0,
        dedup_tiles: false,
        ..s.clone()
    };
    if let Some((k, _, _)) = learners.iter().find(|(_, p, _)| {
        let (a, b) = (&p.variant.sharing, &first.variant.sharing);
        if raw && p.variant.env.state_bins.is_some() {
            grid_free(a) != grid_free(b)
        } else {
            a != b
        }
    }) {
        return Err(ConfigError::File(format!(
            "variant `{vname}`: agents[{k}] (`{}`) resolves `[sharing]` differently from \
             agents[{k0}] (`{}`): every agent of a team shares by one method, κ, ζ and grid",
            entries[*k].name, entries[k0].name
        )));
    }
    let Some((_, mut out, _)) = parsed.into_iter().find(|(k, _, _)| *k == k0) else {
        unreachable!("k0 is one of the members");
    };
    out.variant.team = team;
    Ok(out)
}

/// A sharing team's members see one observation and action space, or the error names two
/// that do not.
fn check_views(
    vname: &str,
    raw: bool,
    v: &Variant,
    team: &[TeamMember],
) -> Result<(), ConfigError> {
    if v.sharing.method == ShareMethod::None {
        return Ok(());
    }
    // Where the members aggregate states differently (`raw`), they share raw rows.
    let view = |m: &TeamMember| {
        let env = if raw { m.env.raw() } else { m.env.clone() };
        (env.observation_space(), env.action_space())
    };
    let Some(a) = team.first() else { return Ok(()) };
    match team.iter().find(|b| view(b) != view(a)) {
        None => Ok(()),
        Some(b) => {
            let say = |m: &TeamMember| {
                let (o, s) = view(m);
                let sp = |x: Option<crate::env::Space>| match x {
                    None => "(custom)".to_string(),
                    Some(crate::env::Space::Discrete(n)) => format!("Discrete({n})"),
                    Some(b) => format!("Box{:?}", b.shape()),
                };
                format!("`{}` sees {} and acts in {}", m.name, sp(o), sp(s))
            };
            Err(ConfigError::File(format!(
                "variant `{vname}`: agents {} but {}: they cannot share experiences; give them \
                 the same env.state_bins and env.action_bins, or set sharing.method = \"none\"",
                say(a),
                say(b)
            )))
        }
    }
}
