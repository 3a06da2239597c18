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
    /// Whether the requester plays no more episodes after this round (finished, or
    /// reaching its goal or episode cap now): when every request of a round says so, the
    /// trial ends. Lets agents in separate processes stop on the same round.
    #[serde(default)]
    pub last: bool,
    /// Focused requests: the requester's explored cells (count > ζ), sorted. The mask is
    /// every other cell. `None` for naive requests (anything will do).
    pub explored: Option<Vec<u64>>,
    /// Experiences the requester has made so far (its sequence counter): what a teacher
    /// ages the requester's experiences by.
    #[serde(default)]
    pub steps: u32,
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

/// Where agents post requests and teachers deliver batches, round by round.
///
/// Everything crossing it is a plain serialisable value, so an implementation may live in
/// another process or machine: reading requests does not drain them, and `requests` and
/// `inbox` say how many agents they wait for, so a networked board can block until the
/// round is complete. The round's order is: every agent [`post`](Board::post)s; every
/// teacher reads [`requests`](Board::requests), [`deliver`](Board::deliver)s its batches
/// and marks itself [`answered`](Board::answered); every agent takes its
/// [`inbox`](Board::inbox); then [`end_round`](Board::end_round).
///
/// ```
/// use maces::sharing::{Board, InProcessBoard, Request, SharedBatch};
/// let mut board = InProcessBoard::default();
/// for agent in 0..2 {
///     board.post(Request { agent, round: 0, open: true, last: false, explored: None, steps: 0 }).unwrap();
/// }
/// assert_eq!(board.requests(0, 2).unwrap().len(), 2);
/// board.deliver(SharedBatch { from: 0, to: 1, round: 0, ..Default::default() }).unwrap();
/// board.answered(0, 0).unwrap();
/// board.answered(0, 1).unwrap();
/// assert_eq!(board.inbox(0, 1, 2).unwrap().len(), 1);
/// board.end_round(0).unwrap();
/// ```
pub trait Board: Send {
    /// What can go wrong (a transport failure, a timeout); `Infallible` in memory.
    type Error: std::error::Error + Send + Sync + 'static;
    /// Posts `req` for its round.
    fn post(&mut self, req: Request) -> Result<(), Self::Error>;
    /// All requests of `round` once `expected` agents have posted, sorted by agent.
    fn requests(&mut self, round: u64, expected: usize) -> Result<Vec<Request>, Self::Error>;
    /// Delivers `batch` to its requester's inbox.
    fn deliver(&mut self, batch: SharedBatch) -> Result<(), Self::Error>;
    /// Marks `teacher` as done answering `round`.
    fn answered(&mut self, round: u64, teacher: u8) -> Result<(), Self::Error>;
    /// Drains `agent`'s inbox for `round` once `teachers` teachers have answered, batches
    /// sorted by teacher index.
    fn inbox(
        &mut self,
        round: u64,
        agent: u8,
        teachers: usize,
    ) -> Result<Vec<SharedBatch>, Self::Error>;
    /// Forgets what is left of `round` (its requests and answer marks).
    fn end_round(&mut self, round: u64) -> Result<(), Self::Error>;
    /// Agents this board stopped waiting for (a networked board's dead peers); sorted.
    fn lost(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Received batches must have state rows of width `dim` and actions below `actions`; a
    /// networked board rejects others, and may send rows made of image frames of `frame`
    /// values as u8 frames (an in-process board needs neither).
    fn expect_rows(&mut self, _dim: usize, _frame: Option<usize>, _actions: usize) {}
}

/// A board in the memory of one process, for agents that run their halves in order.
#[derive(Debug, Default)]
pub struct InProcessBoard {
    requests: BTreeMap<(u64, u8), Request>,
    /// Per (round, requester): its batches as delivered (one map entry per inbox, not per
    /// batch: a 64-agent round delivers 4 032 batches on one thread).
    inboxes: BTreeMap<(u64, u8), Vec<SharedBatch>>,
    answered: BTreeMap<u64, usize>,
}

/// What can go wrong on an in-process board: a round read before it was complete, which
/// only a caller that breaks the round's order can cause.
#[derive(Debug, thiserror::Error)]
pub enum InProcessError {
    /// Fewer agents posted, or fewer teachers answered, than the caller waits for.
    #[error("round {round}: {what}: {got} of {expected} expected")]
    Incomplete {
        /// Round.
        round: u64,
        /// What was counted.
        what: &'static str,
        /// How many there were.
        got: usize,
        /// How many the caller waited for.
        expected: usize,
    },
}

impl Board for InProcessBoard {
    type Error = InProcessError;
    fn post(&mut self, req: Request) -> Result<(), InProcessError> {
        self.requests.insert((req.round, req.agent), req);
        Ok(())
    }
    fn requests(&mut self, round: u64, expected: usize) -> Result<Vec<Request>, InProcessError> {
        let got: Vec<Request> = self
            .requests
            .range((round, 0)..=(round, u8::MAX))
            .map(|(_, r)| r.clone())
            .collect();
        if got.len() < expected {
            return Err(InProcessError::Incomplete {
                round,
                what: "requests posted",
                got: got.len(),
                expected,
            });
        }
        Ok(got)
    }
    fn deliver(&mut self, batch: SharedBatch) -> Result<(), InProcessError> {
        self.inboxes
            .entry((batch.round, batch.to))
            .or_default()
            .push(batch);
        Ok(())
    }
    fn answered(&mut self, round: u64, _teacher: u8) -> Result<(), InProcessError> {
        *self.answered.entry(round).or_insert(0) += 1;
        Ok(())
    }
    fn inbox(
        &mut self,
        round: u64,
        agent: u8,
        teachers: usize,
    ) -> Result<Vec<SharedBatch>, InProcessError> {
        let got = self.answered.get(&round).copied().unwrap_or(0);
        if got < teachers {
            return Err(InProcessError::Incomplete {
                round,
                what: "teachers answered",
                got,
                expected: teachers,
            });
        }
        let mut got = self.inboxes.remove(&(round, agent)).unwrap_or_default();
        // Teacher order; a teacher that delivered twice counts with its last batch.
        got.sort_by_key(|b| b.from);
        got.reverse();
        got.dedup_by_key(|b| b.from);
        got.reverse();
        Ok(got)
    }
    fn end_round(&mut self, round: u64) -> Result<(), InProcessError> {
        self.requests.retain(|k, _| k.0 != round);
        self.inboxes.retain(|k, _| k.0 != round);
        self.answered.remove(&round);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inbox_is_in_teacher_order_and_drained() {
        let mut b = InProcessBoard::default();
        // Teacher 2 delivers twice: its last batch (dim 9) counts.
        for (from, dim) in [(2u8, 1), (0, 1), (2, 9), (1, 1)] {
            b.deliver(SharedBatch {
                from,
                to: 3,
                round: 7,
                dim,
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
        assert!(b.inbox(7, 3, 1).is_err(), "no teacher has answered yet");
        for t in 0..3 {
            b.answered(7, t).unwrap();
        }
        let got: Vec<(u8, usize)> = b
            .inbox(7, 3, 3)
            .unwrap()
            .iter()
            .map(|x| (x.from, x.dim))
            .collect();
        assert_eq!(got, vec![(0, 1), (1, 1), (2, 9)]);
        assert!(b.inbox(7, 3, 3).unwrap().is_empty());
        assert_eq!(b.inbox(7, 4, 3).unwrap().len(), 1);
        b.end_round(7).unwrap();
        assert!(b.inbox(7, 4, 1).is_err(), "the round is forgotten");
    }

    #[test]
    fn requests_round_trip_through_json() {
        let r = Request {
            agent: 1,
            round: 3,
            open: true,
            last: false,
            explored: Some(vec![4, 9]),
            steps: 77,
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
        assert!(b.requests(3, 3).is_err(), "two of three posted");
        let got = b.requests(3, 2).unwrap();
        assert_eq!(got.iter().map(|x| x.agent).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(b.requests(3, 2).unwrap(), got, "reading does not drain");
    }
}
