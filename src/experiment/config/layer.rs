//! The `compat = "fasterrl"` and `compat = "sb3"` presets: one layer of defaults merged
//! under the user's keys.
//!
//! Invariant: a key the user wrote always wins; the layer only fills keys left out, and
//! never creates a section the user did not write (no `[sharing]` for a variant without
//! sharing), except `agent.per` of a prioritized agent.

/// The original code's quirks (spec §10), as config keys.
const FASTERRL: &str = r#"
[agent]
timeout_is_terminal = true
init_weights = "same_everywhere"

[agent.per]
priority = "weighted_squared_td"
beta_cap = false
weight_norm = "batch_max"

[sharing]
fasterrl_draws = true
received_priority = "max"
completion_lag = true
"#;

/// Stable-Baselines3's A2C defaults (`stable_baselines3.A2C` and its `MlpPolicy`): RMSprop
/// (α 0.99, ε 1e-5) at 7e-4, 5 steps, λ 1, no entropy bonus, value coefficient 0.5, gradient
/// norm ≤ 0.5, separate 64-64 tanh networks with orthogonal initialisation, advantages not
/// normalised. The number of environments is the user's (SB3 takes the vectorised env's).
const SB3_A2C: &str = r#"
[agent]
hidden = [64, 64]
lr = 7e-4
gamma = 0.99
n_steps = 5
gae_lambda = 1.0
ent_coef = 0.0
vf_coef = 0.5
max_grad_norm = 0.5
normalize = false
shared_trunk = false
activation = "tanh"
ortho_init = true
optimizer = "rmsprop"
rms_alpha = 0.99
rms_eps = 1e-5
"#;

/// Merges the preset named by the table's `compat` key under its keys; says why when the
/// preset does not fit the learner.
pub(super) fn apply_preset(table: &mut toml::Table) -> Result<(), String> {
    let compat = table.get("compat").and_then(|v| v.as_str());
    if compat == Some("sb3") {
        return apply_sb3(table);
    }
    if compat != Some("fasterrl") {
        return Ok(());
    }
    let mut layer = embedded(FASTERRL);
    // A tabular learner has no networks and no prioritized replay: of the agent quirks only
    // the terminal time limit applies to it.
    let dqn = table
        .get("algorithm")
        .and_then(|a| a.as_str())
        .is_none_or(|a| a == "dqn");
    if !dqn && let Some(toml::Value::Table(agent)) = layer.get_mut("agent") {
        agent.retain(|k, _| k == "timeout_is_terminal");
    }
    if let Some(toml::Value::Table(agent)) = table.get_mut("agent")
        && agent.get("prioritized") == Some(&toml::Value::Boolean(true))
        && !agent.contains_key("per")
    {
        agent.insert("per".into(), toml::Value::Table(toml::Table::new()));
    }
    merge_under(table, &layer);
    Ok(())
}

/// `compat = "sb3"`: Stable-Baselines3's defaults of an A2C learner.
fn apply_sb3(table: &mut toml::Table) -> Result<(), String> {
    let algorithm = table.get("algorithm").and_then(|a| a.as_str());
    if algorithm != Some("a2c") {
        return Err(format!(
            "`compat` = \"sb3\" is not allowed with algorithm = {}: it presets Stable-Baselines3's \
             A2C (PPO, SAC and TD3 have SB3's defaults already)",
            algorithm.map_or("\"dqn\" (the default)".to_string(), |a| format!("\"{a}\""))
        ));
    }
    let mut layer = embedded(SB3_A2C);
    // A user who keeps Adam keeps Adam's keys only.
    let adam = table
        .get("agent")
        .and_then(|a| a.get("optimizer"))
        .and_then(|o| o.as_str())
        == Some("adam");
    if adam && let Some(toml::Value::Table(agent)) = layer.get_mut("agent") {
        agent.remove("rms_alpha");
        agent.remove("rms_eps");
    }
    if !table.contains_key("agent") {
        table.insert("agent".into(), toml::Value::Table(toml::Table::new()));
    }
    merge_under(table, &layer);
    Ok(())
}

/// An embedded preset as a table.
fn embedded(preset: &str) -> toml::Table {
    let Ok(layer) = preset.parse::<toml::Table>() else {
        unreachable!("the embedded presets are valid TOML");
    };
    layer
}

/// Fills `user` with the keys of `layer` it lacks, recursing into sections both have.
fn merge_under(user: &mut toml::Table, layer: &toml::Table) {
    for (k, lv) in layer {
        match (user.get_mut(k), lv) {
            (Some(toml::Value::Table(u)), toml::Value::Table(l)) => merge_under(u, l),
            (Some(_), _) | (None, toml::Value::Table(_)) => {}
            (None, v) => {
                user.insert(k.clone(), v.clone());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(s: &str) -> toml::Table {
        s.parse().expect("toml")
    }

    #[test]
    fn user_keys_win_and_sections_are_not_created() {
        let mut t = table(
            "compat = \"fasterrl\"\n[agent]\ntimeout_is_terminal = false\nprioritized = true\n",
        );
        apply_preset(&mut t).expect("fits");
        let agent = t["agent"].as_table().expect("agent");
        assert_eq!(agent["timeout_is_terminal"].as_bool(), Some(false));
        assert_eq!(agent["init_weights"].as_str(), Some("same_everywhere"));
        assert_eq!(agent["per"]["beta_cap"].as_bool(), Some(false));
        assert!(!t.contains_key("sharing"), "no sharing section appears");
    }

    #[test]
    fn no_preset_no_change() {
        let before = table("[agent]\nlr = 1.0\n[sharing]\nmethod = \"naive\"\n");
        let mut t = before.clone();
        apply_preset(&mut t).expect("fits");
        assert_eq!(t, before);
    }
}
