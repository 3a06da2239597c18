//! The `compat = "fasterrl"` preset: one layer of defaults merged under the user's keys.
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

/// Merges the preset named by the table's `compat` key under its keys.
pub(super) fn apply_preset(table: &mut toml::Table) {
    let fasterrl = matches!(table.get("compat"), Some(toml::Value::String(s)) if s == "fasterrl");
    if !fasterrl {
        return;
    }
    let Ok(mut layer) = FASTERRL.parse::<toml::Table>() else {
        unreachable!("the embedded preset is valid TOML");
    };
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
        apply_preset(&mut t);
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
        apply_preset(&mut t);
        assert_eq!(t, before);
    }
}
