//! A heterogeneous team in a report: one row, curve and sample per team member, named
//! `<variant>.<member>`, as if each member were a variant of its own.
//!
//! Invariant: a report of a file without teams is unchanged; a member's row holds exactly
//! the result lines whose `member` names it.

use crate::experiment::{Experiment, Variant};

/// The report name of a result line's group: its variant, or `<variant>.<member>`.
pub fn group_name(variant: &str, member: Option<&str>) -> String {
    match member {
        None => variant.to_string(),
        Some(m) => format!("{variant}.{m}"),
    }
}

/// `exp` with every team variant replaced by one variant per member, in member order:
/// named by [`group_name`], with the member's agents counted, learner and baseline (the
/// member's, else the variant's).
pub fn split_teams(exp: &Experiment) -> Experiment {
    if !exp.variants.iter().any(Variant::is_team) {
        return exp.clone();
    }
    let mut variants = Vec::new();
    for v in &exp.variants {
        if !v.is_team() {
            variants.push(v.clone());
            continue;
        }
        for (i, count) in v.member_groups() {
            let m = &v.team[i];
            let mut own = v.for_agent(i).into_owned();
            own.name = group_name(&v.name, Some(&m.name));
            own.agents = count;
            own.baseline = m.baseline.clone().or_else(|| v.baseline.clone());
            variants.push(own);
        }
    }
    Experiment {
        variants,
        ..exp.clone()
    }
}
