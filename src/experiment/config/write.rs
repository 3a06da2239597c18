//! The resolved experiment written back as a config file, every key explicit.
//!
//! Invariant: `Experiment::parse(&exp.to_toml()?)` gives `exp` back.

use super::kit::{int, val};
use super::types::{Experiment, Variant};
use crate::sharing::SharingConfig;
use toml::{Table, Value};

impl Experiment {
    /// The experiment as a TOML config file with every default and preset written out;
    /// `maces check` prints it, and parsing it gives this experiment back.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        let mut top = Table::new();
        top.insert("name".into(), Value::String(self.name.clone()));
        top.insert("seed".into(), int(self.seed));
        let variants = self
            .variants
            .iter()
            .map(|v| variant_table(v).map(Value::Table))
            .collect::<Result<Vec<_>, _>>()?;
        top.insert("variants".into(), Value::Array(variants));
        if !self.save.is_none() {
            top.insert("save".into(), val(&self.save)?);
        }
        toml::to_string_pretty(&top)
    }
}

fn variant_table(v: &Variant) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("name".into(), Value::String(v.name.clone()));
    if let Some(d) = &v.description {
        t.insert("description".into(), Value::String(d.clone()));
    }
    t.insert("trials".into(), int(v.trials));
    t.insert("compat".into(), val(&v.compat)?);
    if v.is_team() {
        t.insert("agents".into(), team_array(v)?);
    } else {
        t.insert("agents".into(), int(v.agents));
    }
    if let Some(b) = &v.baseline {
        t.insert("baseline".into(), Value::String(b.clone()));
    }
    if let Some(th) = &v.thesis {
        t.insert("thesis".into(), val(th)?);
    }
    t.insert("env".into(), Value::Table(env_table(&v.env, !v.is_team())?));
    let mut goal = Table::new();
    goal.insert("window".into(), int(v.goal.window));
    goal.insert("bound".into(), Value::Float(v.goal.bound));
    goal.insert("max_episodes".into(), int(v.goal.max_episodes));
    if let Some(m) = v.goal.max_steps {
        goal.insert("max_steps".into(), int(m));
    }
    t.insert("goal".into(), Value::Table(goal));
    // A team's learners are its entries'; the variant names none of its own.
    if !v.is_team() {
        let (algorithm, agent) = learner_keys(v)?;
        if let Some(a) = algorithm {
            t.insert("algorithm".into(), Value::String(a));
        }
        t.insert("agent".into(), Value::Table(agent));
    }
    if v.sharing != SharingConfig::none() {
        t.insert("sharing".into(), Value::Table(sharing_table(&v.sharing)?));
    }
    Ok(t)
}

/// A variant's `algorithm` (none for the default family) and `[agent]` table.
fn learner_keys(v: &Variant) -> Result<(Option<String>, Table), toml::ser::Error> {
    let settings = v.agent.settings();
    Ok((settings.algorithm(), settings.agent_table(&v.facts())?))
}

/// A team as `agents = [...]`: one entry per run of agents with the same name.
fn team_array(v: &Variant) -> Result<Value, toml::ser::Error> {
    let mut entries = Vec::new();
    for (i, count) in v.member_groups() {
        let m = &v.team[i];
        let view = v.for_agent(i);
        let (algorithm, agent) = learner_keys(&view)?;
        let mut e = Table::new();
        e.insert("name".into(), Value::String(m.name.clone()));
        e.insert("count".into(), int(count));
        e.insert(
            "algorithm".into(),
            Value::String(algorithm.unwrap_or_else(|| "dqn".into())),
        );
        e.insert("agent".into(), Value::Table(agent));
        let env = env_table(&m.env, true)?;
        let own: Table = env
            .into_iter()
            .filter(|(k, _)| VIEW_KEYS.contains(&k.as_str()))
            .collect();
        if !own.is_empty() {
            e.insert("env".into(), Value::Table(own));
        }
        if m.perturb.reward_scale != 1.0 {
            e.insert("reward_scale".into(), Value::Float(m.perturb.reward_scale));
        }
        if let Some((index, std)) = m.perturb.obs_noise {
            let mut n = Table::new();
            n.insert("index".into(), int(index));
            n.insert("std".into(), Value::Float(std));
            e.insert("obs_noise".into(), Value::Table(n));
        }
        if let Some(b) = &m.baseline {
            e.insert("baseline".into(), Value::String(b.clone()));
        }
        entries.push(Value::Table(e));
    }
    Ok(Value::Array(entries))
}

/// The `env` keys a team's entry sets for itself.
const VIEW_KEYS: [&str; 3] = ["state_bins", "state_bounds", "action_bins"];

/// An `[env]` table; without `view`, the keys a team's entries set are left out.
fn env_table(e: &super::EnvConfig, view: bool) -> Result<Table, toml::ser::Error> {
    let mut env = Table::new();
    match (&e.gymnasium, &e.game) {
        (Some(g), _) => env.insert("id".into(), Value::String(format!("gymnasium:{g}"))),
        (None, Some(g)) => env.insert("id".into(), Value::String(g.name())),
        (None, None) => env.insert("id".into(), val(&e.id)?),
    };
    if e.seeding != super::Seeding::Maces {
        env.insert("seeding".into(), val(&e.seeding)?);
    }
    if let Some(m) = e.max_episode_steps {
        env.insert("max_episode_steps".into(), int(m));
    }
    if let Some(s) = e.is_slippery {
        env.insert("is_slippery".into(), Value::Boolean(s));
    }
    if let Some(m) = &e.map {
        env.insert(
            "map".into(),
            Value::Array(m.iter().map(|r| Value::String(r.clone())).collect()),
        );
    }
    if let Some(k) = e.action_bins {
        env.insert("action_bins".into(), int(k));
    }
    if let Some(b) = &e.state_bins {
        env.insert("state_bins".into(), val(b)?);
    }
    if let Some(b) = &e.state_bounds {
        let pairs: Vec<[f64; 2]> = b
            .iter()
            .map(|&(l, h)| [f64::from(l), f64::from(h)])
            .collect();
        env.insert("state_bounds".into(), val(&pairs)?);
    }
    if let Some(l) = e.layout {
        env.insert("layout".into(), val(&l)?);
    }
    if !view {
        env.retain(|k, _| !VIEW_KEYS.contains(&k));
    }
    Ok(env)
}

fn sharing_table(s: &SharingConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("method".into(), val(&s.method)?);
    if let Some(c) = s.seac_coef {
        // SEAC takes no other key.
        t.insert("seac_coef".into(), Value::Float(c));
        return Ok(t);
    }
    t.insert("kappa".into(), int(s.kappa));
    t.insert("zeta".into(), int(s.zeta));
    if let Some(r) = s.zeta_relative {
        t.insert("zeta_relative".into(), Value::Float(r));
    }
    t.insert("occupancy".into(), val(&s.occupancy)?);
    if s.occupancy == crate::sharing::Occupancy::Simhash {
        t.insert("hash_bits".into(), int(s.hash_bits));
        t.insert("hash_tables".into(), int(s.hash_tables));
    }
    t.insert(
        "bins".into(),
        Value::Array(s.bins.iter().map(|b| int(*b)).collect()),
    );
    if let Some(b) = &s.bounds {
        let pairs = b
            .iter()
            .map(|(lo, hi)| Value::Array(vec![Value::Float(*lo as f64), Value::Float(*hi as f64)]))
            .collect();
        t.insert("bounds".into(), Value::Array(pairs));
    }
    t.insert(
        "tile_offsets".into(),
        Value::Array(s.tile_offsets.iter().map(|o| Value::Float(*o)).collect()),
    );
    for (k, b) in [
        ("dedup_tiles", s.dedup_tiles),
        ("per_cell", s.per_cell),
        ("fasterrl_draws", s.fasterrl_draws),
        ("completion_lag", s.completion_lag),
        ("finished_teach", s.finished_teach),
        ("skip_known", s.skip_known),
    ] {
        t.insert(k.into(), Value::Boolean(b));
    }
    t.insert("received_priority".into(), val(&s.received_priority)?);
    if let Some(a) = s.max_age {
        t.insert("max_age".into(), int(a));
        t.insert("age_unit".into(), val(&s.age_unit)?);
    }
    if let Some(d) = s.age_decay {
        t.insert("age_decay".into(), Value::Float(d));
    }
    if let Some(r) = &s.relay {
        t.insert("super_mode".into(), val(&r.mode)?);
        t.insert("bandwidth".into(), Value::Float(r.bandwidth));
        t.insert("super_window".into(), int(r.window));
    }
    Ok(t)
}
