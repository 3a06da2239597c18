//! Agents of one trial in separate processes: the metadata every agent of a run must
//! agree on, and connecting one agent to its trial's Redis board.

use super::config::Experiment;
use crate::sharing::redis_board::{
    BoardAddress, RedisBoard, RedisBoardError, RedisOptions, RedisTarget,
};

/// FNV-1a, 64 bits: a stable hash of the resolved config's JSON (not for security).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// A stable hash of the resolved experiment (16 hex digits): two configs with the same
/// hash run the same trials with the same seeds.
pub fn config_hash(exp: &Experiment) -> String {
    let json = serde_json::to_string(exp).unwrap_or_default();
    format!("{:016x}", fnv1a(json.as_bytes()))
}

/// What every agent of a run must agree on: the maces version, the resolved config's
/// hash, and per variant its agents, κ and ζ (named so a mismatch says what differs).
pub fn board_metadata(exp: &Experiment) -> Vec<(String, String)> {
    let mut m = vec![
        (
            "maces_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("config_hash".to_string(), config_hash(exp)),
    ];
    for v in &exp.variants {
        m.push((format!("{}.agents", v.name), v.agents.to_string()));
        m.push((format!("{}.kappa", v.name), v.sharing.kappa.to_string()));
        m.push((format!("{}.zeta", v.name), v.sharing.zeta.to_string()));
    }
    m
}

/// Connects agent `agent` of trial `trial` of `variant` of `exp` to its board on `target`
/// under run id `run_id`.
pub fn connect_agent_board(
    target: RedisTarget,
    exp: &Experiment,
    run_id: &str,
    variant: &str,
    trial: usize,
    agent: usize,
    opts: RedisOptions,
) -> Result<RedisBoard, RedisBoardError> {
    let agents = exp
        .variants
        .iter()
        .find(|v| v.name == variant)
        .map_or(0, |v| v.agents);
    let addr = BoardAddress {
        experiment: exp.name.clone(),
        run_id: run_id.to_string(),
        variant: variant.to_string(),
        trial,
        agent: u8::try_from(agent).unwrap_or(u8::MAX),
        agents,
    };
    RedisBoard::connect(target, addr, &board_metadata(exp), opts)
}
