//! Live frames of a training stage for `racer view`: what one training env shows, written
//! while someone watches.
//!
//! The trainer taps env 0 of its training envs ([`racer_sim::VecEnv::tap_env`]), the car
//! the sim-trace also follows: the frames are the steps the learner is taking, with no
//! second simulator. Nothing is written unless a view is watching: the view server touches
//! `STAGE/live/watching` while a page asks for frames, and the tap looks at that file's age
//! at most twice a second (one `stat`). While it is fresh, the tap writes
//! `STAGE/live/frame.json` atomically (a temporary file, then a rename) at most
//! [`FRAMES_PER_SECOND`] times a second: the car's pose and footprint, its trail this
//! episode, the boxes and bots, the observation's camera images (base64 bytes) and LiDAR
//! ranges. A write that fails is tried again 10 s later, and only the first error is
//! printed: the view must never stop or slow a run.

use base64::Engine;
use racer_sim::geometry::Vec2;
use racer_sim::RacerEnv;
use racer_sim::{EnvObs, EnvTap};
use racer_sim::{ObsDtype, ObsPart};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// The most frames a second the tap writes.
pub const FRAMES_PER_SECOND: u32 = 5;
/// A view counts as watching for this long after it last touched the heartbeat file.
pub const WATCH_TIMEOUT: Duration = Duration::from_secs(5);
/// The folder of a stage that holds the live files.
pub const LIVE_DIR: &str = "live";
/// The heartbeat file the view touches (in [`LIVE_DIR`]).
pub const WATCHING_FILE: &str = "watching";
/// The frame file the tap writes (in [`LIVE_DIR`]).
pub const FRAME_FILE: &str = "frame.json";
/// A frame's trail keeps at most this many points (evenly thinned, the newest kept).
const TRAIL_POINTS: usize = 600;

/// One observation part as the page draws it: camera bytes (`[channels, height, width]`)
/// or float readings.
#[derive(Debug, Serialize)]
pub struct SensorView {
    pub name: String,
    pub shape: Vec<usize>,
    /// Camera pixels, base64 of the u8 row (channel-major, as the observation holds them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bytes_b64: Option<String>,
    /// Float readings (LiDAR ranges in metres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<f32>>,
    /// The angle of each LiDAR beam in the car frame (degrees, 0 ahead, positive left).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angles_deg: Option<Vec<f64>>,
    pub low: f32,
    pub high: f32,
}

/// An object on the track (a box or a bot car): its footprint's corners.
#[derive(Debug, Serialize)]
pub struct ObjectView {
    pub kind: &'static str,
    pub corners: [[f64; 2]; 4],
}

/// What `STAGE/live/frame.json` holds.
#[derive(Debug, Serialize)]
pub struct LiveFrame {
    /// Wall-clock time of the frame (ms since the Unix epoch): the page tells a stale frame.
    pub written_unix_ms: u128,
    /// Frames written by this tap so far (the page tells a new frame from the last).
    pub frame: u64,
    pub track: String,
    pub reversed: bool,
    /// Episodes this env started since the tap was made (the first is 1).
    pub episode: u64,
    pub steps: u64,
    pub sim_time: f64,
    pub x: f64,
    pub y: f64,
    pub heading_deg: f64,
    pub speed: f64,
    pub steering_deg: f64,
    pub progress: f64,
    pub reward: f64,
    pub episode_reward: f64,
    pub status: &'static str,
    pub all_wheels_on_track: bool,
    /// The car's footprint corners (front-left, rear-left, rear-right, front-right).
    pub car: [[f64; 2]; 4],
    pub trail: Vec<[f64; 2]>,
    pub objects: Vec<ObjectView>,
    pub sensors: Vec<SensorView>,
}

/// The env tap that writes a stage's live frames (see the module docs).
pub struct LiveTap {
    dir: PathBuf,
    parts: Vec<ObsPart>,
    lidar_angles_deg: Vec<f64>,
    trail: Vec<[f64; 2]>,
    episode: u64,
    episode_reward: f64,
    frames: u64,
    watching: bool,
    next_check: Instant,
    next_frame: Instant,
    period: Duration,
    /// A frame write failed: none is tried before this time.
    retry_at: Option<Instant>,
    warned: bool,
}

impl LiveTap {
    /// A tap writing into `stage_dir/live/`. `lidar_angles_deg`: the LiDAR's beam angles
    /// (empty without a LiDAR).
    pub fn new(stage_dir: &Path, parts: Vec<ObsPart>, lidar_angles_deg: Vec<f64>) -> Self {
        let now = Instant::now();
        LiveTap {
            dir: stage_dir.join(LIVE_DIR),
            parts,
            lidar_angles_deg,
            trail: Vec::new(),
            episode: 0,
            episode_reward: 0.0,
            frames: 0,
            watching: false,
            next_check: now,
            next_frame: now,
            period: Duration::from_secs(1) / FRAMES_PER_SECOND,
            retry_at: None,
            warned: false,
        }
    }

    /// Whether a view touched the heartbeat file within [`WATCH_TIMEOUT`].
    fn someone_watches(&self) -> bool {
        std::fs::metadata(self.dir.join(WATCHING_FILE))
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| SystemTime::now().duration_since(t).ok())
            .is_some_and(|age| age < WATCH_TIMEOUT)
    }

    fn frame(&self, env: &RacerEnv, obs: EnvObs<'_>) -> LiveFrame {
        let p = env.params();
        let corners = |r: racer_sim::geometry::OrientedRect| r.corners().map(|c: Vec2| [c.x, c.y]);
        let sensors = self
            .parts
            .iter()
            .map(|part| {
                let mut view = SensorView {
                    name: part.name.clone(),
                    shape: part.shape.clone(),
                    bytes_b64: None,
                    values: None,
                    angles_deg: None,
                    low: part.low,
                    high: part.high,
                };
                match part.dtype {
                    ObsDtype::U8 => {
                        let bytes = &obs.u8_data[part.offset..part.offset + part.len()];
                        view.bytes_b64 = Some(base64::engine::general_purpose::STANDARD.encode(bytes));
                    }
                    ObsDtype::F32 => {
                        view.values = Some(obs.f32_data[part.offset..part.offset + part.len()].to_vec());
                        if part.name == "LIDAR" && part.len() == self.lidar_angles_deg.len() {
                            view.angles_deg = Some(self.lidar_angles_deg.clone());
                        }
                    }
                }
                view
            })
            .collect();
        LiveFrame {
            written_unix_ms: SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| d.as_millis()),
            frame: self.frames,
            track: env.track().name().to_string(),
            reversed: env.track().is_reversed(),
            episode: self.episode,
            steps: p.steps as u64,
            sim_time: env.sim_time(),
            x: p.x,
            y: p.y,
            heading_deg: p.heading,
            speed: p.speed,
            steering_deg: p.steering_angle,
            progress: p.progress,
            reward: env.last_reward(),
            episode_reward: self.episode_reward,
            status: env.status().as_str(),
            all_wheels_on_track: p.all_wheels_on_track,
            car: corners(env.shared().car_params().footprint(&env.car().pose)),
            trail: thin(&self.trail, TRAIL_POINTS),
            objects: env
                .world()
                .objects()
                .iter()
                .map(|o| ObjectView {
                    kind: match o.kind {
                        racer_sim::ObjectKind::Box => "box",
                        racer_sim::ObjectKind::BotCar => "bot",
                    },
                    corners: corners(o.footprint()),
                })
                .collect(),
            sensors,
        }
    }

    fn write_frame(&mut self, env: &RacerEnv, obs: EnvObs<'_>) {
        let frame = self.frame(env, obs);
        let result = serde_json::to_vec(&frame)
            .map_err(std::io::Error::other)
            .and_then(|bytes| {
                racer_rl::files::write_atomic(&self.dir.join(FRAME_FILE), &bytes).map_err(std::io::Error::other)
            });
        match result {
            Ok(()) => self.frames += 1,
            Err(e) => {
                if !self.warned {
                    eprintln!(
                        "racer: live view: cannot write {} ({e}); training goes on, frames are retried every 10 s",
                        self.dir.join(FRAME_FILE).display()
                    );
                    self.warned = true;
                }
                self.retry_at = Some(Instant::now() + Duration::from_secs(10));
            }
        }
    }
}

/// At most `max` of `points`, evenly spaced, always with the last.
fn thin(points: &[[f64; 2]], max: usize) -> Vec<[f64; 2]> {
    if points.len() <= max || max < 2 {
        return points.to_vec();
    }
    let step = (points.len() - 1) as f64 / (max - 1) as f64;
    (0..max)
        .map(|i| points[((i as f64 * step).round() as usize).min(points.len() - 1)])
        .collect()
}

impl EnvTap for LiveTap {
    fn episode_started(&mut self, env: &RacerEnv, _obs: EnvObs<'_>) {
        self.episode += 1;
        self.episode_reward = 0.0;
        self.trail.clear();
        let p = env.params();
        self.trail.push([p.x, p.y]);
    }

    fn stepped(&mut self, env: &RacerEnv, _action: i64, _done: bool, obs: EnvObs<'_>) {
        let p = env.params();
        self.trail.push([p.x, p.y]);
        self.episode_reward += env.last_reward();
        let now = Instant::now();
        if self.retry_at.is_some_and(|t| now < t) {
            return;
        }
        if now >= self.next_check {
            self.watching = self.someone_watches();
            self.next_check = now + Duration::from_millis(500);
        }
        if self.watching && now >= self.next_frame {
            self.next_frame = now + self.period;
            self.write_frame(env, obs);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_ends_and_at_most_max_points() {
        let pts: Vec<[f64; 2]> = (0..1000).map(|i| [i as f64, 0.0]).collect();
        let t = thin(&pts, 600);
        assert_eq!(t.len(), 600);
        assert_eq!(t[0], [0.0, 0.0]);
        assert_eq!(t[599], [999.0, 0.0]);
        assert!(t.windows(2).all(|w| w[1][0] > w[0][0]), "in order, no repeats");
        assert_eq!(thin(&pts[..10], 600).len(), 10);
    }

    /// What a frame costs the trainer's thread with the paper's sensors (2 × 160 × 120
    /// cameras and 64 LiDAR beams): building, serialising and writing `frame.json`. A
    /// measurement, not a check: `cargo test --release -p racer --lib live -- --ignored
    /// --nocapture`.
    #[test]
    #[ignore]
    fn frame_write_cost() {
        let cfg = racer_sim::EnvConfig::default();
        let shared = racer_sim::EnvShared::new(&cfg).unwrap();
        let spec = shared.obs_spec().clone();
        let mut env = RacerEnv::new(shared, 1, 0, 1);
        let (mut f, mut u) = (vec![0f32; spec.f32_len], vec![0u8; spec.u8_len]);
        env.reset(&mut f, &mut u);
        let dir = std::env::temp_dir().join(format!("racer-live-cost-{}", std::process::id()));
        std::fs::create_dir_all(dir.join(LIVE_DIR)).unwrap();
        let mut tap = LiveTap::new(&dir, spec.parts.clone(), (0..64).map(|i| i as f64).collect());
        tap.trail = (0..600).map(|i| [i as f64, 0.0]).collect();
        let n = 500;
        let t = Instant::now();
        for _ in 0..n {
            tap.write_frame(
                &env,
                EnvObs {
                    f32_data: &f,
                    u8_data: &u,
                },
            );
        }
        let per = t.elapsed().as_secs_f64() / n as f64;
        let bytes = std::fs::metadata(dir.join(LIVE_DIR).join(FRAME_FILE)).unwrap().len();
        println!(
            "frame.json {bytes} bytes: {:.0} µs a frame, {:.2} % of one core at {FRAMES_PER_SECOND} frames/s",
            per * 1e6,
            per * FRAMES_PER_SECOND as f64 * 100.0
        );
        assert_eq!(tap.frames, n);
        let _ = std::fs::remove_dir_all(dir);
    }
}
