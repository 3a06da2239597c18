//! The resolved experiment written back as a config file, every key explicit.
//!
//! Invariant: `Experiment::parse(&exp.to_toml()?)` gives `exp` back.

use super::{AgentConfig, Experiment, Variant};
use crate::agent::TargetUpdate;
use crate::agent::{DdpgConfig, Noise, PgAlgorithm, PgConfig};
use crate::agent::{Importance, LinearConfig, StepSize, TabularConfig, TdRule};
use crate::env::Space;
use crate::nn::Network;
use crate::sharing::SharingConfig;
use serde::Serialize;
use toml::{Table, Value};

fn val<T: Serialize + ?Sized>(x: &T) -> Result<Value, toml::ser::Error> {
    Value::try_from(x)
}

fn int(x: impl TryInto<i64>) -> Value {
    Value::Integer(x.try_into().unwrap_or(i64::MAX))
}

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
    t.insert("agents".into(), int(v.agents));
    if let Some(b) = &v.baseline {
        t.insert("baseline".into(), Value::String(b.clone()));
    }
    if let Some(th) = &v.thesis {
        t.insert("thesis".into(), val(th)?);
    }
    let mut env = Table::new();
    match &v.env.gymnasium {
        Some(g) => env.insert("id".into(), Value::String(format!("gymnasium:{g}"))),
        None => env.insert("id".into(), val(&v.env.id)?),
    };
    if v.env.seeding != super::Seeding::Maces {
        env.insert("seeding".into(), val(&v.env.seeding)?);
    }
    if let Some(m) = v.env.max_episode_steps {
        env.insert("max_episode_steps".into(), int(m));
    }
    if let Some(s) = v.env.is_slippery {
        env.insert("is_slippery".into(), Value::Boolean(s));
    }
    if let Some(m) = &v.env.map {
        env.insert(
            "map".into(),
            Value::Array(m.iter().map(|r| Value::String(r.clone())).collect()),
        );
    }
    if let Some(k) = v.env.action_bins {
        env.insert("action_bins".into(), int(k));
    }
    if let Some(l) = v.env.layout {
        env.insert("layout".into(), val(&l)?);
    }
    t.insert("env".into(), Value::Table(env));
    let mut goal = Table::new();
    goal.insert("window".into(), int(v.goal.window));
    goal.insert("bound".into(), Value::Float(v.goal.bound));
    goal.insert("max_episodes".into(), int(v.goal.max_episodes));
    t.insert("goal".into(), Value::Table(goal));
    match &v.agent {
        AgentConfig::Tabular(c) => {
            t.insert("algorithm".into(), val(&c.rule)?);
        }
        AgentConfig::Linear(l) => {
            let name = match l.rule {
                TdRule::QLearning => "linear_q_learning",
                _ => "linear_sarsa",
            };
            t.insert("algorithm".into(), Value::String(name.into()));
        }
        AgentConfig::Policy(p) => {
            t.insert("algorithm".into(), val(&p.algorithm)?);
        }
        AgentConfig::Ddpg(_) => {
            t.insert("algorithm".into(), Value::String("ddpg".into()));
        }
        AgentConfig::Dqn(_) => {}
    }
    t.insert("agent".into(), Value::Table(agent_table(v)?));
    if v.sharing != SharingConfig::none() {
        t.insert("sharing".into(), Value::Table(sharing_table(&v.sharing)?));
    }
    Ok(t)
}

fn agent_table(v: &Variant) -> Result<Table, toml::ser::Error> {
    let a = match &v.agent {
        AgentConfig::Dqn(a) => a,
        AgentConfig::Tabular(c) => return tabular_table(c),
        AgentConfig::Linear(l) => return linear_table(l),
        AgentConfig::Policy(p) => return policy_table(p, v),
        AgentConfig::Ddpg(d) => return ddpg_table(d),
    };
    let mut t = Table::new();
    t.insert("network".into(), val(&a.network)?);
    if a.network == Network::Mlp {
        t.insert(
            "hidden".into(),
            Value::Array(a.hidden.iter().map(|h| int(*h)).collect()),
        );
    }
    t.insert("lr".into(), Value::Float(a.lr));
    t.insert("gamma".into(), Value::Float(a.gamma));
    t.insert("batch_size".into(), int(a.batch_size));
    t.insert("buffer_size".into(), int(a.buffer_size));
    t.insert("eps_start".into(), Value::Float(a.eps_start));
    t.insert("eps_final".into(), Value::Float(a.eps_final));
    t.insert("eps_decay_frames".into(), int(a.eps_decay_frames));
    match a.target_update {
        TargetUpdate::Soft { tau } => {
            t.insert("target_update".into(), Value::String("soft".into()));
            t.insert("tau".into(), Value::Float(tau));
        }
        TargetUpdate::Hard { every } => {
            t.insert("target_update".into(), Value::String("hard".into()));
            t.insert("sync_every".into(), int(every));
        }
    }
    t.insert("double".into(), Value::Boolean(a.double));
    if let Some(g) = a.grad_clip {
        t.insert("grad_clip".into(), Value::Float(g));
    }
    t.insert(
        "timeout_is_terminal".into(),
        Value::Boolean(a.timeout_is_terminal),
    );
    t.insert("init_weights".into(), val(&v.init_weights)?);
    t.insert("learn_every".into(), int(a.learn_every));
    t.insert("prioritized".into(), Value::Boolean(a.per.is_some()));
    if let Some(p) = &a.per {
        let mut per = Table::new();
        per.insert("alpha".into(), Value::Float(p.alpha));
        per.insert("beta_start".into(), Value::Float(p.beta_start));
        per.insert("beta_frames".into(), int(p.beta_frames));
        per.insert("eps".into(), Value::Float(p.eps));
        per.insert("priority".into(), val(&p.priority)?);
        per.insert("beta_cap".into(), Value::Boolean(p.beta_cap));
        per.insert("weight_norm".into(), val(&p.weight_norm)?);
        t.insert("per".into(), Value::Table(per));
    }
    Ok(t)
}

/// A config struct as a table, every field written.
fn struct_table<T: Serialize>(x: &T) -> Result<Table, toml::ser::Error> {
    match val(x)? {
        Value::Table(t) => Ok(t),
        _ => Ok(Table::new()),
    }
}

fn policy_table(p: &PgConfig, v: &Variant) -> Result<Table, toml::ser::Error> {
    let mut t = struct_table(p)?;
    t.remove("algorithm");
    let keep = super::policy::pg_keys(p.algorithm);
    let continuous = matches!(v.env.action_space(), None | Some(Space::Box { .. }));
    t.retain(|k, _| {
        keep.contains(&k)
            || ["hidden", "lr", "gamma", "timeout_is_terminal"].contains(&k)
            || (k == "log_std_init" && continuous)
    });
    if p.algorithm == PgAlgorithm::Reinforce && !p.baseline {
        t.remove("vf_coef");
        t.remove("shared_trunk");
    }
    Ok(t)
}

fn ddpg_table(d: &DdpgConfig) -> Result<Table, toml::ser::Error> {
    let mut t = struct_table(d)?;
    if d.noise != Noise::OrnsteinUhlenbeck {
        t.remove("ou_theta");
    }
    Ok(t)
}

fn linear_table(l: &LinearConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("alpha".into(), Value::Float(l.alpha));
    t.insert("gamma".into(), Value::Float(l.gamma));
    t.insert("eps_start".into(), Value::Float(l.eps_start));
    t.insert("eps_final".into(), Value::Float(l.eps_final));
    t.insert("eps_decay_frames".into(), int(l.eps_decay_frames));
    t.insert("tilings".into(), int(l.tilings));
    t.insert(
        "bins".into(),
        Value::Array(l.bins.iter().map(|b| int(*b)).collect()),
    );
    if let Some(b) = &l.bounds {
        let pairs = b
            .iter()
            .map(|(lo, hi)| Value::Array(vec![Value::Float(*lo as f64), Value::Float(*hi as f64)]))
            .collect();
        t.insert("bounds".into(), Value::Array(pairs));
    }
    t.insert("initial_w".into(), Value::Float(l.initial_w));
    Ok(t)
}

fn tabular_table(c: &TabularConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("step_size".into(), val(&c.step_size)?);
    if c.step_size == StepSize::Constant {
        t.insert("alpha".into(), Value::Float(c.alpha));
    }
    t.insert("gamma".into(), Value::Float(c.gamma));
    t.insert("eps_start".into(), Value::Float(c.eps_start));
    t.insert("eps_final".into(), Value::Float(c.eps_final));
    t.insert("eps_decay_frames".into(), int(c.eps_decay_frames));
    t.insert("initial_q".into(), Value::Float(c.initial_q));
    t.insert(
        "timeout_is_terminal".into(),
        Value::Boolean(c.timeout_is_terminal),
    );
    if matches!(
        c.rule,
        TdRule::NStepSarsa | TdRule::TreeBackup | TdRule::NStepQ
    ) {
        t.insert("n".into(), int(c.n));
    }
    if c.buffer_size > 0 {
        t.insert("buffer_size".into(), int(c.buffer_size));
    }
    if c.rule == TdRule::MonteCarlo {
        t.insert("first_visit".into(), Value::Boolean(c.first_visit));
        t.insert("importance".into(), val(&c.importance)?);
        if c.importance == Importance::Weighted {
            t.remove("step_size");
            t.remove("alpha");
        }
    }
    Ok(t)
}

fn sharing_table(s: &SharingConfig) -> Result<Table, toml::ser::Error> {
    let mut t = Table::new();
    t.insert("method".into(), val(&s.method)?);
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
    Ok(t)
}
