//! Episode outcomes: the simapp's `episode_status` values and how each maps onto gymnasium's
//! `terminated` / `truncated`.

use serde::{Deserialize, Serialize};

/// How a step left the episode. The string forms are the simapp's (sim-trace
/// `episode_status` column). Several rules can fire in one step; the simapp's priority
/// applies: time_up > lap_complete > crashed > off_track > reversed > immobilized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeStatus {
    /// The first step after a reset: the car is held at the start, reward 0.
    Prepare,
    #[default]
    InProgress,
    /// progress reached 100. Terminated.
    LapComplete,
    /// The car's footprint overlaps an obstacle, or it rear-ended a bot. Terminated.
    Crashed,
    /// No wheel on the road. Terminated.
    OffTrack,
    /// Progress fell on 15 consecutive steps. Terminated.
    Reversed,
    /// The model point moved ≤ 0.3 mm per step for 15 consecutive steps. Truncated.
    Immobilized,
    /// The step cap (100 000 by default) was reached. Truncated. The simapp ends such an
    /// episode with no status flag; we report it under the name the GT gym docs give it.
    TimeUp,
}

impl EpisodeStatus {
    /// The simapp's name.
    pub fn as_str(self) -> &'static str {
        match self {
            EpisodeStatus::Prepare => "prepare",
            EpisodeStatus::InProgress => "in_progress",
            EpisodeStatus::LapComplete => "lap_complete",
            EpisodeStatus::Crashed => "crashed",
            EpisodeStatus::OffTrack => "off_track",
            EpisodeStatus::Reversed => "reversed",
            EpisodeStatus::Immobilized => "immobilized",
            EpisodeStatus::TimeUp => "time_up",
        }
    }

    /// A terminal state of the MDP: no bootstrap (the GT gym's rule).
    pub fn is_terminated(self) -> bool {
        matches!(
            self,
            EpisodeStatus::LapComplete | EpisodeStatus::Crashed | EpisodeStatus::OffTrack | EpisodeStatus::Reversed
        )
    }

    /// Cut short for a reason outside the MDP: bootstrap from the final observation.
    pub fn is_truncated(self) -> bool {
        matches!(self, EpisodeStatus::Immobilized | EpisodeStatus::TimeUp)
    }

    pub fn is_done(self) -> bool {
        self.is_terminated() || self.is_truncated()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terminated_and_truncated_are_disjoint() {
        let all = [
            EpisodeStatus::Prepare,
            EpisodeStatus::InProgress,
            EpisodeStatus::LapComplete,
            EpisodeStatus::Crashed,
            EpisodeStatus::OffTrack,
            EpisodeStatus::Reversed,
            EpisodeStatus::Immobilized,
            EpisodeStatus::TimeUp,
        ];
        for s in all {
            assert!(!(s.is_terminated() && s.is_truncated()), "{s:?}");
            assert_eq!(serde_json::to_value(s).unwrap(), s.as_str());
        }
        assert!(EpisodeStatus::Reversed.is_terminated());
        assert!(EpisodeStatus::Immobilized.is_truncated());
        assert!(!EpisodeStatus::Prepare.is_done() && !EpisodeStatus::InProgress.is_done());
    }
}
