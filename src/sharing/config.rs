//! A variant's resolved sharing settings.

use super::methods::ShareMethod;
use serde::{Deserialize, Serialize};

/// At what priority received experiences enter a prioritized buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReceivedPriority {
    /// The receiver's current maximum, like its own new data (fasterRL).
    Max,
    /// The priority the teacher had for it.
    Teacher,
}

/// How experiences are counted into cells for Focused ES (see [`super::occupancy`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Occupancy {
    /// The thesis's joint grid over `bins` (with tile coding).
    #[default]
    Grid,
    /// Signs of `hash_bits` random projections, `hash_tables` times.
    Simhash,
    /// Joint `bins` of every pair of variables.
    Pairwise,
}

fn default_hash_bits() -> usize {
    8
}

fn default_hash_tables() -> usize {
    1
}

/// Resolved sharing settings of a variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SharingConfig {
    /// Method.
    pub method: ShareMethod,
    /// κ: experiences per batch.
    pub kappa: usize,
    /// ζ: a cell is unexplored for a requester when its count is ≤ ζ.
    pub zeta: usize,
    /// When set, ζ is ⌊this × the requester's mean count per non-empty cell⌋ instead.
    #[serde(default)]
    pub zeta_relative: Option<f64>,
    /// The occupancy measure of Focused ES.
    #[serde(default)]
    pub occupancy: Occupancy,
    /// SimHash: projections per table.
    #[serde(default = "default_hash_bits")]
    pub hash_bits: usize,
    /// SimHash: tables.
    #[serde(default = "default_hash_tables")]
    pub hash_tables: usize,
    /// Bins per observation variable.
    pub bins: Vec<usize>,
    /// Bounds per variable; `None`: the observation space's, clipped to ±10.
    pub bounds: Option<Vec<(f32, f32)>>,
    /// Tile offsets (fractions of each variable's range); `[0]` is plain aggregation.
    pub tile_offsets: Vec<f64>,
    /// List each experience once per request even if several tilings mark it unexplored.
    pub dedup_tiles: bool,
    /// Focused ES draws spread over the unexplored cells (one per cell, pass after pass).
    #[serde(default)]
    pub per_cell: bool,
    /// fasterRL's draws: prioritized ES with replacement; prioritized focused exactly κ.
    pub fasterrl_draws: bool,
    /// Priority of received experiences.
    pub received_priority: ReceivedPriority,
    /// fasterRL's completion lag: an agent that solves still gets that round's batches.
    pub completion_lag: bool,
    /// Finished agents keep answering requests from their frozen buffers.
    pub finished_teach: bool,
    /// Skip experiences the requester produced or already holds.
    pub skip_known: bool,
    /// Experience ageing: teachers draw only from the newest this-many experiences of
    /// their buffers (their own and those they received); `None`: from all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_age: Option<usize>,
    /// What `max_age` counts: places in the teacher's buffer, or steps of the experience's
    /// maker since it made it.
    #[serde(default, skip_serializing_if = "AgeUnit::is_slots")]
    pub age_unit: AgeUnit,
    /// A received experience `a` steps old (the receiver's experiences made since, standing
    /// for its maker's) weighs `age_decay^a` in the receiver's loss; `None`: weight 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub age_decay: Option<f64>,
    /// SUPER's relay settings (`sharing.method = "super"` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relay: Option<super::relay::RelayConfig>,
    /// SEAC's λ, the weight of the peers' rollouts (`sharing.method = "seac"` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seac_coef: Option<f64>,
}

/// What an experience's age counts (`sharing.age_unit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgeUnit {
    /// Newer experiences pushed into the teacher's buffer after it.
    #[default]
    Slots,
    /// Experiences its maker made after it (in a Markov game: the game's steps since).
    Steps,
}

impl AgeUnit {
    fn is_slots(&self) -> bool {
        *self == AgeUnit::Slots
    }
}

impl SharingConfig {
    /// Bytes of the Focused ES occupancy grid over a buffer of `buffer_size` experiences of
    /// `variables` observation variables (0 for the other methods), an upper bound.
    pub(crate) fn grid_bytes(&self, buffer_size: usize, variables: usize) -> usize {
        // Each stored transition sits in one cell list per tiling (its slot and list id, 8 B),
        // and each cell costs about 120 B (FIFO header and smallest allocation, count, hash
        // index entry, two sorted-order entries): bounded by one cell per entry, as in six
        // dimensions.
        let tilings = self.cells_per_experience(self.bins.len().max(variables));
        if self.method.is_focused() {
            buffer_size * tilings.max(1) * 128
        } else {
            0
        }
    }

    /// Cells each experience counts in (the tilings of the measure the trial builds) for
    /// observations of `variables` variables: tile offsets, SimHash tables or variable pairs.
    pub(crate) fn cells_per_experience(&self, variables: usize) -> usize {
        match self.occupancy {
            Occupancy::Grid => self.tile_offsets.len(),
            Occupancy::Simhash => self.hash_tables,
            Occupancy::Pairwise => variables * variables.saturating_sub(1) / 2,
        }
    }
    /// No sharing.
    pub fn none() -> Self {
        SharingConfig {
            method: ShareMethod::None,
            kappa: 128,
            zeta: 10,
            zeta_relative: None,
            occupancy: Occupancy::Grid,
            hash_bits: default_hash_bits(),
            hash_tables: default_hash_tables(),
            bins: vec![],
            bounds: None,
            tile_offsets: vec![0.0],
            dedup_tiles: false,
            per_cell: false,
            fasterrl_draws: false,
            received_priority: ReceivedPriority::Teacher,
            completion_lag: false,
            finished_teach: true,
            skip_known: false,
            max_age: None,
            age_unit: AgeUnit::Slots,
            age_decay: None,
            relay: None,
            seac_coef: None,
        }
    }
}
