//! The TD targets the value learners share: the tabular family's and the tile-coded
//! linear family's `rule` key (so neither family imports the other).

use serde::{Deserialize, Serialize};

/// Which one-step TD target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdRule {
    /// r + γ max_a Q(s′, a).
    QLearning,
    /// r + γ Q(s′, a′), a′ the next action taken.
    Sarsa,
    /// r + γ Σ_a π(a|s′) Q(s′, a) under the ε-greedy policy.
    ExpectedSarsa,
    /// n-step Sarsa (§7.2): Σ_{i<n} γ^i r_{t+i+1} + γⁿ Q(s_{t+n}, a_{t+n}); n = 1 is Sarsa.
    NStepSarsa,
    /// n-step tree backup (§7.5) toward the greedy policy, off-policy without importance
    /// sampling; n = 1 is Q-learning.
    TreeBackup,
    /// n-step Q-learning off-policy by per-decision importance sampling with control
    /// variates (§7.4, eq. 7.14) toward the greedy policy; n = 1 is Q-learning.
    NStepQ,
    /// Monte Carlo control (§5.3–5.7): at the end of each episode every (first-visit or
    /// every-visit) step moves toward its return; off-policy with importance sampling.
    MonteCarlo,
}
