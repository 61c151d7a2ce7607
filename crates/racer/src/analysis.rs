//! A stage's training sim-traces (`STAGE/training-simtrace/<N>-iteration.csv`) read back and
//! summarised as the DeepRacer log-analysis notebooks (deepracer-utils' `simulation_agg`,
//! `plot_grid_world`) summarise them, so `racer report` can draw them and a web view can
//! serve them as JSON from one call ([`analyse`]) without Python.
//!
//! Figures follow the notebooks where they define one: an episode's `time` is its last
//! `tstamp` minus its first (the prepare row's), `steps` counts its rows (`max − min + 1`),
//! `progress` is its highest, and the speed of a step is the distance from the previous row
//! over the time since it (`delta_dist / delta_time`, 0 on the prepare row).
//!
//! One thing differs on purpose: racer trains with `alternate_driving_direction` on, and an
//! episode driven the other way reports `closest_waypoint` on the reversed track's list.
//! [`orient`] finds those episodes from where the car was and renumbers their waypoints on
//! the forward track ([`TracePoint::waypoint`]), so a bar of [`reward_per_waypoint`] is one
//! place on the track whichever way it was driven; `closest_waypoint` keeps the file's value.

use crate::simtrace::TRAINING_SIMTRACE;
use anyhow::{anyhow, bail, Context};
use racer_sim::track::{LoadOptions, Track};
use serde::Serialize;
use std::path::Path;

/// The `episode_status` of an episode's first row: the car held at the start, no action, no
/// reward. It is left out of the per-step figures (reward per waypoint, actions, colours).
pub const PREPARE: &str = "prepare";
/// Width of the steering bins of continuous actions (degrees), centred on multiples of it so
/// that DeepRacer's ±30° limits are the centres of the outer bins.
pub const STEER_BIN_DEG: f64 = 10.0;
/// Width of the throttle bins of continuous actions (m/s), centred on multiples of it.
pub const THROTTLE_BIN_MS: f64 = 0.5;

/// One row of a sim-trace, with the speed the notebooks derive from it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TracePoint {
    pub steps: u64,
    /// The model point (m).
    pub x: f64,
    pub y: f64,
    /// Heading (degrees).
    pub yaw: f64,
    /// Commanded steering (degrees).
    pub steer: f64,
    /// Commanded speed (m/s).
    pub throttle: f64,
    /// Discrete action index; −1 for a continuous action and on the prepare row.
    pub action: i64,
    pub reward: f64,
    pub done: bool,
    pub all_wheels_on_track: bool,
    /// Lap progress (%).
    pub progress: f64,
    /// As the file has it: on the track in the direction this episode drove.
    pub closest_waypoint: usize,
    /// `closest_waypoint` on the forward track (equal to it until [`orient`] renumbers an
    /// episode driven the other way).
    pub waypoint: usize,
    pub track_len: f64,
    /// Simulated seconds, running on across episodes.
    pub tstamp: f64,
    /// Measured speed (m/s): distance from the previous row over the time since it; 0 for an
    /// episode's first row.
    pub speed: f64,
    /// `episode_status`: prepare, in_progress, lap_complete, off_track, crashed, …
    pub status: String,
    pub pause_duration: f64,
}

/// One episode's rows, in file order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TraceEpisode {
    pub episode: u64,
    /// Driven against the track's direction (set by [`orient`]).
    pub reversed: bool,
    pub points: Vec<TracePoint>,
}

/// The notebooks' per-episode row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeStats {
    pub episode: u64,
    pub reversed: bool,
    /// The forward-track waypoint it started at (the notebooks' `start_at`).
    pub start_at: usize,
    /// Rows, the prepare row included (`max(steps) − min(steps) + 1`).
    pub steps: u64,
    /// Highest progress (%).
    pub progress: f64,
    /// Simulated seconds from the prepare row to the last row.
    pub time_s: f64,
    /// Metres driven (sum of the distances between consecutive rows).
    pub distance_m: f64,
    /// `distance_m / time_s` (`plot_grid_world`'s velocity); 0 for an episode with no time.
    pub mean_speed: f64,
    pub max_speed: f64,
    /// Mean commanded speed over the rows (the notebooks' mean of the `speed` column).
    pub mean_throttle: f64,
    /// Sum of the rewards.
    pub reward: f64,
    /// `time_s × 100 / progress`: the lap time at this pace; `None` without progress.
    pub time_if_complete: Option<f64>,
    /// How it ended: the last row's `episode_status` (`in_progress` for an episode the
    /// trainer cut when it replaced its envs at a checkpoint).
    pub status: String,
    /// Reached 100 % progress.
    pub complete: bool,
}

/// Reward of the steps whose closest waypoint ahead was one waypoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WaypointReward {
    /// On the forward track.
    pub waypoint: usize,
    /// Steps recorded there (prepare rows left out).
    pub steps: u64,
    /// Mean reward per step; `None` where no step was recorded.
    pub mean_reward: Option<f64>,
    pub total_reward: f64,
}

/// How often one action (or, for continuous actions, one steering × throttle bin) was taken.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActionCount {
    /// The discrete action's index; `None` for a bin of continuous actions.
    pub action: Option<i64>,
    /// Steering (degrees) `[low, high)`: a discrete action's commanded value twice, a bin's
    /// edges for continuous actions ([`STEER_BIN_DEG`] wide, centred on multiples of it).
    pub steer: [f64; 2],
    /// Commanded speed (m/s), as `steer` ([`THROTTLE_BIN_MS`] wide bins).
    pub throttle: [f64; 2],
    pub count: u64,
    /// `count` over all steps counted.
    pub share: f64,
}

/// The iteration at a glance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationSummary {
    pub episodes: usize,
    /// Rows, prepare rows included.
    pub rows: usize,
    pub completed: usize,
    pub mean_progress: f64,
    pub mean_reward: f64,
    /// Shortest `time_s` of a completed episode.
    pub fastest_lap_s: Option<f64>,
    /// Total distance over total time of all episodes (m/s).
    pub mean_speed: f64,
}

/// Everything a page or a report shows about one iteration's traces, as JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IterationAnalysis {
    /// The stage directory's name.
    pub stage: String,
    pub iteration: u64,
    /// The trace file, as read.
    pub file: String,
    /// `env.world_name` of the stage's config.toml (the track env 0 drives).
    pub track: String,
    /// Waypoints of the track, the closing duplicate included (the simapp's indices).
    pub waypoints: usize,
    pub summary: IterationSummary,
    pub episodes: Vec<EpisodeStats>,
    pub waypoint_rewards: Vec<WaypointReward>,
    pub actions: Vec<ActionCount>,
}

/// A track's lines for drawing it elsewhere (a browser): `[x, y]` in metres, each closed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackOutline {
    pub name: String,
    pub center: Vec<[f64; 2]>,
    pub inner: Vec<[f64; 2]>,
    pub outer: Vec<[f64; 2]>,
}

/// [`analyse`]'s result: the serialisable summary, the rows it was made from (oriented) and
/// the track they were driven on.
#[derive(Debug, Clone)]
pub struct Analysed {
    pub analysis: IterationAnalysis,
    pub episodes: Vec<TraceEpisode>,
    pub track: Track,
}

fn trace_dir(stage_dir: &Path) -> std::path::PathBuf {
    stage_dir.join(TRAINING_SIMTRACE)
}

/// The trace file of `iteration`.
pub fn trace_file(stage_dir: &Path, iteration: u64) -> std::path::PathBuf {
    trace_dir(stage_dir).join(format!("{iteration}-iteration.csv"))
}

/// The iterations that have a trace file, in numeric order (a stage without
/// `training-simtrace/` has none).
pub fn trace_iterations(stage_dir: &Path) -> anyhow::Result<Vec<u64>> {
    let dir = trace_dir(stage_dir);
    if !dir.is_dir() {
        return Ok(vec![]);
    }
    let mut found = Vec::new();
    for entry in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry.with_context(|| format!("reading {}", dir.display()))?;
        let name = entry.file_name();
        let iteration = name
            .to_str()
            .and_then(|n| n.strip_suffix("-iteration.csv"))
            .and_then(|n| n.parse::<u64>().ok());
        if let Some(i) = iteration.filter(|_| entry.path().is_file()) {
            found.push(i);
        }
    }
    found.sort_unstable();
    Ok(found)
}

/// Reads one iteration's file into episodes ([`parse_trace`]).
pub fn read_iteration(stage_dir: &Path, iteration: u64) -> anyhow::Result<Vec<TraceEpisode>> {
    let path = trace_file(stage_dir, iteration);
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    parse_trace(&bytes, &path.display().to_string())
}

/// The highest `closest_waypoint` accepted: tracks have hundreds, and [`reward_per_waypoint`]
/// holds an entry for every index up to the highest it sees.
const MAX_WAYPOINT: usize = 100_000;

/// The columns a trace must have; `pause_duration` may be missing (older simapps).
const COLUMNS: [&str; 17] = [
    "episode",
    "steps",
    "X",
    "Y",
    "yaw",
    "steer",
    "throttle",
    "action",
    "reward",
    "done",
    "all_wheels_on_track",
    "progress",
    "closest_waypoint",
    "track_len",
    "tstamp",
    "episode_status",
    "pause_duration",
];

/// Parses sim-trace CSV text (`file` names it in errors) into episodes: consecutive rows of
/// one episode number, a `prepare` row opening a new one. Columns are found by their header
/// names. Any field that is not what its column holds is an error naming the file, line,
/// column and value.
pub fn parse_trace(bytes: &[u8], file: &str) -> anyhow::Result<Vec<TraceEpisode>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let header = reader
        .headers()
        .map_err(|e| anyhow!("{file}: reading the header: {e}"))?
        .clone();
    if header.is_empty() || header.iter().all(str::is_empty) {
        bail!(
            "{file}: empty file: expected the sim-trace header `{}`",
            COLUMNS.join(",")
        );
    }
    let mut index = [usize::MAX; COLUMNS.len()];
    for (k, name) in COLUMNS.iter().enumerate() {
        match header.iter().position(|h| h == *name) {
            Some(i) => index[k] = i,
            None if *name == "pause_duration" => {}
            None => bail!(
                "{file}: line 1: the header has no `{name}` column (expected the sim-trace columns `{}`)",
                COLUMNS.join(",")
            ),
        }
    }
    let mut episodes: Vec<TraceEpisode> = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| anyhow!("{file}: {e}"))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != header.len() {
            bail!(
                "{file}: line {line}: {} fields, expected {} as in the header",
                record.len(),
                header.len()
            );
        }
        let field = |k: usize| -> Field<'_> {
            let i = index[k];
            Field {
                text: record.get(i).unwrap_or(""),
                file,
                line,
                column: i + 1,
                name: COLUMNS[k],
            }
        };
        let episode = field(0).unsigned()?;
        let closest_waypoint = usize::try_from(field(12).unsigned()?)
            .ok()
            .filter(|&w| w <= MAX_WAYPOINT)
            .ok_or_else(|| field(12).error(&format!("a waypoint index up to {MAX_WAYPOINT}")))?;
        let point = TracePoint {
            steps: field(1).unsigned()?,
            x: field(2).number()?,
            y: field(3).number()?,
            yaw: field(4).number()?,
            steer: field(5).number()?,
            throttle: field(6).number()?,
            action: field(7).integer()?,
            reward: field(8).number()?,
            done: field(9).boolean()?,
            all_wheels_on_track: field(10).boolean()?,
            progress: field(11).number()?,
            closest_waypoint,
            waypoint: closest_waypoint,
            track_len: field(13).number()?,
            tstamp: field(14).number()?,
            speed: 0.0,
            status: field(15).text.to_string(),
            pause_duration: if index[16] == usize::MAX {
                0.0
            } else {
                field(16).number()?
            },
        };
        let opens = point.status == PREPARE;
        match episodes.last_mut() {
            Some(e) if e.episode == episode && !opens => e.points.push(point),
            _ => episodes.push(TraceEpisode {
                episode,
                reversed: false,
                points: vec![point],
            }),
        }
    }
    for e in &mut episodes {
        set_speeds(&mut e.points);
    }
    Ok(episodes)
}

/// One field of a record, for parsing with an error that says where it is.
struct Field<'a> {
    text: &'a str,
    file: &'a str,
    line: u64,
    column: usize,
    name: &'a str,
}

impl Field<'_> {
    fn error(&self, expected: &str) -> anyhow::Error {
        anyhow!(
            "{}: line {} column {} (`{}`): expected {expected}, found {:?}",
            self.file,
            self.line,
            self.column,
            self.name,
            self.text
        )
    }

    fn number(&self) -> anyhow::Result<f64> {
        self.text
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.error("a finite number"))
    }

    /// An integer, also written as a float with no fraction (`12.0`, as some tools write).
    fn integer(&self) -> anyhow::Result<i64> {
        if let Ok(v) = self.text.parse::<i64>() {
            return Ok(v);
        }
        self.text
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && v.fract() == 0.0 && v.abs() < 9e15)
            .map(|v| v as i64)
            .ok_or_else(|| self.error("an integer"))
    }

    fn unsigned(&self) -> anyhow::Result<u64> {
        self.integer()
            .ok()
            .and_then(|v| u64::try_from(v).ok())
            .ok_or_else(|| self.error("a non-negative integer"))
    }

    fn boolean(&self) -> anyhow::Result<bool> {
        match self.text {
            "True" | "true" | "TRUE" | "1" => Ok(true),
            "False" | "false" | "FALSE" | "0" => Ok(false),
            _ => Err(self.error("True or False")),
        }
    }
}

fn set_speeds(points: &mut [TracePoint]) {
    for i in 0..points.len() {
        points[i].speed = if i == 0 {
            0.0
        } else {
            let (a, b) = (&points[i - 1], &points[i]);
            let dt = b.tstamp - a.tstamp;
            if dt > 0.0 {
                (b.x - a.x).hypot(b.y - a.y) / dt
            } else {
                0.0
            }
        };
    }
}

/// Marks the episodes driven against `track`'s direction and renumbers their
/// [`TracePoint::waypoint`] on it: the reversed track lists the same waypoints backwards, so
/// index `j` there is `n − 1 − j` here. An episode counts as reversed when its rows lie
/// nearer the waypoints of the backward reading of their indices than of the forward one.
pub fn orient(episodes: &mut [TraceEpisode], track: &Track) {
    let wps = track.waypoints();
    let n = wps.len();
    let dist = |i: usize, p: &TracePoint| wps.get(i).map_or(f64::INFINITY, |w| (w[0] - p.x).hypot(w[1] - p.y));
    for e in episodes {
        let (mut forward, mut backward) = (0.0, 0.0);
        for p in &e.points {
            if p.closest_waypoint < n {
                forward += dist(p.closest_waypoint, p);
                backward += dist(n - 1 - p.closest_waypoint, p);
            }
        }
        e.reversed = backward < forward;
        for p in &mut e.points {
            p.waypoint = if e.reversed && p.closest_waypoint < n {
                n - 1 - p.closest_waypoint
            } else {
                p.closest_waypoint
            };
        }
    }
}

/// The notebooks' per-episode figures of one episode.
pub fn episode_stats(e: &TraceEpisode) -> EpisodeStats {
    let pts = &e.points;
    let (first, last) = match (pts.first(), pts.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => {
            return EpisodeStats {
                episode: e.episode,
                reversed: e.reversed,
                start_at: 0,
                steps: 0,
                progress: 0.0,
                time_s: 0.0,
                distance_m: 0.0,
                mean_speed: 0.0,
                max_speed: 0.0,
                mean_throttle: 0.0,
                reward: 0.0,
                time_if_complete: None,
                status: String::new(),
                complete: false,
            }
        }
    };
    let min_steps = pts.iter().map(|p| p.steps).min().unwrap_or(0);
    let max_steps = pts.iter().map(|p| p.steps).max().unwrap_or(0);
    let progress = pts.iter().map(|p| p.progress).fold(f64::NEG_INFINITY, f64::max);
    let time_s = last.tstamp - first.tstamp;
    let distance_m: f64 = pts.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
    EpisodeStats {
        episode: e.episode,
        reversed: e.reversed,
        start_at: first.waypoint,
        steps: max_steps - min_steps + 1,
        progress,
        time_s,
        distance_m,
        mean_speed: if time_s > 0.0 { distance_m / time_s } else { 0.0 },
        max_speed: pts.iter().map(|p| p.speed).fold(0.0, f64::max),
        mean_throttle: pts.iter().map(|p| p.throttle).sum::<f64>() / pts.len() as f64,
        reward: pts.iter().map(|p| p.reward).sum(),
        time_if_complete: (progress > 0.0).then(|| time_s * 100.0 / progress),
        status: last.status.clone(),
        complete: progress >= 100.0 || last.status == "lap_complete",
    }
}

/// The rows that are steps (an action taken, a reward given): all but the prepare rows.
fn step_points(episodes: &[TraceEpisode]) -> impl Iterator<Item = &TracePoint> {
    episodes
        .iter()
        .flat_map(|e| e.points.iter())
        .filter(|p| p.status != PREPARE)
}

/// Mean and count of the reward of the steps at each forward-track waypoint `0..waypoints`
/// (more if a row names a higher index, so that no step is dropped).
pub fn reward_per_waypoint(episodes: &[TraceEpisode], waypoints: usize) -> Vec<WaypointReward> {
    let n = step_points(episodes)
        .map(|p| p.waypoint + 1)
        .max()
        .unwrap_or(0)
        .max(waypoints);
    let mut out: Vec<WaypointReward> = (0..n)
        .map(|waypoint| WaypointReward {
            waypoint,
            steps: 0,
            mean_reward: None,
            total_reward: 0.0,
        })
        .collect();
    for p in step_points(episodes) {
        let w = &mut out[p.waypoint];
        w.steps += 1;
        w.total_reward += p.reward;
    }
    for w in &mut out {
        w.mean_reward = (w.steps > 0).then(|| w.total_reward / w.steps as f64);
    }
    out
}

/// How often each action was taken (prepare rows left out): per discrete index, with the
/// steering and speed it commanded; steps with a continuous action (`action` −1) are counted
/// in steering × throttle bins ([`STEER_BIN_DEG`] × [`THROTTLE_BIN_MS`], centred on multiples
/// of the widths). Discrete actions come first by index, then bins by steering and throttle.
pub fn action_histogram(episodes: &[TraceEpisode]) -> Vec<ActionCount> {
    use std::collections::BTreeMap;
    // Per index: steering sum, throttle sum, count. Per bin (its centre in widths): count.
    let mut discrete: BTreeMap<i64, (f64, f64, u64)> = BTreeMap::new();
    let mut bins: BTreeMap<(i64, i64), u64> = BTreeMap::new();
    let mut total = 0u64;
    for p in step_points(episodes) {
        total += 1;
        if p.action >= 0 {
            let d = discrete.entry(p.action).or_insert((0.0, 0.0, 0));
            d.0 += p.steer;
            d.1 += p.throttle;
            d.2 += 1;
        } else {
            let key = (
                (p.steer / STEER_BIN_DEG).round() as i64,
                (p.throttle / THROTTLE_BIN_MS).round() as i64,
            );
            *bins.entry(key).or_insert(0) += 1;
        }
    }
    let share = |c: u64| if total > 0 { c as f64 / total as f64 } else { 0.0 };
    let mut out: Vec<ActionCount> = discrete
        .into_iter()
        .map(|(action, (s, t, c))| {
            let (s, t) = (s / c as f64, t / c as f64);
            ActionCount {
                action: Some(action),
                steer: [s, s],
                throttle: [t, t],
                count: c,
                share: share(c),
            }
        })
        .collect();
    out.extend(bins.into_iter().map(|((s, t), c)| {
        let (s, t) = (s as f64 * STEER_BIN_DEG, t as f64 * THROTTLE_BIN_MS);
        ActionCount {
            action: None,
            steer: [s - STEER_BIN_DEG / 2.0, s + STEER_BIN_DEG / 2.0],
            throttle: [t - THROTTLE_BIN_MS / 2.0, t + THROTTLE_BIN_MS / 2.0],
            count: c,
            share: share(c),
        }
    }));
    out
}

/// The iteration at a glance, from its episodes' stats.
pub fn summarise(episodes: &[TraceEpisode], stats: &[EpisodeStats]) -> IterationSummary {
    let n = stats.len();
    let mean = |f: fn(&EpisodeStats) -> f64| {
        if n == 0 {
            0.0
        } else {
            stats.iter().map(f).sum::<f64>() / n as f64
        }
    };
    let time: f64 = stats.iter().map(|s| s.time_s).sum();
    let dist: f64 = stats.iter().map(|s| s.distance_m).sum();
    IterationSummary {
        episodes: n,
        rows: episodes.iter().map(|e| e.points.len()).sum(),
        completed: stats.iter().filter(|s| s.complete).count(),
        mean_progress: mean(|s| s.progress),
        mean_reward: mean(|s| s.reward),
        fastest_lap_s: stats.iter().filter(|s| s.complete).map(|s| s.time_s).reduce(f64::min),
        mean_speed: if time > 0.0 { dist / time } else { 0.0 },
    }
}

/// The track env 0 of a stage drove: `env.world_name` of its config.toml (read as
/// `racer eval` reads a stage's env), loaded with the stage's waypoint options.
pub fn stage_track(stage_dir: &Path) -> anyhow::Result<Track> {
    let config = stage_dir.join("config.toml");
    if !config.is_file() {
        bail!(
            "{}: not found; the stage's track is named there (env.world_name)",
            config.display()
        );
    }
    // With the config named, agent_env_config reads it and ignores the checkpoint path.
    let env = crate::evaluation::agent_env_config(&config, Some(&config))?;
    let opts = LoadOptions {
        sanitize_waypoints: env.sanitize_waypoints,
    };
    Track::resolve(&env.world_name, opts).with_context(|| {
        format!(
            "{}: loading the track env.world_name = {:?}",
            config.display(),
            env.world_name
        )
    })
}

/// The lines of `track` for drawing it elsewhere.
pub fn track_outline(track: &Track) -> TrackOutline {
    let xy = |pts: &[racer_sim::geometry::Vec2]| pts.iter().map(|p| [p.x, p.y]).collect();
    TrackOutline {
        name: track.name().to_string(),
        center: xy(track.center().points()),
        inner: xy(track.inner_border().points()),
        outer: xy(track.outer_border().points()),
    }
}

/// Everything about one iteration of a stage: its file read and oriented on the stage's
/// track, per-episode stats, reward per waypoint and the action histogram. Errors name the
/// file (a missing iteration lists those that exist).
pub fn analyse(stage_dir: &Path, iteration: u64) -> anyhow::Result<Analysed> {
    require_trace(stage_dir, iteration)?;
    let track = stage_track(stage_dir)?;
    analyse_on(stage_dir, iteration, track)
}

/// The trace file of `iteration`, or an error listing the iterations that have one.
fn require_trace(stage_dir: &Path, iteration: u64) -> anyhow::Result<std::path::PathBuf> {
    let file = trace_file(stage_dir, iteration);
    if !file.is_file() {
        let have = trace_iterations(stage_dir)?;
        let list = match (have.first(), have.last()) {
            (None, _) | (_, None) => "none".to_string(),
            (Some(a), Some(b)) if have.len() as u64 == b - a + 1 => format!("{a}–{b}"),
            _ => have.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        };
        bail!("{}: not found (iterations with a trace: {list})", file.display());
    }
    Ok(file)
}

/// [`analyse`] on a track already loaded (a caller that reports a stage whose track does not
/// load differently from a broken trace).
pub fn analyse_on(stage_dir: &Path, iteration: u64, track: Track) -> anyhow::Result<Analysed> {
    let file = require_trace(stage_dir, iteration)?;
    let mut episodes = read_iteration(stage_dir, iteration)?;
    orient(&mut episodes, &track);
    let stats: Vec<EpisodeStats> = episodes.iter().map(episode_stats).collect();
    let waypoints = track.waypoints().len();
    let analysis = IterationAnalysis {
        stage: stage_dir
            .file_name()
            .map_or_else(|| stage_dir.display().to_string(), |n| n.to_string_lossy().to_string()),
        iteration,
        file: file.display().to_string(),
        track: track.name().to_string(),
        waypoints,
        summary: summarise(&episodes, &stats),
        waypoint_rewards: reward_per_waypoint(&episodes, waypoints),
        actions: action_histogram(&episodes),
        episodes: stats,
    };
    Ok(Analysed {
        analysis,
        episodes,
        track,
    })
}

/// The last iteration of a stage whose file holds at least one episode (an iteration can
/// end none when its episodes outlast it); `None` when no file has one.
pub fn last_iteration_with_episodes(stage_dir: &Path) -> anyhow::Result<Option<u64>> {
    for iteration in trace_iterations(stage_dir)?.into_iter().rev() {
        if !read_iteration(stage_dir, iteration)?.is_empty() {
            return Ok(Some(iteration));
        }
    }
    Ok(None)
}

/// [`analyse`] of [`last_iteration_with_episodes`].
pub fn analyse_latest(stage_dir: &Path) -> anyhow::Result<Option<Analysed>> {
    last_iteration_with_episodes(stage_dir)?
        .map(|i| analyse(stage_dir, i))
        .transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = racer_sim::trace::SIM_TRACE_HEADER;

    /// Two episodes of a discrete-action agent: 10 goes off track, 11 completes its lap.
    fn discrete_csv() -> String {
        format!(
            "{HEADER}\n\
             10,1,0.0,0.0,0.0,0.0,0.00,-1,0.0000,False,True,0.0,0,10.00,5.000,prepare,0.0\n\
             10,2,0.3,0.4,0.0,-15.0,0.60,1,1.0000,False,True,5.0,1,10.00,5.100,in_progress,0.0\n\
             10,3,0.3,1.0,0.0,0.0,0.60,2,0.5000,False,True,10.0,1,10.00,5.300,in_progress,0.0\n\
             10,4,0.3,1.0,0.0,15.0,1.20,3,0.0000,True,False,10.0,2,10.00,5.400,off_track,0.0\n\
             11,1,1.0,1.0,90.0,0.0,0.00,-1,0.0000,False,True,50.0,5,10.00,5.400,prepare,0.0\n\
             11,2,4.0,5.0,90.0,0.0,0.60,2,2.0000,False,True,80.0,5,10.00,6.400,in_progress,0.0\n\
             11,3,4.0,8.0,90.0,0.0,0.60,2,4.0000,True,True,100.0,6,10.00,7.400,lap_complete,0.0\n"
        )
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn episodes_and_speeds_as_the_notebooks_compute_them() {
        let eps = parse_trace(discrete_csv().as_bytes(), "t.csv").unwrap();
        assert_eq!(eps.len(), 2);
        assert_eq!((eps[0].episode, eps[0].points.len()), (10, 4));
        assert_eq!((eps[1].episode, eps[1].points.len()), (11, 3));
        // Episode 10: 0.5 m in 0.1 s, 0.6 m in 0.2 s, standing still.
        let speeds: Vec<f64> = eps[0].points.iter().map(|p| p.speed).collect();
        assert!(
            close(speeds[0], 0.0) && close(speeds[1], 5.0) && close(speeds[2], 3.0) && close(speeds[3], 0.0),
            "{speeds:?}"
        );
        // Episode 11's first speed is 0 although the car moved since episode 10's last row.
        assert_eq!(eps[1].points[0].speed, 0.0);
        assert!(close(eps[1].points[1].speed, 5.0) && close(eps[1].points[2].speed, 3.0));
        let p = &eps[0].points[3];
        assert!(p.done && !p.all_wheels_on_track && p.status == "off_track" && p.action == 3);
        assert_eq!((p.closest_waypoint, p.waypoint), (2, 2));
    }

    #[test]
    fn per_episode_stats() {
        let eps = parse_trace(discrete_csv().as_bytes(), "t.csv").unwrap();
        let a = episode_stats(&eps[0]);
        assert_eq!((a.episode, a.start_at, a.steps), (10, 0, 4));
        assert!(close(a.progress, 10.0) && close(a.time_s, 0.4) && close(a.distance_m, 1.1));
        assert!(close(a.mean_speed, 2.75) && close(a.max_speed, 5.0));
        // (0 + 0.6 + 0.6 + 1.2) / 4 rows.
        assert!(close(a.mean_throttle, 0.6) && close(a.reward, 1.5));
        assert!(close(a.time_if_complete.unwrap(), 4.0));
        assert_eq!((a.status.as_str(), a.complete), ("off_track", false));
        let b = episode_stats(&eps[1]);
        assert_eq!((b.start_at, b.steps), (5, 3));
        assert!(close(b.time_s, 2.0) && close(b.distance_m, 8.0) && close(b.mean_speed, 4.0));
        assert!(close(b.reward, 6.0) && close(b.mean_throttle, 0.4));
        assert_eq!((b.status.as_str(), b.complete), ("lap_complete", true));
        let stats = [a, b];
        let s = summarise(&eps, &stats);
        assert_eq!((s.episodes, s.rows, s.completed), (2, 7, 1));
        assert!(close(s.mean_progress, 55.0) && close(s.mean_reward, 3.75));
        assert_eq!(s.fastest_lap_s, Some(2.0));
        // 9.1 m in 2.4 s.
        assert!(close(s.mean_speed, 9.1 / 2.4));
    }

    #[test]
    fn reward_per_waypoint_leaves_out_prepare_rows() {
        let eps = parse_trace(discrete_csv().as_bytes(), "t.csv").unwrap();
        let w = reward_per_waypoint(&eps, 8);
        assert_eq!(w.len(), 8);
        let at = |i: usize| (w[i].steps, w[i].mean_reward);
        assert_eq!(at(0), (0, None), "the prepare row at waypoint 0 is no step");
        assert_eq!(at(1), (2, Some(0.75)));
        assert_eq!(at(2), (1, Some(0.0)));
        assert_eq!(at(5), (1, Some(2.0)));
        assert_eq!(at(6), (1, Some(4.0)));
        assert_eq!(at(7), (0, None));
        // A row past the given count widens the list instead of being dropped.
        assert_eq!(reward_per_waypoint(&eps, 3).len(), 7);
    }

    #[test]
    fn discrete_action_histogram() {
        let eps = parse_trace(discrete_csv().as_bytes(), "t.csv").unwrap();
        let h = action_histogram(&eps);
        let rows: Vec<(Option<i64>, f64, f64, u64)> = h
            .iter()
            .map(|a| (a.action, a.steer[0], a.throttle[0], a.count))
            .collect();
        assert_eq!(
            rows,
            [
                (Some(1), -15.0, 0.6, 1),
                (Some(2), 0.0, 0.6, 3),
                (Some(3), 15.0, 1.2, 1)
            ]
        );
        assert!(close(h[0].share, 0.2) && close(h[1].share, 0.6));
    }

    #[test]
    fn continuous_actions_are_binned() {
        let row = |steps: u64, steer: f64, throttle: f64, status: &str| {
            format!(
                "3,{steps},0,0,0,{steer},{throttle},-1,1,False,True,1,1,10,{}.0,{status},0\n",
                steps
            )
        };
        let text = format!(
            "{HEADER}\n{}{}{}{}{}",
            row(1, 0.0, 0.0, "prepare"),
            row(2, -28.0, 1.1, "in_progress"),
            row(3, -4.0, 1.1, "in_progress"),
            row(4, 4.0, 0.9, "in_progress"),
            row(5, 26.0, 2.2, "off_track"),
        );
        let eps = parse_trace(text.as_bytes(), "c.csv").unwrap();
        let h = action_histogram(&eps);
        type Bin = (Option<i64>, [f64; 2], [f64; 2], u64);
        let rows: Vec<Bin> = h.iter().map(|a| (a.action, a.steer, a.throttle, a.count)).collect();
        assert_eq!(
            rows,
            [
                (None, [-35.0, -25.0], [0.75, 1.25], 1),
                (None, [-5.0, 5.0], [0.75, 1.25], 2),
                (None, [25.0, 35.0], [1.75, 2.25], 1),
            ]
        );
        assert!(close(h[1].share, 0.5));
        // −4° is in the bin around 0, which has no sign.
        assert_eq!(format!("{}", 0.5 * (h[1].steer[0] + h[1].steer[1])), "0");
    }

    #[test]
    fn malformed_files_are_errors_naming_file_line_and_column() {
        let good = discrete_csv();
        let err = |text: &str| format!("{:#}", parse_trace(text.as_bytes(), "bad/3-iteration.csv").unwrap_err());
        // Line 3 (the second data row), column 3 is X.
        let bad_x = good.replacen("10,2,0.3,", "10,2,abc,", 1);
        let e = err(&bad_x);
        assert!(
            e.contains("bad/3-iteration.csv")
                && e.contains("line 3")
                && e.contains("column 3")
                && e.contains("`X`")
                && e.contains("\"abc\""),
            "{e}"
        );
        let e = err(&good.replacen(",True,0.0,0,", ",yes,0.0,0,", 1));
        assert!(e.contains("line 2") && e.contains("all_wheels_on_track"), "{e}");
        let e = err(&good.replacen("10,3,0.3,1.0,", "10,3,0.3,", 1));
        assert!(e.contains("line 4") && e.contains("16 fields"), "{e}");
        let e = err(&good.replacen("5.300", "NaN", 1));
        assert!(
            e.contains("line 4") && e.contains("tstamp") && e.contains("finite"),
            "{e}"
        );
        let e = err(&good.replacen("10,2,", "-10,2,", 1));
        assert!(e.contains("line 3") && e.contains("`episode`"), "{e}");
        let e = err(&good.replacen(",0,10.00,5.000,", ",99999999999,10.00,5.000,", 1));
        assert!(e.contains("line 2") && e.contains("closest_waypoint"), "{e}");
        let e = err("episode,steps,X\n1,2,3\n");
        assert!(e.contains("line 1") && e.contains("`Y`"), "{e}");
        let e = err("");
        assert!(e.contains("empty file"), "{e}");
        // A header alone is an iteration that ended no episode; no pause_duration is accepted.
        assert!(parse_trace(format!("{HEADER}\n").as_bytes(), "h.csv")
            .unwrap()
            .is_empty());
        let old = good.replace(",pause_duration", "").replace(",0.0\n", "\n");
        assert_eq!(parse_trace(old.as_bytes(), "old.csv").unwrap().len(), 2);
    }

    fn tmp_stage(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("racer-analysis-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join(TRAINING_SIMTRACE)).unwrap();
        d
    }

    #[test]
    fn iterations_are_listed_in_numeric_order() {
        let d = tmp_stage("list");
        for n in [
            "10-iteration.csv",
            "2-iteration.csv",
            "0-iteration.csv",
            "x-iteration.csv",
            "notes.txt",
        ] {
            std::fs::write(d.join(TRAINING_SIMTRACE).join(n), "").unwrap();
        }
        std::fs::create_dir_all(d.join(TRAINING_SIMTRACE).join("7-iteration.csv")).unwrap();
        assert_eq!(trace_iterations(&d).unwrap(), [0, 2, 10]);
        assert!(trace_iterations(&d.join("nowhere")).unwrap().is_empty());
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn episodes_driven_backwards_are_renumbered_on_the_forward_track() {
        let track = Track::builtin("reInvent2019_wide", LoadOptions::default()).unwrap();
        let wps = track.waypoints().clone();
        let n = wps.len();
        let point = |idx: usize, at: usize| {
            let mut p = parse_trace(discrete_csv().as_bytes(), "t.csv").unwrap()[0].points[1].clone();
            p.x = wps[at][0];
            p.y = wps[at][1];
            p.closest_waypoint = idx;
            p.waypoint = idx;
            p
        };
        // Forward: at waypoint i, index i. Backward: at forward waypoint i, index n − 1 − i.
        let mut eps = vec![
            TraceEpisode {
                episode: 1,
                reversed: false,
                points: (3..6).map(|i| point(i, i)).collect(),
            },
            TraceEpisode {
                episode: 2,
                reversed: false,
                points: (3..6).map(|i| point(n - 1 - i, i)).collect(),
            },
        ];
        orient(&mut eps, &track);
        assert!(!eps[0].reversed && eps[1].reversed);
        let forward = |e: &TraceEpisode| e.points.iter().map(|p| p.waypoint).collect::<Vec<_>>();
        assert_eq!(forward(&eps[0]), [3, 4, 5]);
        assert_eq!(forward(&eps[1]), [3, 4, 5]);
        assert_eq!(eps[1].points[0].closest_waypoint, n - 4, "the file's index is kept");
    }

    #[test]
    fn analyse_reads_the_stage_config_and_names_missing_iterations() {
        let d = tmp_stage("analyse");
        std::fs::write(
            d.join("config.toml"),
            "name = \"t\"\niterations = 2\n[env]\nworld_name = \"reInvent2019_wide\"\n",
        )
        .unwrap();
        std::fs::write(trace_file(&d, 0), discrete_csv()).unwrap();
        std::fs::write(trace_file(&d, 1), format!("{HEADER}\n")).unwrap();
        let a = analyse(&d, 0).unwrap();
        assert_eq!(a.analysis.track, "reInvent2019_wide");
        assert_eq!(a.analysis.waypoints, a.track.waypoints().len());
        assert_eq!(a.analysis.episodes.len(), 2);
        assert_eq!(a.analysis.waypoint_rewards.len(), a.analysis.waypoints);
        let json = serde_json::to_value(&a.analysis).unwrap();
        assert_eq!(json["episodes"][1]["status"], "lap_complete");
        assert_eq!(json["summary"]["completed"], 1);
        // The latest iteration with an episode is 0: iteration 1 ended none.
        assert_eq!(analyse_latest(&d).unwrap().unwrap().analysis.iteration, 0);
        let e = format!("{:#}", analyse(&d, 5).unwrap_err());
        assert!(e.contains("5-iteration.csv") && e.contains("0–1"), "{e}");
        std::fs::remove_file(d.join("config.toml")).unwrap();
        let e = format!("{:#}", analyse(&d, 0).unwrap_err());
        assert!(e.contains("config.toml"), "{e}");
        let outline = track_outline(&a.track);
        assert_eq!(outline.center.first(), outline.center.last());
        let _ = std::fs::remove_dir_all(d);
    }
}
