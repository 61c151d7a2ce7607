//! Reward functions over the AWS reward parameters, selectable by name.
//!
//! The paper's three functions (Table 2) share a time-trial base:
//! `dense = 1[all wheels on track] · (0.4·c + 0.4·s + 0.2·h)` with `c = 1 − (d/(W/2))²`
//! (clamped at 0 beyond the half-width), `s = speed / max action speed` and
//! `h = cos(Δθ)` between the car's heading and the bearing from the model point to the next
//! waypoint. Object avoidance adds `−2·exp(−d_obj/0.5)` (nearest obstacle centre) and `+0.1`
//! when the car is on the other side of the centreline from the next obstacle; head-to-bot
//! adds `−3·exp(−d_bot/0.4)` (nearest bot) and `+1` for every bot the car passes
//! (behind → ahead along the centreline).
//!
//! **Clamp.** The paper clamps rewards from below at 1e-3 yet lists negative terms. We apply
//! the clamp to the dense per-step shaping only (so proximity penalties can pull a step's
//! shaping down to 1e-3 but not below), and add the terminal terms on top of it: `+1` on lap
//! completion, `−10` on a crash or going off track. The overtake bonus is an event, added on
//! top like the terminal terms.

use crate::episode::EpisodeStatus;
use crate::params::RewardParams;
use std::sync::Arc;

/// What a reward function sees each step.
#[derive(Debug, Clone, Copy)]
pub struct RewardInput<'a> {
    pub params: &'a RewardParams,
    /// How the step ended (in progress, lap complete, crashed, …).
    pub status: EpisodeStatus,
    /// The largest speed of the action space, to normalise `speed` to [0, 1].
    pub max_speed: f64,
}

/// A per-env reward function. Stateful functions (overtakes) reset with the episode.
pub trait RewardFn: Send {
    /// The name used in configs.
    fn name(&self) -> &'static str;
    /// Called at the start of every episode, with the prepare step's params.
    fn reset(&mut self, _params: &RewardParams) {}
    /// The reward for one RUN step. Built-in functions never fail; a user's function (a
    /// Python file) can, and the error stops the episode's env (see [`RewardError`]).
    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError>;
}

/// A reward function failed: it raised, returned something that is not a finite number, or
/// took longer than its time limit. `message` says which, with the function's own report
/// (a Python traceback); the env adds where (track, episode, step, params).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct RewardError {
    pub message: String,
}

impl RewardError {
    pub fn new(message: impl Into<String>) -> Self {
        RewardError {
            message: message.into(),
        }
    }
}

/// Builds one [`RewardFn`] per env from a loaded reward definition (a compiled Python file,
/// a Python callable). Shared by all envs of one environment configuration.
pub trait RewardFactory: Send + Sync {
    /// A fresh per-env instance.
    fn make(&self) -> Box<dyn RewardFn>;
}

/// Loads reward functions that are not built in: `reward_function` names a file (a path
/// ending in `.py`). racer-sim has no Python: whoever builds an env passes the provider in
/// (`EnvShared::with_provider`), as a physics engine takes its hooks; the `racer` program and
/// the Python package pass racer-python's embedded-Python one.
pub trait RewardProvider: Send + Sync {
    /// Loads the reward file `file`, each call limited to `time_limit`; the error says why it
    /// cannot be used (syntax error, no `reward_function` in the file, ...).
    fn load(
        &self,
        file: &std::path::Path,
        time_limit: std::time::Duration,
    ) -> Result<Arc<dyn RewardFactory>, RewardError>;
}

/// The provider of a program without Python: built-in rewards only, a reward file is an
/// error that says so.
pub struct BuiltInRewards;

impl RewardProvider for BuiltInRewards {
    fn load(
        &self,
        file: &std::path::Path,
        _time_limit: std::time::Duration,
    ) -> Result<Arc<dyn RewardFactory>, RewardError> {
        Err(RewardError::new(format!(
            "{:?} is a reward file, and this program has no Python reward support \
             (the `racer` program and the Python package have it)",
            file.display().to_string()
        )))
    }
}

/// Names accepted by [`make_reward_fn`].
pub const REWARD_FUNCTIONS: &[&str] = &["time_trial", "object_avoidance", "head_to_bot", "follow_center_line"];

/// Whether `name` is a reward file rather than a built-in name (it ends in `.py`).
pub fn is_reward_file(name: &str) -> bool {
    name.ends_with(".py")
}

/// Builds a built-in reward function by its config name.
pub fn make_reward_fn(name: &str) -> Option<Box<dyn RewardFn>> {
    match name {
        "time_trial" => Some(Box::new(TimeTrial)),
        "object_avoidance" => Some(Box::new(ObjectAvoidance)),
        "head_to_bot" => Some(Box::new(HeadToBot::default())),
        "follow_center_line" => Some(Box::new(FollowCenterLine)),
        _ => None,
    }
}

struct BuiltIn(&'static str);

impl RewardFactory for BuiltIn {
    fn make(&self) -> Box<dyn RewardFn> {
        make_reward_fn(self.0).expect("a built-in name")
    }
}

/// The factory for a config's `reward_function` (`name`): a built-in name, or a file that
/// `provider` loads with calls limited to `time_limit`.
pub fn reward_factory(
    name: &str,
    time_limit: std::time::Duration,
    provider: &dyn RewardProvider,
) -> Result<Arc<dyn RewardFactory>, RewardError> {
    if let Some(builtin) = REWARD_FUNCTIONS.iter().find(|n| **n == name) {
        return Ok(Arc::new(BuiltIn(builtin)));
    }
    if !is_reward_file(name) {
        return Err(RewardError::new(format!(
            "{name:?} is neither a built-in reward ({}) nor a Python file (*.py)",
            REWARD_FUNCTIONS.join(", ")
        )));
    }
    provider.load(std::path::Path::new(name), time_limit)
}

/// A reward function failed during a step: where, with the params it was given. The env
/// that returned it must not be stepped again (its episode is in an undefined state).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "reward function failed on {track} (env {env}, episode {episode}, step {step}):\n{reason}\nparams: {params_json}"
)]
pub struct RewardFailure {
    pub env: usize,
    pub track: String,
    /// Episodes this env finished before this one (0: its first).
    pub episode: u64,
    /// `params["steps"]` of the failing call.
    pub step: u64,
    /// The params dict the function was called with, as JSON.
    pub params_json: String,
    /// The function's own error (a Python traceback, a wrong return value, a timeout).
    pub reason: String,
}

/// The lower clamp of the dense shaping (paper §2.1).
pub const DENSE_FLOOR: f64 = 1e-3;

/// The time-trial shaping terms, before gating and clamping.
fn time_trial_terms(input: &RewardInput<'_>) -> f64 {
    let p = input.params;
    let half = 0.5 * p.track_width;
    let c = if half > 0.0 {
        (1.0 - (p.distance_from_center / half).powi(2)).max(0.0)
    } else {
        0.0
    };
    let s = if input.max_speed > 0.0 {
        (p.speed / input.max_speed).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let next = p.waypoints.get(p.closest_waypoints[1]).copied().unwrap_or([p.x, p.y]);
    let bearing = (next[1] - p.y).atan2(next[0] - p.x);
    let h = (p.heading.to_radians() - bearing).cos();
    0.4 * c + 0.4 * s + 0.2 * h
}

fn terminal_terms(status: EpisodeStatus) -> f64 {
    match status {
        EpisodeStatus::LapComplete => 1.0,
        EpisodeStatus::Crashed | EpisodeStatus::OffTrack => -10.0,
        _ => 0.0,
    }
}

fn gate(p: &RewardParams) -> f64 {
    if p.all_wheels_on_track {
        1.0
    } else {
        0.0
    }
}

/// Distance from the model point to the nearest object among `indices`.
fn nearest_object(p: &RewardParams) -> Option<(usize, f64)> {
    p.objects_location
        .iter()
        .enumerate()
        .map(|(i, o)| (i, ((o[0] - p.x).powi(2) + (o[1] - p.y).powi(2)).sqrt()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Paper Table 2, time-trial column.
pub struct TimeTrial;

impl RewardFn for TimeTrial {
    fn name(&self) -> &'static str {
        "time_trial"
    }
    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError> {
        let dense = gate(input.params) * time_trial_terms(input);
        Ok(dense.max(DENSE_FLOOR) + terminal_terms(input.status))
    }
}

/// Paper Table 2, object-avoidance column.
pub struct ObjectAvoidance;

impl RewardFn for ObjectAvoidance {
    fn name(&self) -> &'static str {
        "object_avoidance"
    }
    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError> {
        let p = input.params;
        let mut dense = time_trial_terms(input);
        if let Some((_, d)) = nearest_object(p) {
            dense -= 2.0 * (-d / 0.5).exp();
        }
        let next = p.closest_objects[1];
        if let Some(&obj_left) = p.objects_left_of_center.get(next) {
            if obj_left != p.is_left_of_center {
                dense += 0.1;
            }
        }
        Ok((gate(p) * dense).max(DENSE_FLOOR) + terminal_terms(input.status))
    }
}

/// Paper Table 2, head-to-bot column. Remembers which bots were ahead to count overtakes.
#[derive(Default)]
pub struct HeadToBot {
    /// For each bot: was it ahead of the car along the centreline at the last step?
    ahead: Vec<bool>,
}

/// Signed arc distance from the car at `car_s` to an object at `obj_s`: > 0 when ahead.
fn signed_arc(obj_s: f64, car_s: f64, len: f64) -> f64 {
    crate::track::wrap_arc(obj_s - car_s, len)
}

/// An overtake only counts when the bot is near the car: a bot half a lap away flips from
/// "ahead" to "behind" without anyone passing anyone.
const OVERTAKE_WINDOW: f64 = 1.0;

impl HeadToBot {
    fn positions(p: &RewardParams) -> impl Iterator<Item = f64> + '_ {
        p.objects_distance
            .iter()
            .map(move |&s| signed_arc(s, p.projection_distance, p.track_length))
    }
}

impl RewardFn for HeadToBot {
    fn name(&self) -> &'static str {
        "head_to_bot"
    }
    fn reset(&mut self, params: &RewardParams) {
        self.ahead.clear();
        self.ahead.extend(Self::positions(params).map(|d| d > 0.0));
    }
    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError> {
        let p = input.params;
        let mut dense = time_trial_terms(input);
        if let Some((_, d)) = nearest_object(p) {
            dense -= 3.0 * (-d / 0.4).exp();
        }
        let mut overtakes = 0.0;
        for (i, d) in Self::positions(p).enumerate() {
            if let Some(was_ahead) = self.ahead.get_mut(i) {
                let now_ahead = d > 0.0;
                if *was_ahead && !now_ahead && d.abs() < OVERTAKE_WINDOW {
                    overtakes += 1.0;
                }
                *was_ahead = now_ahead;
            }
        }
        Ok((gate(p) * dense).max(DENSE_FLOOR) + overtakes + terminal_terms(input.status))
    }
}

/// The AWS console's first example ("follow the center line"): 1.0 / 0.5 / 0.1 by distance
/// band (10 %, 25 %, 50 % of the width), 1e-3 beyond. Not clamped further, no terminal terms.
pub struct FollowCenterLine;

impl RewardFn for FollowCenterLine {
    fn name(&self) -> &'static str {
        "follow_center_line"
    }
    fn reward(&mut self, input: &RewardInput<'_>) -> Result<f64, RewardError> {
        let p = input.params;
        let d = p.distance_from_center;
        let w = p.track_width;
        Ok(if d <= 0.1 * w {
            1.0
        } else if d <= 0.25 * w {
            0.5
        } else if d <= 0.5 * w {
            0.1
        } else {
            1e-3
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> RewardParams {
        RewardParams {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            track_width: 1.0,
            track_length: 10.0,
            waypoints: Arc::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
            closest_waypoints: [0, 1],
            speed: 0.6,
            all_wheels_on_track: true,
            ..RewardParams::default()
        }
    }

    fn input(p: &RewardParams, status: EpisodeStatus) -> RewardInput<'_> {
        RewardInput {
            params: p,
            status,
            max_speed: 0.6,
        }
    }

    #[test]
    fn time_trial_terms_by_hand() {
        let mut f = TimeTrial;
        let p = base();
        // Centred, full speed, aligned: 0.4 + 0.4 + 0.2.
        assert!((f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap() - 1.0).abs() < 1e-12);
        // Half-way to the edge: c = 1 − 0.5² = 0.75; heading 90° off: h = 0.
        let q = RewardParams {
            distance_from_center: 0.25,
            heading: 90.0,
            ..base()
        };
        assert!((f.reward(&input(&q, EpisodeStatus::InProgress)).unwrap() - (0.3 + 0.4)).abs() < 1e-12);
        // Off the track: gated to the floor, plus the penalty when it ends the episode.
        let off = RewardParams {
            all_wheels_on_track: false,
            ..base()
        };
        assert!((f.reward(&input(&off, EpisodeStatus::InProgress)).unwrap() - DENSE_FLOOR).abs() < 1e-12);
        assert!((f.reward(&input(&off, EpisodeStatus::OffTrack)).unwrap() - (DENSE_FLOOR - 10.0)).abs() < 1e-12);
        assert!((f.reward(&input(&p, EpisodeStatus::LapComplete)).unwrap() - 2.0).abs() < 1e-12);
        // Facing backwards: h = −1, dense 0.6 stays positive.
        let back = RewardParams {
            heading: 180.0,
            ..base()
        };
        assert!((f.reward(&input(&back, EpisodeStatus::InProgress)).unwrap() - 0.6).abs() < 1e-12);
    }

    #[test]
    fn object_terms_by_hand() {
        let mut f = ObjectAvoidance;
        let mut p = base();
        p.objects_location = vec![[0.5, 0.0]];
        p.objects_left_of_center = vec![true];
        p.closest_objects = [0, 0];
        p.is_left_of_center = false; // opposite lane: +0.1
        let want = 1.0 - 2.0 * (-1.0f64).exp() + 0.1;
        assert!((f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap() - want).abs() < 1e-12);
        // Touching the object: the shaping is clamped at the floor, the crash adds −10.
        p.objects_location = vec![[0.0, 0.0]];
        p.is_left_of_center = true;
        assert!((f.reward(&input(&p, EpisodeStatus::Crashed)).unwrap() - (DENSE_FLOOR - 10.0)).abs() < 1e-12);
    }

    #[test]
    fn overtake_bonus_counts_behind_to_ahead() {
        let mut f = HeadToBot::default();
        let mut p = base();
        p.objects_location = vec![[5.0, 5.0]]; // far: proximity ≈ 0
        p.objects_distance = vec![3.0];
        p.projection_distance = 2.5; // bot ahead
        f.reset(&p);
        let r0 = f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap();
        p.projection_distance = 3.2; // car passed it
        let r1 = f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap();
        assert!((r1 - r0 - 1.0).abs() < 1e-6, "{r0} {r1}");
        // Staying ahead gives no further bonus.
        let r2 = f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap();
        assert!((r2 - r0).abs() < 1e-6);
        // Across the finish line: bot at 9.8, car at 0.1 → bot behind; car at 9.5 → ahead.
        assert!(signed_arc(9.8, 9.5, 10.0) > 0.0 && signed_arc(9.8, 0.1, 10.0) < 0.0);
        // A bot half a lap away changing sides is not an overtake.
        p.objects_distance = vec![8.3];
        p.projection_distance = 3.4; // 4.9 m ahead
        f.reset(&p);
        p.projection_distance = 3.2; // now 5.1 m ahead = 4.9 m behind
        let r3 = f.reward(&input(&p, EpisodeStatus::InProgress)).unwrap();
        assert!((r3 - r0).abs() < 1e-6);
    }

    #[test]
    fn names_resolve() {
        for n in REWARD_FUNCTIONS {
            assert_eq!(make_reward_fn(n).unwrap().name(), *n);
        }
        assert!(make_reward_fn("nope").is_none());
    }
}
