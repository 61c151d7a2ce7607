//! One DeepRacer environment: the episode rules of the simapp around the car, the world and
//! the sensors (facts §4).
//!
//! Episode flow, as in `rollout_agent_ctrl.py`:
//! - [`RacerEnv::reset`] teleports the car to the start (on the centreline, heading along it;
//!   moved to the other lane when an object is within 1 m of the start) and runs the
//!   **prepare step**: the car is held, `steps` = 1, reward 0, status `prepare`. Its
//!   observation is what `reset` returns (the GT gym does the same).
//! - Every [`RacerEnv::step`] is one RUN step of `step_seconds` (1/15 s) of simulated time.
//! - After an episode ends, the next start advances by `round_robin_advance_dist` of the lap
//!   (`change_start_position`) and the direction flips (`alternate_driving_direction`).
//! - Simulated time (`sim_time`) is 0 on the prepare step and advances by one step period per
//!   RUN step, so a lap's time is its number of RUN steps × 1/15 s.

use crate::action::{ActionError, ActionSpace};
use crate::camera::{CameraConfig, CameraRenderer, FloorColours};
use crate::car::{CarParams, CarState, Command};
use crate::config::{ConfigError, EnvConfig, Sensor};
use crate::episode::EpisodeStatus;
use crate::geometry::{OrientedRect, Pose, Vec2};
use crate::lidar::{Lidar, LidarParams};
use crate::objects::{BotParams, Collision, Lane, ObstacleParams, World};
use crate::params::{compute_progress, RewardParams};
use crate::randomization::{image_lut, jitter_image, noisy_speed, perturb_lidar, EpisodeRandomization, Plan};
pub use crate::reward::RewardFailure;
use crate::reward::{
    reward_factory, BuiltInRewards, RewardError, RewardFactory, RewardFn, RewardInput, RewardProvider,
};
use crate::track::{find_prev_next, LoadOptions, Track, TrackError};
use crate::vector::{ObsDtype, ObsSpec};
use rand::{RngCore, SeedableRng};
use rand_pcg::Pcg64;
use std::sync::Arc;

/// Why an environment could not be built.
#[derive(Debug, thiserror::Error)]
pub enum EnvBuildError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Not a `#[source]`: the message already carries the track error, and anyhow's `{:#}`
    /// would print it twice.
    #[error("world_name: {0}")]
    Track(TrackError),
    #[error("reward_function: {0}")]
    Reward(RewardError),
    #[error("extra_world_names[{index}]: {error}")]
    ExtraTrack { index: usize, error: TrackError },
}

impl From<TrackError> for EnvBuildError {
    fn from(e: TrackError) -> Self {
        EnvBuildError::Track(e)
    }
}

/// Env `index` of `count`'s first start (fraction of the lap) and direction.
fn initial_start(cfg: &EnvConfig, index: usize, count: usize) -> (f64, bool) {
    let mut start = cfg.start_position;
    if cfg.change_start_position && count > 0 {
        start = (start + index as f64 / count as f64).rem_euclid(1.0);
    }
    let reversed = cfg.reverse_dir ^ (cfg.alternate_driving_direction && index % 2 == 1);
    (start, reversed)
}

fn width_error(asked: f64, e: &crate::track::TrackError) -> ConfigError {
    ConfigError::Invalid {
        field: "randomization.track_width".into(),
        message: format!("{asked} cannot be applied to this track: {e}"),
    }
}

/// How far `[randomization] track_width` could widen one track: the variants drawn wider
/// than `limit` were built at `limit` (their borders would fold over in a tight bend).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackWidthClamp {
    /// The widest scale the variants asked for (> 1).
    pub asked: f64,
    /// The widest scale this track's borders stay valid at (≥ 1), used instead.
    pub limit: f64,
}

impl std::fmt::Display for TrackWidthClamp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "randomization.track_width: this track's borders stay valid only up to {:.3}× wide, so \
             the variants drawn wider (up to {:.3}×) were widened to {:.3}×; narrowing is unchanged",
            self.limit, self.asked, self.limit
        )
    }
}

/// About the largest width scale in [1, `failing`] that `track` takes (bisection; the
/// error path only, a few dozen track builds).
fn widest_scale(track: &Track, failing: f64) -> f64 {
    let (mut ok, mut bad) = (1.0, failing);
    for _ in 0..10 {
        let mid = 0.5 * (ok + bad);
        if track.with_width_scale(mid).is_ok() {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    ok
}

/// `CLOSEST_OBJ_GAP`: an object this close (along the centreline) to the start moves the
/// car's start to the other lane.
const CLOSEST_OBJ_GAP: f64 = 1.0;

/// Everything that does not change between steps or episodes, shared by all envs of a
/// `VecEnv`: the tracks in both directions, the camera's pre-computed
/// rays and texture, the LiDAR beam table, the observation layout, and the variants
/// `[randomization]` picks from.
pub struct EnvShared {
    cfg: EnvConfig,
    /// `[forward, reversed]`.
    tracks: [Track; 2],
    /// The camera config of the observation layout, and a renderer per camera rig and floor
    /// (rig-major; one renderer without `[randomization]` variants).
    camera: Option<(CameraConfig, Vec<CameraRenderer>)>,
    /// `[forward, reversed]` per floor variant when the road width is randomised (else
    /// empty: every episode drives `tracks`).
    track_variants: Vec<[Track; 2]>,
    /// `[randomization]`, worked out for the episodes and steps.
    plan: Plan,
    /// Set when `[randomization] track_width` asked for more widening than this track's
    /// borders allow.
    width_clamp: Option<TrackWidthClamp>,
    lidar: Option<Lidar>,
    sector_lidar: bool,
    sector_clip: f32,
    car: CarParams,
    action_space: ActionSpace,
    obstacles: ObstacleParams,
    bots: BotParams,
    obs_spec: ObsSpec,
    lidar_offset: Option<usize>,
    camera_offset: Option<usize>,
    reward: Arc<dyn RewardFactory>,
}

impl EnvShared {
    /// Validates the config, loads the track and builds the sensors and the reward function
    /// (a built-in name; a reward file needs [`EnvShared::with_provider`]).
    pub fn new(cfg: &EnvConfig) -> Result<Arc<Self>, EnvBuildError> {
        Self::with_provider(cfg, &BuiltInRewards)
    }

    /// Like [`EnvShared::new`], with reward files loaded by `rewards` (racer-python's
    /// embedded Python in the `racer` program and the Python package).
    pub fn with_provider(cfg: &EnvConfig, rewards: &dyn RewardProvider) -> Result<Arc<Self>, EnvBuildError> {
        cfg.validate()?;
        Self::build(cfg, Self::load_reward(cfg, rewards)?)
    }

    fn load_reward(cfg: &EnvConfig, rewards: &dyn RewardProvider) -> Result<Arc<dyn RewardFactory>, EnvBuildError> {
        let limit = std::time::Duration::from_secs_f64(cfg.reward_time_limit);
        reward_factory(&cfg.reward_function, limit, rewards).map_err(EnvBuildError::Reward)
    }

    /// The loaded reward function, to build another env of the same run without loading
    /// (compiling) it again ([`EnvShared::with_reward`]).
    pub fn reward(&self) -> Arc<dyn RewardFactory> {
        Arc::clone(&self.reward)
    }

    /// One [`EnvShared`] per track of a training vector env: `world_name`, then each of
    /// `extra_world_names` (see [`EnvConfig::extra_world_names`]), sharing one reward
    /// function. Their observation and action spaces are the same (only the track differs).
    pub fn new_per_track(cfg: &EnvConfig, rewards: &dyn RewardProvider) -> Result<Vec<Arc<Self>>, EnvBuildError> {
        cfg.validate()?;
        Self::build_per_track(cfg, Self::load_reward(cfg, rewards)?)
    }

    /// Like [`EnvShared::new_per_track`] with a reward function given directly (a Python
    /// callable from the Python package); `cfg.reward_function` is then only a label.
    pub fn per_track_with_reward(
        cfg: &EnvConfig,
        reward: Arc<dyn RewardFactory>,
    ) -> Result<Vec<Arc<Self>>, EnvBuildError> {
        cfg.validate()?;
        Self::build_per_track(cfg, reward)
    }

    /// The tracks of a validated config.
    fn build_per_track(cfg: &EnvConfig, reward: Arc<dyn RewardFactory>) -> Result<Vec<Arc<Self>>, EnvBuildError> {
        let mut set = vec![Self::build(cfg, Arc::clone(&reward))?];
        for (index, name) in cfg.extra_world_names.iter().enumerate() {
            let mut one = cfg.clone();
            one.world_name = name.clone();
            one.extra_world_names.clear();
            set.push(Self::build(&one, Arc::clone(&reward)).map_err(|e| match e {
                EnvBuildError::Track(error) => EnvBuildError::ExtraTrack { index, error },
                e => e,
            })?);
        }
        Ok(set)
    }

    /// Like [`EnvShared::new`] with a reward function given directly (a Python callable
    /// from the Python package); `cfg.reward_function` is then only a label.
    pub fn with_reward(cfg: &EnvConfig, reward: Arc<dyn RewardFactory>) -> Result<Arc<Self>, EnvBuildError> {
        cfg.validate()?;
        Self::build(cfg, reward)
    }

    /// Loads the track and builds the sensors of a validated config.
    fn build(cfg: &EnvConfig, reward: Arc<dyn RewardFactory>) -> Result<Arc<Self>, EnvBuildError> {
        let opts = LoadOptions {
            sanitize_waypoints: cfg.sanitize_waypoints,
        };
        let forward = Track::resolve(&cfg.world_name, opts)?;
        let reversed = forward.reversed();
        let dr = &cfg.randomization;
        let mut floors = dr.floors();
        let mut width_clamp: Option<TrackWidthClamp> = None;
        let track_variants = if dr.track_width > 0.0 {
            floors
                .iter_mut()
                .map(|(scale, _)| {
                    let wide = match forward.with_width_scale(*scale) {
                        Ok(t) => t,
                        // Widening is what fails on some tracks (an inner border's zig-zag in
                        // a tight bend folds over): widen this variant as far as the track
                        // allows instead of refusing the config, and say so.
                        // One limit for the track (searched up to the widest possible draw),
                        // so every clamped variant is the same road.
                        Err(_) if *scale > 1.0 => {
                            let c = width_clamp.get_or_insert_with(|| TrackWidthClamp {
                                asked: *scale,
                                limit: widest_scale(&forward, 1.0 + dr.track_width),
                            });
                            c.asked = c.asked.max(*scale);
                            *scale = c.limit.min(*scale);
                            forward
                                .with_width_scale(*scale)
                                .map_err(|e| width_error(dr.track_width, &e))?
                        }
                        Err(e) => return Err(width_error(dr.track_width, &e)),
                    };
                    let back = wide.reversed();
                    Ok([wide, back])
                })
                .collect::<Result<Vec<_>, ConfigError>>()?
        } else {
            Vec::new()
        };
        let mut rigs = 0;
        let camera = cfg.camera_config().map(|c| {
            let jittered = dr.camera_rigs(&c);
            rigs = jittered.len();
            let renderers = if jittered.is_empty() && floors.is_empty() {
                vec![CameraRenderer::new(&c, &forward)]
            } else {
                let rigs = if jittered.is_empty() { vec![c.clone()] } else { jittered };
                let surfaces: Vec<(&Track, FloorColours)> = if floors.is_empty() {
                    vec![(&forward, FloorColours::default())]
                } else {
                    let track = |i: usize| track_variants.get(i).map_or(&forward, |t: &[Track; 2]| &t[0]);
                    floors.iter().enumerate().map(|(i, f)| (track(i), f.1)).collect()
                };
                CameraRenderer::variants(&rigs, &surfaces)
            };
            (c, renderers)
        });
        let plan = Plan {
            rigs,
            floor_scales: floors.iter().map(|f| f.0).collect(),
        };
        let lidar_params: LidarParams = cfg.lidar_params()?;
        let wants_lidar = cfg.sensor.contains(&Sensor::Lidar) || cfg.sensor.contains(&Sensor::SectorLidar);
        let lidar = wants_lidar.then(|| Lidar::new(lidar_params.clone()));
        let sector_lidar = cfg.sensor.contains(&Sensor::SectorLidar);
        // Parts in gymnasium Dict order (keys sorted), which FlattenObservation follows.
        let mut sensors = cfg.sensor.clone();
        sensors.sort_by_key(|s| s.name());
        let mut parts = Vec::new();
        for s in &sensors {
            match s {
                Sensor::StereoCameras | Sensor::FrontFacingCamera => {
                    let (c, _) = camera.as_ref().expect("camera built for camera sensors");
                    parts.push((
                        s.name(),
                        ObsDtype::U8,
                        vec![c.channels(), c.height, c.width],
                        0.0,
                        255.0,
                    ));
                }
                Sensor::Lidar => parts.push((
                    s.name(),
                    ObsDtype::F32,
                    vec![lidar_params.beams],
                    lidar_params.min_range as f32,
                    lidar_params.max_range as f32,
                )),
                Sensor::SectorLidar => parts.push((s.name(), ObsDtype::F32, vec![8], 0.0, 1.0)),
            }
        }
        let obs_spec = ObsSpec::new(&parts);
        let lidar_offset = obs_spec
            .parts
            .iter()
            .find(|p| p.name == "LIDAR" || p.name == "SECTOR_LIDAR")
            .map(|p| p.offset);
        let camera_offset = obs_spec
            .parts
            .iter()
            .find(|p| p.dtype == ObsDtype::U8)
            .map(|p| p.offset);
        Ok(Arc::new(EnvShared {
            cfg: cfg.clone(),
            tracks: [forward, reversed],
            camera,
            track_variants,
            plan,
            width_clamp,
            lidar,
            sector_lidar,
            sector_clip: cfg.lidar.sector_clip as f32,
            car: cfg.car_params(),
            action_space: cfg.action_space.clone(),
            obstacles: cfg.obstacle_params()?,
            bots: cfg.bot_params(),
            obs_spec,
            lidar_offset,
            camera_offset,
            reward,
        }))
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }
    /// Whether `[randomization] track_width` had to be limited on this track (see
    /// [`TrackWidthClamp`]); `None` when every variant is as drawn.
    pub fn track_width_clamp(&self) -> Option<TrackWidthClamp> {
        self.width_clamp
    }
    pub fn obs_spec(&self) -> &ObsSpec {
        &self.obs_spec
    }
    pub fn action_space(&self) -> &ActionSpace {
        &self.action_space
    }
    pub fn car_params(&self) -> &CarParams {
        &self.car
    }
    /// The track in one direction, as the file has it (an episode may drive a variant of
    /// it: [`RacerEnv::track`]).
    pub fn track(&self, reversed: bool) -> &Track {
        &self.tracks[reversed as usize]
    }

    /// The track of floor variant `floor` in one direction.
    fn episode_track(&self, floor: usize, reversed: bool) -> &Track {
        &self.track_variants.get(floor).unwrap_or(&self.tracks)[reversed as usize]
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    pub reward: f64,
    pub status: EpisodeStatus,
}

impl StepOutcome {
    pub fn terminated(&self) -> bool {
        self.status.is_terminated()
    }
    pub fn truncated(&self) -> bool {
        self.status.is_truncated()
    }
}

/// The largest reward a step may have, either sign: the simapp's bound.
pub const MAX_ABS_REWARD: f64 = 1e5;

/// One environment. Build many from one [`EnvShared`].
pub struct RacerEnv {
    shared: Arc<EnvShared>,
    /// This env's index in its vector (for error reports) and the vector's size.
    index: usize,
    count: usize,
    rng: Pcg64,
    car: CarState,
    world: World,
    reward_fn: Box<dyn RewardFn>,
    params: RewardParams,
    command: Command,
    status: EpisodeStatus,
    // The current episode.
    reversed: bool,
    start_ndist: f64,
    steps: u64,
    prev_progress: f64,
    reverse_count: u32,
    still_count: u32,
    sim_time: f64,
    episode_return: f64,
    last_reward: f64,
    last_model_point: Vec2,
    episode_index: u64,
    /// The car's pose and progress before the last step (where a race re-places it).
    before_step: (Pose, f64),
    /// The object the last step crashed into, if any.
    crashed_into: Option<usize>,
    // Scratch, reused every step.
    lidar_targets: Vec<OrientedRect>,
    lidar_ranges: Vec<f32>,
    object_order: Vec<(f64, usize)>,
    object_ndists: Vec<f64>,
    /// This episode's `[randomization]` draws, its brightness/contrast map, and the car
    /// it drives (`[car]` with the drawn lags).
    random: EpisodeRandomization,
    image_lut: [f32; 256],
    car_params: CarParams,
}

impl RacerEnv {
    /// Env `index` of `count`: its RNG is seeded from `(seed, index)`; with
    /// `change_start_position` its first start is spread `index/count` of a lap from
    /// `start_position`, and with `alternate_driving_direction` odd envs start reversed.
    pub fn new(shared: Arc<EnvShared>, seed: u64, index: usize, count: usize) -> Self {
        let (start, reversed) = initial_start(&shared.cfg, index, count);
        let reward_fn = shared.reward.make();
        let world = World::new(shared.obstacles.clone(), shared.bots.clone());
        let beams = shared.lidar.as_ref().map_or(0, Lidar::beams);
        RacerEnv {
            index,
            count,
            rng: Pcg64::seed_from_u64(mix_seed(seed, index as u64)),
            car: CarState::default(),
            world,
            reward_fn,
            params: RewardParams::default(),
            command: Command::default(),
            status: EpisodeStatus::Prepare,
            reversed,
            start_ndist: start,
            steps: 0,
            prev_progress: 0.0,
            reverse_count: 0,
            still_count: 0,
            sim_time: 0.0,
            episode_return: 0.0,
            last_reward: 0.0,
            last_model_point: Vec2::ZERO,
            episode_index: 0,
            before_step: (Pose::default(), 0.0),
            crashed_into: None,
            lidar_targets: Vec::new(),
            lidar_ranges: vec![0.0; beams],
            object_order: Vec::new(),
            object_ndists: Vec::new(),
            random: EpisodeRandomization {
                camera_rig: 0,
                floor: 0,
                track_width_scale: 1.0,
                brightness: 0.0,
                contrast: 1.0,
                speed_time_constant: shared.car.speed_time_constant,
                steering_time_constant: shared.car.steering_time_constant,
            },
            image_lut: std::array::from_fn(|v| v as f32),
            car_params: shared.car.clone(),
            shared,
        }
    }

    /// Back to the first episode: the start position and direction this env had when built,
    /// the episode counter at 0 (with [`RacerEnv::seed`], gymnasium's `reset(seed=...)`:
    /// the same seed gives the same episodes whatever ran before).
    pub fn rewind(&mut self) {
        let (start, reversed) = initial_start(&self.shared.cfg, self.index, self.count);
        self.start_ndist = start;
        self.reversed = reversed;
        self.episode_index = 0;
    }

    /// Reseeds the RNG (gymnasium's `reset(seed=...)`).
    pub fn seed(&mut self, seed: u64) {
        self.rng = Pcg64::seed_from_u64(mix_seed(seed, self.index as u64));
    }

    pub fn shared(&self) -> &Arc<EnvShared> {
        &self.shared
    }
    /// The reward parameters of the last step.
    pub fn params(&self) -> &RewardParams {
        &self.params
    }
    pub fn car(&self) -> &CarState {
        &self.car
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn status(&self) -> EpisodeStatus {
        self.status
    }
    /// The track of the current episode: its direction, and its road width when
    /// `[randomization] track_width` varies it.
    pub fn track(&self) -> &Track {
        self.shared.episode_track(self.random.floor, self.reversed)
    }
    /// What `[randomization]` drew for the current episode.
    pub fn randomization(&self) -> &EpisodeRandomization {
        &self.random
    }
    /// The camera of the current episode (its pose varies with `[randomization]`).
    pub fn camera_config(&self) -> Option<&CameraConfig> {
        let (_, renderers) = self.shared.camera.as_ref()?;
        renderers.get(self.camera_index()).map(CameraRenderer::config)
    }
    /// The renderer of the current episode's camera rig and floor.
    fn camera_index(&self) -> usize {
        self.random.camera_rig * self.shared.plan.floor_scales.len().max(1) + self.random.floor
    }
    /// Episodes finished so far.
    pub fn episode_index(&self) -> u64 {
        self.episode_index
    }
    /// The command of the last step.
    pub fn command(&self) -> Command {
        self.command
    }
    /// The reward of the last step (in full precision; the vector batch holds it as f32).
    pub fn last_reward(&self) -> f64 {
        self.last_reward
    }

    /// The sim-trace row of the env as it stands (after a step, or the `prepare` row after
    /// a reset): the model point, heading (deg), the commanded steering (deg) and speed
    /// (m/s), the step's reward (0 on the prepare row), `tstamp` the episode's simulated
    /// seconds and `episode` 0 (a [`crate::trace::SimTrace`] numbers and clocks them).
    /// `action`: the discrete action's index, −1 for a continuous one or a scripted command.
    pub fn trace_row(&self, action: i64, done: bool, pause_duration: f64) -> crate::trace::TraceRow<'static> {
        let p = &self.params;
        let prepare = self.status == EpisodeStatus::Prepare;
        crate::trace::TraceRow {
            episode: 0,
            steps: p.steps as u64,
            x: p.x,
            y: p.y,
            yaw: p.heading,
            steer: p.steering_angle,
            throttle: p.speed,
            action,
            reward: if prepare { 0.0 } else { self.last_reward },
            done,
            all_wheels_on_track: p.all_wheels_on_track,
            progress: p.progress,
            closest_waypoint: p.closest_waypoints[1],
            track_len: p.track_length,
            tstamp: self.sim_time,
            episode_status: self.status.as_str(),
            pause_duration,
        }
    }

    /// Sum of this episode's rewards so far.
    pub fn episode_return(&self) -> f64 {
        self.episode_return
    }

    /// Starts a new episode and runs its prepare step; writes the observation.
    pub fn reset(&mut self, obs_f32: &mut [f32], obs_u8: &mut [u8]) {
        let shared = Arc::clone(&self.shared);
        let car = &shared.car;
        let dr = &shared.cfg.randomization;
        self.random = shared
            .plan
            .draw(dr, &mut self.rng, car.speed_time_constant, car.steering_time_constant);
        self.car_params.speed_time_constant = self.random.speed_time_constant;
        self.car_params.steering_time_constant = self.random.steering_time_constant;
        if dr.image_on() {
            self.image_lut = image_lut(&self.random);
        }
        let track = shared.episode_track(self.random.floor, self.reversed);
        self.world.reset(track, &mut self.rng);
        let s0 = self.start_ndist * track.length();
        let center = track.center();
        let mut pos = center.point_at(s0);
        let yaw = center.heading_at(s0);
        if let Some((gap, lane)) = self.world.nearest_object_along(track, s0) {
            if gap.abs() < CLOSEST_OBJ_GAP {
                let other = match lane {
                    Lane::Inner => track.outer_lane(),
                    Lane::Outer => track.inner_lane(),
                };
                pos = other.project(pos).point;
            }
        }
        self.car = CarState::at_rest(Pose { pos, yaw });
        self.steps = 1;
        self.sim_time = 0.0;
        self.prev_progress = 0.0;
        self.reverse_count = 0;
        self.still_count = 0;
        self.episode_return = 0.0;
        self.command = Command::default();
        self.status = EpisodeStatus::Prepare;
        self.world.advance(track, 0.0);
        self.update_params(false, false, false);
        self.prev_progress = self.params.progress;
        self.last_model_point = shared.car.model_point(&self.car.pose);
        self.reward_fn.reset(&self.params);
        self.write_obs(obs_f32, obs_u8);
    }

    /// Decodes row `row` of a batch of actions (what a learner's act step produces for N
    /// envs) into this env's command.
    pub fn decode(&self, actions: &crate::vector::Actions<'_>, row: usize) -> Result<Command, ActionError> {
        self.shared.action_space.decode_row(actions, row)
    }

    /// One RUN step with an already-decoded command. Writes the observation. Does not reset
    /// when the episode ends: the caller does (and takes the final observation first).
    /// Fails only when a user reward function does (built-in rewards never fail).
    pub fn step(
        &mut self,
        command: Command,
        obs_f32: &mut [f32],
        obs_u8: &mut [u8],
    ) -> Result<StepOutcome, RewardFailure> {
        self.advance(command, obs_f32, obs_u8);
        self.score()
    }

    /// The first half of [`RacerEnv::step`]: moves the car and the world, updates the
    /// params and the status, writes the observation. [`RacerEnv::score`] must follow before
    /// the next `advance`. `VecEnv` runs this half on its worker threads
    /// and the reward calls after it on one thread, so a Python reward takes the GIL once per
    /// env from one thread instead of contending for it from every worker.
    pub fn advance(&mut self, command: Command, obs_f32: &mut [f32], obs_u8: &mut [u8]) {
        let shared = Arc::clone(&self.shared);
        let cfg = &shared.cfg;
        let track = shared.episode_track(self.random.floor, self.reversed);
        self.before_step = (self.car.pose, self.params.progress);
        self.command = command;
        let (steer, mut speed) = shared.car.clip_command(command.steering_angle_deg, command.speed);
        if cfg.randomization.speed_noise > 0.0 {
            let car = &shared.car;
            speed = noisy_speed(
                speed,
                cfg.randomization.speed_noise,
                car.min_speed,
                car.max_speed,
                &mut self.rng,
            );
        }
        let dt = cfg.step_seconds;
        self.car.advance(&self.car_params, steer, speed, dt);
        self.steps += 1;
        self.sim_time += dt;
        self.world.advance(track, self.sim_time);

        let footprint = shared.car.footprint(&self.car.pose);
        let agent_s = track.center().project(self.car.pose.pos).s;
        self.crashed_into = match self.world.check_collision(track, &footprint, agent_s, self.sim_time) {
            Collision::Crashed { object } => Some(object),
            Collision::None | Collision::HitFromBehind { .. } => None,
        };
        let crashed = self.crashed_into.is_some();
        let wheels = shared.car.wheels(&self.car.pose);
        let on = wheels.map(|w| track.on_road(w));
        let all_on = on.iter().all(|&b| b);
        let off = !on.iter().any(|&b| b);
        self.update_params(crashed, all_on, off);

        let progress = self.params.progress;
        self.reverse_count = if progress < self.prev_progress {
            self.reverse_count + 1
        } else {
            0
        };
        let model_point = shared.car.model_point(&self.car.pose);
        self.still_count = if model_point.dist(self.last_model_point) <= cfg.immobilized_distance {
            self.still_count + 1
        } else {
            0
        };
        self.last_model_point = model_point;
        // 0 after a step where progress reached 100 (the simapp's bookkeeping).
        self.prev_progress = if progress >= 100.0 { 0.0 } else { progress };

        self.status = if self.steps >= cfg.max_steps {
            EpisodeStatus::TimeUp
        } else if progress >= 100.0 {
            EpisodeStatus::LapComplete
        } else if crashed {
            EpisodeStatus::Crashed
        } else if off {
            EpisodeStatus::OffTrack
        } else if self.reverse_count >= cfg.number_of_reverse_counts {
            EpisodeStatus::Reversed
        } else if self.still_count >= cfg.immobilized_steps {
            EpisodeStatus::Immobilized
        } else {
            EpisodeStatus::InProgress
        };
        self.write_obs(obs_f32, obs_u8);
    }

    /// The second half of [`RacerEnv::step`]: the reward of the step [`RacerEnv::advance`]
    /// took, and the episode's bookkeeping when it ended.
    pub fn score(&mut self) -> Result<StepOutcome, RewardFailure> {
        let max_speed = self.shared.action_space.max_speed();
        let reward = self
            .reward_fn
            .reward(&RewardInput {
                params: &self.params,
                status: self.status,
                max_speed,
            })
            .map_err(|e| self.failure(e))?;
        // The simapp refuses a reward outside this range (and NaN) with RewardFunctionError
        // (rollout_agent_ctrl.py), so that a reward function cannot blow up the loss.
        if !(-MAX_ABS_REWARD..=MAX_ABS_REWARD).contains(&reward) {
            return Err(self.failure(RewardError::new(format!(
                "reward score out of range: {reward}, expected [-1e5, 1e5] (the simapp stops with \
                 RewardFunctionError too)"
            ))));
        }
        self.episode_return += reward;
        self.last_reward = reward;
        if self.status.is_done() {
            self.finish_episode();
        }
        Ok(StepOutcome {
            reward,
            status: self.status,
        })
    }

    fn failure(&self, e: RewardError) -> RewardFailure {
        RewardFailure {
            env: self.index,
            track: self.track().name().to_string(),
            episode: self.episode_index,
            step: self.steps,
            params_json: serde_json::to_string(&self.params).unwrap_or_else(|e| format!("(not serialisable: {e})")),
            reason: e.message,
        }
    }

    /// League-format races (`racer race`), after a step whose lap completed: the next lap
    /// starts where the car is, at speed, progress counting from 0 again (the simapp's
    /// continuous laps). Needs a config without `change_start_position`.
    pub fn race_next_lap(&mut self) {
        self.status = EpisodeStatus::InProgress;
        self.steps = 1;
        self.reverse_count = 0;
        self.still_count = 0;
        self.episode_return = 0.0;
    }

    /// League-format races, after a step that went off track, crashed, reversed or stood
    /// still: the car is re-placed as the simapp's reset rules do with resets allowed, at
    /// rest, and `penalty_seconds` pass (the bots drive on) before it may move (facts §4):
    /// - off track, reversed, immobilised: at the previous step's place along the track, on
    ///   whichever lane is nearer to the previous pose, heading along the track;
    /// - crashed into an object: `RESET_BEHIND_DIST` (1 m) behind it, in the other lane.
    ///
    /// Writes the observation of the new pose.
    pub fn race_reset(&mut self, penalty_seconds: f64, obs_f32: &mut [f32], obs_u8: &mut [u8]) {
        const RESET_BEHIND_DIST: f64 = 1.0;
        let shared = Arc::clone(&self.shared);
        let track = shared.episode_track(self.random.floor, self.reversed);
        let center = track.center();
        let lanes = [track.inner_lane(), track.outer_lane()];
        let obstacle = (self.status == EpisodeStatus::Crashed)
            .then_some(self.crashed_into)
            .flatten()
            .and_then(|i| self.world.objects().get(i).map(|o| o.pose.pos));
        let (s, pos) = match obstacle {
            Some(obj) => {
                let s = (center.project(obj).s - RESET_BEHIND_DIST).rem_euclid(track.length());
                // The lane farther from the object.
                let pos = lanes
                    .iter()
                    .map(|l| l.project(center.point_at(s)).point)
                    .max_by(|a, b| a.dist(obj).total_cmp(&b.dist(obj)))
                    .expect("two lanes");
                (s, pos)
            }
            None => {
                let prev = self.before_step.0.pos;
                let s = center.project(prev).s;
                let pos = lanes
                    .iter()
                    .map(|l| l.project(prev).point)
                    .min_by(|a, b| a.dist(prev).total_cmp(&b.dist(prev)))
                    .expect("two lanes");
                (s, pos)
            }
        };
        self.car = CarState::at_rest(Pose {
            pos,
            yaw: center.heading_at(s),
        });
        self.sim_time += penalty_seconds;
        self.world.advance(track, self.sim_time);
        self.status = EpisodeStatus::InProgress;
        self.reverse_count = 0;
        self.still_count = 0;
        self.crashed_into = None;
        self.prev_progress = self.before_step.1;
        let wheels = shared.car.wheels(&self.car.pose).map(|w| track.on_road(w));
        self.update_params(false, wheels.iter().all(|&b| b), !wheels.iter().any(|&b| b));
        self.prev_progress = self.params.progress;
        self.last_model_point = shared.car.model_point(&self.car.pose);
        self.write_obs(obs_f32, obs_u8);
    }

    /// The reward parameters of a car placed at base_link `pose` on the first step of an
    /// episode started at waypoint 0 (progress from 0, `steps` = 1), with the objects of the
    /// current episode where they are. This is `racer probe`: a reward-function debugger and
    /// a check of the geometry against the simapp's formulas.
    pub fn probe(&mut self, pose: Pose) -> &RewardParams {
        let shared = Arc::clone(&self.shared);
        let track = shared.episode_track(self.random.floor, self.reversed);
        self.car = CarState::at_rest(pose);
        self.start_ndist = 0.0;
        self.prev_progress = 0.0;
        self.steps = 1;
        self.sim_time = 0.0;
        self.command = Command::default();
        self.status = EpisodeStatus::InProgress;
        let on = shared.car.wheels(&pose).map(|w| track.on_road(w));
        let footprint = shared.car.footprint(&pose);
        let crashed = self.world.crash_footprints().iter().any(|f| f.overlaps(&footprint));
        self.update_params(crashed, on.iter().all(|&b| b), !on.iter().any(|&b| b));
        &self.params
    }

    /// Named per-episode scalars for learners' logs (valid after the episode's last step).
    pub fn episode_metrics(&self) -> Vec<(&'static str, f64)> {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let completed = self.status == EpisodeStatus::LapComplete;
        let mut m = vec![
            ("progress", self.params.progress),
            ("completed", flag(completed)),
            ("crashed", flag(self.status == EpisodeStatus::Crashed)),
            ("off_track", flag(self.status == EpisodeStatus::OffTrack)),
            ("reversed", flag(self.status == EpisodeStatus::Reversed)),
            ("immobilized", flag(self.status == EpisodeStatus::Immobilized)),
            ("sim_time", self.sim_time),
        ];
        if completed {
            m.push(("lap_time", self.sim_time));
        }
        m
    }

    /// Sim time of the current episode.
    pub fn sim_time(&self) -> f64 {
        self.sim_time
    }

    fn finish_episode(&mut self) {
        self.episode_index += 1;
        let cfg = &self.shared.cfg;
        if cfg.change_start_position {
            self.start_ndist = (self.start_ndist + cfg.round_robin_advance_dist).rem_euclid(1.0);
        }
        if cfg.alternate_driving_direction {
            self.reversed = !self.reversed;
        }
    }

    /// Recomputes the reward parameters for the car's current pose.
    fn update_params(&mut self, crashed: bool, all_on: bool, off: bool) {
        let shared = &*self.shared;
        let track = shared.episode_track(self.random.floor, self.reversed);
        let pose = self.car.pose;
        let mp = shared.car.model_point(&pose);
        let loc = track.locate(mp);
        let progress = compute_progress(loc.ndist, self.start_ndist, self.prev_progress);
        let p = &mut self.params;
        p.x = mp.x;
        p.y = mp.y;
        p.heading = crate::geometry::wrap_angle(pose.yaw).to_degrees();
        p.distance_from_center = loc.distance_from_center;
        p.is_left_of_center = loc.is_left_of_center;
        p.track_width = loc.track_width;
        p.track_length = track.length();
        if !Arc::ptr_eq(&p.waypoints, track.waypoints()) {
            p.waypoints = Arc::clone(track.waypoints());
        }
        p.closest_waypoints = loc.closest_waypoints;
        p.progress = progress;
        p.steps = self.steps as f64;
        p.speed = self.command.speed;
        p.steering_angle = self.command.steering_angle_deg;
        p.all_wheels_on_track = if self.status == EpisodeStatus::Prepare {
            shared.car.wheels(&pose).iter().all(|w| track.on_road(*w))
        } else {
            all_on
        };
        p.is_offtrack = off;
        p.is_crashed = crashed;
        p.is_reversed = track.is_reversed();
        p.projection_distance = loc.s;
        p.sim_time = self.sim_time;

        // Objects.
        let objects = self.world.objects();
        p.objects_location.clear();
        p.objects_left_of_center.clear();
        p.objects_distance.clear();
        p.objects_distance_from_center.clear();
        p.objects_speed.clear();
        p.objects_heading.clear();
        self.object_order.clear();
        for (i, o) in objects.iter().enumerate() {
            let proj = track.center().project(o.pose.pos);
            p.objects_location.push([o.pose.pos.x, o.pose.pos.y]);
            p.objects_left_of_center
                .push(track.object_is_left_of_center(o.pose.pos));
            p.objects_distance.push(proj.s);
            p.objects_distance_from_center.push(proj.dist);
            p.objects_speed.push(self.world.speed(i));
            p.objects_heading.push(self.world.heading(i));
            self.object_order.push((proj.s / track.length(), i));
        }
        if objects.is_empty() {
            p.closest_objects = [0, 0];
            p.object_in_camera = false;
        } else {
            self.object_order.sort_by(|a, b| a.0.total_cmp(&b.0));
            // The simapp's find_prev_next over the objects' sorted normalised distances.
            self.object_ndists.clear();
            self.object_ndists.extend(self.object_order.iter().map(|&(v, _)| v));
            let [prev_pos, next_pos] = find_prev_next(&self.object_ndists, loc.ndist);
            let prev = self.object_order[prev_pos].1;
            let next = self.object_order[next_pos].1;
            p.closest_objects = [prev, next];
            let fp = objects[next].footprint();
            p.object_in_camera = fp
                .corners()
                .iter()
                .chain(std::iter::once(&fp.pose.pos))
                .any(|c| in_camera_frustum(&pose, *c));
        }
    }

    fn write_obs(&mut self, obs_f32: &mut [f32], obs_u8: &mut [u8]) {
        let shared = &*self.shared;
        if let (Some(lidar), Some(off)) = (&shared.lidar, shared.lidar_offset) {
            self.lidar_targets.clear();
            self.lidar_targets
                .extend(self.world.objects().iter().map(|o| o.footprint()));
            lidar.scan(
                &self.car.pose,
                &self.lidar_targets,
                &mut self.rng,
                &mut self.lidar_ranges,
            );
            let dr = &shared.cfg.randomization;
            if dr.lidar_on() {
                let p = lidar.params();
                let (lo, hi) = (p.min_range as f32, p.max_range as f32);
                perturb_lidar(
                    &mut self.lidar_ranges,
                    dr.lidar_noise,
                    dr.lidar_dropout,
                    lo,
                    hi,
                    &mut self.rng,
                );
            }
            if shared.sector_lidar {
                Lidar::sectors(&self.lidar_ranges, 8, shared.sector_clip, &mut obs_f32[off..off + 8]);
            } else {
                let n = self.lidar_ranges.len();
                obs_f32[off..off + n].copy_from_slice(&self.lidar_ranges);
            }
        }
        if let (Some((cfg, renderers)), Some(off)) = (&shared.camera, shared.camera_offset) {
            let image = &mut obs_u8[off..off + cfg.image_len()];
            let renderer = &renderers[self.camera_index()];
            renderer.render(&self.car.pose, self.world.objects(), image);
            let dr = &shared.cfg.randomization;
            if dr.image_on() {
                let key = if dr.pixel_noise > 0.0 { self.rng.next_u64() } else { 0 };
                jitter_image(image, &self.image_lut, dr.pixel_noise as f32, key);
            }
        }
    }
}

/// The simapp's `cameras/frustum.py` test for `object_in_camera`: a floor point is inside
/// the front camera's frustum (near 0.2 m, far 300 m, horizontal FOV 1.13 rad, aspect
/// 480/640), camera at (0.145, 0, 0.130) m on the car, pitched 15° down.
pub(crate) fn in_camera_frustum(car: &Pose, point: Vec2) -> bool {
    const NEAR: f64 = 0.2;
    const FAR: f64 = 300.0;
    const HFOV: f64 = 1.13;
    const ASPECT: f64 = 480.0 / 640.0;
    let pitch = 15f64.to_radians();
    let local = car.to_local(point);
    // Camera frame: x forward (pitched down), y left, z up.
    let (dx, dy, dz) = (local.x - 0.145, local.y, -0.130);
    let (sp, cp) = pitch.sin_cos();
    let x = dx * cp - dz * sp;
    let z = dx * sp + dz * cp;
    let y = dy;
    if !(NEAR..=FAR).contains(&x) {
        return false;
    }
    let th = (HFOV * 0.5).tan();
    let tv = th * ASPECT;
    y.abs() <= x * th && z.abs() <= x * tv
}

/// A seed for env `index` that differs in every bit pattern from its neighbours'
/// (SplitMix64 finaliser over seed and index).
pub(crate) fn mix_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
