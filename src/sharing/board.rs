//! Requests, shared batches, and the requests board through which agents exchange them.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What an agent asks its peers for at the end of an episode stage.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Request {
    /// The requesting agent.
    pub agent: u8,
    /// Sharing round.
    pub round: u64,
    /// Whether the requester still takes data (false: finished; answers are discarded).
    pub open: bool,
    /// Focused requests: the requester's explored cells (count > ζ), sorted. The mask is
    /// every other cell. `None` for naive requests (anything will do).
    pub explored: Option<Vec<u64>>,
}

/// A batch of experiences from one teacher to one requester, structure of arrays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct SharedBatch {
    /// Teacher.
    pub from: u8,
    /// Requester.
    pub to: u8,
    /// Sharing round.
    pub round: u64,
    /// State width.
    pub dim: usize,
    /// States, `[n][dim]`.
    pub s: Vec<f32>,
    /// Actions.
    pub a: Vec<u8>,
    /// Rewards.
    pub r: Vec<f32>,
    /// Terminal flags.
    pub terminal: Vec<bool>,
    /// Next states, `[n][dim]`.
    pub s2: Vec<f32>,
    /// Origin agent of each experience.
    pub origin: Vec<u8>,
    /// Sequence number of each experience at its origin.
    pub seq: Vec<u32>,
    /// The teacher's raw priority of each experience (prioritized methods only).
    pub priority: Vec<f32>,
}

impl SharedBatch {
    /// Number of experiences.
    pub fn len(&self) -> usize {
        self.a.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }
    /// Payload bytes: per experience 8·dim (two f32 states) + 1 (action) + 4 (reward)
    /// + 1 (terminal) + 1 (origin) + 4 (sequence) + 4 if priorities are carried.
    pub fn payload_bytes(&self) -> u64 {
        let per = 8 * self.dim + 11 + if self.priority.is_empty() { 0 } else { 4 };
        (self.len() * per) as u64
    }
}

/// Errors of a board.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// A transport failure (networked boards).
    #[error("board transport: {0}")]
    Transport(String),
}

/// Where agents post requests and teachers deliver batches, round by round.
///
/// Everything crossing it is a plain serialisable value, so an implementation may live in
/// another process or machine.
pub trait Board: Send {
    /// Posts `req` for its round.
    fn post(&mut self, req: Request) -> Result<(), BoardError>;
    /// All requests of `round`, sorted by agent.
    fn requests(&mut self, round: u64) -> Result<Vec<Request>, BoardError>;
    /// Delivers `batch` to its requester's inbox.
    fn deliver(&mut self, batch: SharedBatch) -> Result<(), BoardError>;
    /// Drains `agent`'s inbox for `round`, batches sorted by teacher index.
    fn inbox(&mut self, round: u64, agent: u8) -> Result<Vec<SharedBatch>, BoardError>;
}

/// A board in the memory of one process.
#[derive(Debug, Default)]
pub struct InProcessBoard {
    requests: BTreeMap<(u64, u8), Request>,
    inboxes: BTreeMap<(u64, u8, u8), SharedBatch>,
}

impl Board for InProcessBoard {
    fn post(&mut self, req: Request) -> Result<(), BoardError> {
        self.requests.insert((req.round, req.agent), req);
        Ok(())
    }
    fn requests(&mut self, round: u64) -> Result<Vec<Request>, BoardError> {
        let keys: Vec<_> = self
            .requests
            .range((round, 0)..=(round, u8::MAX))
            .map(|(k, _)| *k)
            .collect();
        Ok(keys
            .into_iter()
            .filter_map(|k| self.requests.remove(&k))
            .collect())
    }
    fn deliver(&mut self, batch: SharedBatch) -> Result<(), BoardError> {
        self.inboxes
            .insert((batch.round, batch.to, batch.from), batch);
        Ok(())
    }
    fn inbox(&mut self, round: u64, agent: u8) -> Result<Vec<SharedBatch>, BoardError> {
        let keys: Vec<_> = self
            .inboxes
            .range((round, agent, 0)..=(round, agent, u8::MAX))
            .map(|(k, _)| *k)
            .collect();
        Ok(keys
            .into_iter()
            .filter_map(|k| self.inboxes.remove(&k))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inbox_is_in_teacher_order_and_drained() {
        let mut b = InProcessBoard::default();
        for from in [2u8, 0, 1] {
            b.deliver(SharedBatch {
                from,
                to: 3,
                round: 7,
                ..Default::default()
            })
            .unwrap();
        }
        b.deliver(SharedBatch {
            from: 0,
            to: 4,
            round: 7,
            ..Default::default()
        })
        .unwrap();
        let got: Vec<u8> = b.inbox(7, 3).unwrap().iter().map(|x| x.from).collect();
        assert_eq!(got, vec![0, 1, 2]);
        assert!(b.inbox(7, 3).unwrap().is_empty());
        assert_eq!(b.inbox(7, 4).unwrap().len(), 1);
    }

    #[test]
    fn requests_round_trip_through_json() {
        let r = Request {
            agent: 1,
            round: 3,
            open: true,
            explored: Some(vec![4, 9]),
        };
        let back: Request = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let mut b = InProcessBoard::default();
        b.post(Request {
            agent: 2,
            ..r.clone()
        })
        .unwrap();
        b.post(r.clone()).unwrap();
        let got = b.requests(3).unwrap();
        assert_eq!(got.iter().map(|x| x.agent).collect::<Vec<_>>(), vec![1, 2]);
    }
}
