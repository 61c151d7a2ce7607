//! The evaluation results file (`RUN_DIR/eval/results.json`): written by `racer eval` and
//! `racer pipeline`, read by `racer report`. One cell per (agent, scenario, track).

use serde::{Deserialize, Serialize};

/// A mean with its bootstrap 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

/// One evaluation episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Final progress, %.
    pub progress: f64,
    /// Simulated seconds to complete the lap, when it was completed.
    pub lap_time: Option<f64>,
    pub completed: bool,
    /// The simapp `episode_status` that ended it.
    pub status: String,
    pub steps: u64,
    pub episode_return: f64,
}

/// One (agent, scenario, track) cell of Table 6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalCell {
    /// Experiment name (`tt_wide`, …).
    pub agent: String,
    /// `time_trial`, `object_avoidance` or `head_to_bot`.
    pub scenario: String,
    pub track: String,
    /// Whether this cell is the agent's native scenario (else a transfer / baseline cell).
    pub native: bool,
    pub episodes: Vec<EpisodeResult>,
    pub completion_rate: Estimate,
    pub progress: Estimate,
    /// Over completed episodes only; `None` when none completed.
    pub lap_time: Option<Estimate>,
    /// The project criterion: 5 consecutive evaluation episodes at 100 % progress.
    pub criterion_met: bool,
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct EvalResults {
    /// The checkpoint each agent was evaluated from.
    pub checkpoints: Vec<(String, String)>,
    pub cells: Vec<EvalCell>,
}
