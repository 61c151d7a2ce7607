//! The environment configuration: one typed struct, loadable from TOML.
//!
//! Field names are the snake_case forms of the DeepRacer / GT `track_config` keys, and the
//! upper-case keys themselves are accepted as aliases, so a user can paste
//! `NUMBER_OF_OBSTACLES = 6` from their `environment_params.yaml`:
//!
//! | field | simapp / GT key | default |
//! |---|---|---|
//! | `world_name` | `WORLD_NAME` | `reInvent2019_wide` (or a path to a `.npy`/`.csv`) |
//! | `extra_world_names` | DRfC's per-worker `DR_WORLD_NAME` (`DR_TRAIN_MULTI_CONFIG`) | [] (more tracks for a vector env's envs, see below) |
//! | `reverse_dir` | `REVERSE_DIR` | false (direction of the first episode) |
//! | `change_start_position` | `CHANGE_START_POSITION` | true (training) |
//! | `alternate_driving_direction` | `ALTERNATE_DRIVING_DIRECTION` | true (training) |
//! | `round_robin_advance_dist` | `ROUND_ROBIN_ADVANCE_DIST` | 0.05 (fraction of a lap) |
//! | `start_position` | `START_POSITION` | 0.0 (fraction of a lap) |
//! | `number_of_obstacles` | `NUMBER_OF_OBSTACLES` | 0 |
//! | `randomize_obstacle_locations` | `RANDOMIZE_OBSTACLE_LOCATIONS` | true |
//! | `object_positions` | `OBJECT_POSITIONS` | [] (`"fraction,lane"`, lane 1 inner / −1 outer) |
//! | `min_distance_between_obstacles` | `MIN_DISTANCE_BETWEEN_OBSTACLES` | 2.0 m |
//! | `number_of_bot_cars` | `NUMBER_OF_BOT_CARS` | 0 |
//! | `bot_car_speed` | `BOT_CAR_SPEED` | 0.2 m/s |
//! | `randomize_bot_car_locations` | `RANDOMIZE_BOT_CAR_LOCATIONS` | true |
//! | `min_distance_between_bot_cars` | `MIN_DISTANCE_BETWEEN_BOT_CARS` | 2.0 m |
//! | `is_lane_change` | `IS_LANE_CHANGE` | false |
//! | `lower_lane_change_time` | `LOWER_LANE_CHANGE_TIME` | 3.0 s |
//! | `upper_lane_change_time` | `UPPER_LANE_CHANGE_TIME` | 5.0 s |
//! | `lane_change_distance` | `LANE_CHANGE_DISTANCE` | 1.0 m |
//! | `penalty_seconds` | `PENALTY_SECONDS` | 2.0 s (a bot's pause after hitting the car) |
//! | `number_of_reverse_counts` | `NUMBER_OF_REVERSE_COUNTS` | 15 |
//! | `sensor` | model_metadata `sensor` | `["STEREO_CAMERAS", "LIDAR"]` (`[]`: no observation, for benchmarks and reward debugging) |
//! | `action_space` | model_metadata `action_space` | the paper's 5 actions |
//!
//! racer's own options (no simapp key): `max_steps` (100 000), `immobilized_steps` (15),
//! `immobilized_distance` (0.0003 m), `step_seconds` (1/15), `sanitize_waypoints` (true),
//! `reward_function` (`time_trial`), and the `[car]`, `[lidar]`, `[camera]` and
//! `[randomization]` tables (the last all off by default; see [`crate::RandomizationConfig`]).
//! `[car] model` is `"kinematic"` (default: no slip) or `"dynamic"` (tyre slip and a grip
//! limit, with the keys `mass`, `yaw_inertia`, `cg_x`, `friction`, `cornering_stiffness`,
//! `drive_slip_stiffness`, `dynamic_substeps`; see `car/dynamic.rs`).

use crate::action::ActionSpace;
use crate::camera::{CameraConfig, CameraKind};
use crate::car::{CarModel, CarParams, DynamicParams};
pub use crate::error::ConfigError;
use crate::lidar::{LidarLayout, LidarParams};
use crate::objects::{BotParams, Lane, ObstacleParams};
pub use crate::randomization::RandomizationConfig;
use crate::reward::{is_reward_file, REWARD_FUNCTIONS};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Most obstacles (`number_of_obstacles` or `object_positions` entries) a config may ask for.
pub const MAX_OBSTACLES: usize = 50;
/// Most bot cars a config may ask for.
pub const MAX_BOT_CARS: usize = 20;
/// Largest config file [`EnvConfig::from_toml_file`] reads: configs are a few kB, and a
/// path to the wrong file (a log, a device) should fail fast instead of filling memory.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

fn bad(field: &str, message: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.to_string(),
        message: message.into(),
    }
}

/// A sensor, by its model_metadata name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
pub enum Sensor {
    #[serde(rename = "STEREO_CAMERAS")]
    StereoCameras,
    #[serde(rename = "FRONT_FACING_CAMERA")]
    FrontFacingCamera,
    #[serde(rename = "LIDAR")]
    Lidar,
    #[serde(rename = "SECTOR_LIDAR")]
    SectorLidar,
}

impl Sensor {
    pub fn name(self) -> &'static str {
        match self {
            Sensor::StereoCameras => "STEREO_CAMERAS",
            Sensor::FrontFacingCamera => "FRONT_FACING_CAMERA",
            Sensor::Lidar => "LIDAR",
            Sensor::SectorLidar => "SECTOR_LIDAR",
        }
    }
}

/// An `OBJECT_POSITIONS` entry: `"0.25,1"` (GT form) or `[0.25, 1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ObjectPosition {
    Text(String),
    Pair(f64, i32),
}

impl ObjectPosition {
    fn parse(&self) -> Result<(f64, Lane), String> {
        let (f, lane) = match self {
            ObjectPosition::Pair(f, l) => (*f, *l),
            ObjectPosition::Text(s) => {
                let mut it = s.split(',').map(str::trim);
                let f = it.next().and_then(|v| v.parse::<f64>().ok());
                let l = it.next().and_then(|v| v.parse::<i32>().ok());
                match (f, l, it.next()) {
                    (Some(f), Some(l), None) => (f, l),
                    _ => return Err(format!("{s:?} is not \"fraction,lane\" (e.g. \"0.25,1\")")),
                }
            }
        };
        if !(0.0..1.0).contains(&f) {
            return Err(format!("fraction {f} is outside [0, 1)"));
        }
        let lane = match lane {
            1 => Lane::Inner,
            -1 => Lane::Outer,
            other => return Err(format!("lane {other} must be 1 (inner) or -1 (outer)")),
        };
        Ok((f, lane))
    }
}

/// `[car]`: the car model (see [`CarParams`] and [`DynamicParams`] for the sources of the
/// defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CarConfig {
    /// `"kinematic"` (default: no slip, the simapp-faithful fast model) or `"dynamic"`
    /// (single-track model with tyre slip and a grip limit: the car can slide).
    pub model: CarModel,
    /// Speed response time constant, s (0 = instant, like the simapp v6 controllers).
    /// Unset, it depends on the model (see [`CarModel::default_speed_time_constant`]):
    /// 0.1 s for the kinematic car, 0 for the dynamic one, whose grip sets its acceleration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_time_constant: Option<f64>,
    /// Steering response time constant, s.
    pub steering_time_constant: f64,
    /// Integration sub-steps per control step (kinematic model).
    pub substeps: u32,
    pub min_speed: f64,
    pub max_speed: f64,
    pub max_steering_deg: f64,
    /// Dynamic model: total mass, kg (URDF links: 6.86).
    pub mass: f64,
    /// Dynamic model: yaw moment of inertia about the CG, kg·m² (URDF links: 0.085).
    pub yaw_inertia: f64,
    /// Dynamic model: CG x in base_link, m (URDF links: −0.00087).
    pub cg_x: f64,
    /// Dynamic model: tyre friction coefficient μ (default 0.8, calibrated to the simapp's
    /// sim-traces; its URDF says 0.5).
    pub friction: f64,
    /// Dynamic model: cornering stiffness per unit load, 1/rad (default 5).
    pub cornering_stiffness: f64,
    /// Dynamic model: longitudinal slip stiffness per unit load of the locked 4-wheel drive
    /// (default 3.5, calibrated; 0 = no locked-drive yaw moment).
    pub drive_slip_stiffness: f64,
    /// Dynamic model: integration sub-steps per control step (default 16).
    pub dynamic_substeps: u32,
}

impl Default for CarConfig {
    fn default() -> Self {
        let p = CarParams::default();
        let d = &p.dynamics;
        CarConfig {
            model: p.model,
            speed_time_constant: None,
            steering_time_constant: p.steering_time_constant,
            substeps: p.substeps,
            min_speed: p.min_speed,
            max_speed: p.max_speed,
            max_steering_deg: p.max_steering_deg,
            mass: d.mass,
            yaw_inertia: d.yaw_inertia,
            cg_x: d.cg_x,
            friction: d.friction,
            cornering_stiffness: d.cornering_stiffness,
            drive_slip_stiffness: d.drive_slip_stiffness,
            dynamic_substeps: d.substeps,
        }
    }
}

/// `[lidar]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// `uniform360` (GT handout: beam i at (i − 0.5)·5.625°) or `simapp300` (±150° sensor
    /// mounted backwards: a 60° gap straight ahead).
    pub layout: String,
    pub min_range: f64,
    /// Readings are clipped to this (1.0 m as in GT/the paper; the simapp's sensor reaches 12 m).
    pub max_range: f64,
    /// Gaussian noise σ in metres (the simapp's sensor: 0.01). Default 0.
    pub noise_std: f64,
    /// SECTOR_LIDAR clipping distance (`SECTOR_LIDAR_CLIPPING_DIST`), m.
    pub sector_clip: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            layout: "uniform360".into(),
            min_range: 0.15,
            max_range: 1.0,
            noise_std: 0.0,
            sector_clip: 0.5,
        }
    }
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraTomlConfig {
    pub width: usize,
    pub height: usize,
    /// Horizontal field of view, radians (Gazebo camera: 1.13).
    pub hfov: f64,
    /// Downward pitch, degrees (zed_camera_joint: 15°).
    pub pitch_deg: f64,
}

impl Default for CameraTomlConfig {
    fn default() -> Self {
        CameraTomlConfig {
            width: 160,
            height: 120,
            hfov: 1.13,
            pitch_deg: 15.0,
        }
    }
}

/// The whole environment configuration. See the module docs for the key mapping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    #[serde(alias = "WORLD_NAME")]
    pub world_name: String,
    /// More tracks to train on at once, as DRfC's multi-worker training puts each
    /// RoboMaker worker on its own `DR_WORLD_NAME`: a vector env of N envs splits them into
    /// contiguous blocks over `[world_name, extra_world_names...]` (env i drives track
    /// `i·k/N` of the k), so each track gets N/k envs and, with
    /// `alternate_driving_direction`, both directions when N/k ≥ 2. A single env, and
    /// everything that is not a training vector env (evaluation, races, videos), drives
    /// `world_name` alone.
    pub extra_world_names: Vec<String>,
    #[serde(alias = "REVERSE_DIR")]
    pub reverse_dir: bool,
    #[serde(alias = "CHANGE_START_POSITION")]
    pub change_start_position: bool,
    #[serde(alias = "ALTERNATE_DRIVING_DIRECTION")]
    pub alternate_driving_direction: bool,
    #[serde(alias = "ROUND_ROBIN_ADVANCE_DIST")]
    pub round_robin_advance_dist: f64,
    #[serde(alias = "START_POSITION")]
    pub start_position: f64,
    #[serde(alias = "NUMBER_OF_OBSTACLES")]
    pub number_of_obstacles: usize,
    #[serde(alias = "RANDOMIZE_OBSTACLE_LOCATIONS")]
    pub randomize_obstacle_locations: bool,
    #[serde(alias = "OBJECT_POSITIONS")]
    pub object_positions: Vec<ObjectPosition>,
    #[serde(alias = "MIN_DISTANCE_BETWEEN_OBSTACLES")]
    pub min_distance_between_obstacles: f64,
    #[serde(alias = "NUMBER_OF_BOT_CARS")]
    pub number_of_bot_cars: usize,
    #[serde(alias = "BOT_CAR_SPEED")]
    pub bot_car_speed: f64,
    #[serde(alias = "RANDOMIZE_BOT_CAR_LOCATIONS")]
    pub randomize_bot_car_locations: bool,
    #[serde(alias = "MIN_DISTANCE_BETWEEN_BOT_CARS")]
    pub min_distance_between_bot_cars: f64,
    #[serde(alias = "IS_LANE_CHANGE")]
    pub is_lane_change: bool,
    #[serde(alias = "LOWER_LANE_CHANGE_TIME")]
    pub lower_lane_change_time: f64,
    #[serde(alias = "UPPER_LANE_CHANGE_TIME")]
    pub upper_lane_change_time: f64,
    #[serde(alias = "LANE_CHANGE_DISTANCE")]
    pub lane_change_distance: f64,
    #[serde(alias = "PENALTY_SECONDS")]
    pub penalty_seconds: f64,
    #[serde(alias = "NUMBER_OF_REVERSE_COUNTS")]
    pub number_of_reverse_counts: u32,
    /// Episode step cap (truncation).
    pub max_steps: u64,
    /// Consecutive near-still steps before the episode is truncated as immobilised.
    pub immobilized_steps: u32,
    /// Largest per-step model-point displacement that counts as still, m.
    pub immobilized_distance: f64,
    /// Simulated seconds per control step (the cameras' 15 Hz).
    pub step_seconds: f64,
    /// Drop duplicate centre points as simapp ≥ v6.0.5 does.
    pub sanitize_waypoints: bool,
    /// One of [`REWARD_FUNCTIONS`], or a Python file defining the AWS
    /// `reward_function(params)` (a path ending in `.py`; relative paths in a TOML file are
    /// resolved against that file's folder).
    pub reward_function: String,
    /// Seconds one call of a Python reward function may take before the run stops with an
    /// error (a console reward function takes microseconds; 1 s per step would make a
    /// training run take days). Built-in rewards ignore it.
    pub reward_time_limit: f64,
    #[serde(alias = "SENSOR")]
    pub sensor: Vec<Sensor>,
    pub action_space: ActionSpace,
    pub car: CarConfig,
    pub lidar: LidarConfig,
    pub camera: CameraTomlConfig,
    /// Per-episode domain randomisation; every key off by default.
    pub randomization: RandomizationConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        let bots = BotParams::default();
        EnvConfig {
            world_name: "reInvent2019_wide".into(),
            extra_world_names: Vec::new(),
            reverse_dir: false,
            change_start_position: true,
            alternate_driving_direction: true,
            round_robin_advance_dist: 0.05,
            start_position: 0.0,
            number_of_obstacles: 0,
            randomize_obstacle_locations: true,
            object_positions: Vec::new(),
            min_distance_between_obstacles: 2.0,
            number_of_bot_cars: 0,
            bot_car_speed: bots.speed,
            randomize_bot_car_locations: bots.randomize,
            min_distance_between_bot_cars: bots.min_distance,
            is_lane_change: bots.lane_change,
            lower_lane_change_time: bots.lower_lane_change_time,
            upper_lane_change_time: bots.upper_lane_change_time,
            lane_change_distance: bots.lane_change_distance,
            penalty_seconds: bots.penalty_seconds,
            number_of_reverse_counts: 15,
            max_steps: 100_000,
            immobilized_steps: 15,
            immobilized_distance: 0.0003,
            step_seconds: 1.0 / 15.0,
            sanitize_waypoints: true,
            reward_function: "time_trial".into(),
            reward_time_limit: 0.5,
            sensor: vec![Sensor::StereoCameras, Sensor::Lidar],
            action_space: ActionSpace::default(),
            car: CarConfig::default(),
            lidar: LidarConfig::default(),
            camera: CameraTomlConfig::default(),
            randomization: RandomizationConfig::default(),
        }
    }
}

impl EnvConfig {
    /// Reads a TOML file holding just the environment table's keys.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        use std::io::Read;
        let file = path.display().to_string();
        let io = |source| ConfigError::Io {
            file: file.clone(),
            source,
        };
        let parse = |message: &str| ConfigError::Parse {
            file: file.clone(),
            message: message.to_string(),
        };
        // Devices and pipes never end (opening a pipe blocks), so look before opening.
        if !std::fs::metadata(path).map_err(io)?.is_file() {
            return Err(parse("not a regular file"));
        }
        let f = std::fs::File::open(path).map_err(io)?;
        let mut bytes = Vec::new();
        f.take(MAX_CONFIG_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
        if bytes.len() as u64 > MAX_CONFIG_BYTES {
            return Err(parse(&format!(
                "larger than {} kB; an environment config is a few kB of TOML",
                MAX_CONFIG_BYTES >> 10
            )));
        }
        let text = String::from_utf8(bytes).map_err(|_| parse("not UTF-8 text"))?;
        let mut cfg = Self::from_toml_str(&text, &file)?;
        cfg.resolve_reward_path(path.parent().unwrap_or(Path::new("")));
        Ok(cfg)
    }

    /// Makes a relative reward-file path absolute against `dir` (the folder of the file
    /// that named it), so the config means the same file from any working directory.
    pub fn resolve_reward_path(&mut self, dir: &Path) {
        if is_reward_file(&self.reward_function) && Path::new(&self.reward_function).is_relative() {
            let joined = dir.join(&self.reward_function);
            let abs = std::path::absolute(&joined).unwrap_or(joined);
            self.reward_function = abs.display().to_string();
        }
    }

    /// Parses TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let cfg: EnvConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|e| match e {
            ConfigError::Invalid { field, message } => ConfigError::Parse {
                file: file.to_string(),
                message: format!("invalid value for `{field}`: {message}"),
            },
            other => other,
        })?;
        Ok(cfg)
    }

    /// The DeepRacer `model_metadata.json` fields of a model trained in this env (sensors,
    /// action space, algorithm): what racer stores in every checkpoint and `racer export`
    /// writes for the car.
    pub fn model_metadata(&self) -> serde_json::Value {
        let sensor: Vec<&str> = self.sensor.iter().map(|s| s.name()).collect();
        serde_json::json!({
            "action_space": self.action_space,
            "sensor": sensor,
            "neural_network": "DEEP_CONVOLUTIONAL_NETWORK_SHALLOW",
            "training_algorithm": "clipped_ppo",
            "action_space_type": self.action_space.type_name(),
            "version": "5",
        })
    }

    /// Checks every value that has an impossible range. Track existence is checked when
    /// the environment is built (it needs the file).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.world_name.trim().is_empty() {
            return Err(bad("world_name", "must name a built-in track or a .npy/.csv file"));
        }
        for (i, name) in self.extra_world_names.iter().enumerate() {
            let field = format!("extra_world_names[{i}]");
            if name.trim().is_empty() {
                return Err(bad(&field, "must name a built-in track or a .npy/.csv file"));
            }
            if *name == self.world_name || self.extra_world_names[..i].contains(name) {
                return Err(bad(
                    &field,
                    format!("{name:?} is listed twice: expected each track once"),
                ));
            }
        }
        let fraction = |field: &str, v: f64| {
            if (0.0..1.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, format!("{v} must be a fraction of a lap in [0, 1)")))
            }
        };
        fraction("round_robin_advance_dist", self.round_robin_advance_dist)?;
        fraction("start_position", self.start_position)?;
        let non_negative = [
            ("min_distance_between_obstacles", self.min_distance_between_obstacles),
            ("bot_car_speed", self.bot_car_speed),
            ("min_distance_between_bot_cars", self.min_distance_between_bot_cars),
            ("lower_lane_change_time", self.lower_lane_change_time),
            ("upper_lane_change_time", self.upper_lane_change_time),
            ("penalty_seconds", self.penalty_seconds),
            ("immobilized_distance", self.immobilized_distance),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, format!("{v} must be a finite number ≥ 0")));
            }
        }
        if !(self.lane_change_distance.is_finite() && self.lane_change_distance > 0.0) {
            return Err(bad("lane_change_distance", "must be > 0 metres"));
        }
        if self.lower_lane_change_time > self.upper_lane_change_time {
            return Err(bad(
                "lower_lane_change_time",
                format!(
                    "{} is above upper_lane_change_time {}",
                    self.lower_lane_change_time, self.upper_lane_change_time
                ),
            ));
        }
        if self.number_of_obstacles > MAX_OBSTACLES {
            return Err(bad(
                "number_of_obstacles",
                format!(
                    "{} is more than the {MAX_OBSTACLES} obstacles that fit on a DeepRacer track",
                    self.number_of_obstacles
                ),
            ));
        }
        if self.number_of_bot_cars > MAX_BOT_CARS {
            return Err(bad(
                "number_of_bot_cars",
                format!(
                    "{} is more than the {MAX_BOT_CARS} bot cars that fit on a DeepRacer track",
                    self.number_of_bot_cars
                ),
            ));
        }
        // The positions replace the count, so they need the same bound.
        if self.object_positions.len() > MAX_OBSTACLES {
            return Err(bad(
                "object_positions",
                format!(
                    "{} entries; at most {MAX_OBSTACLES} obstacles fit on a DeepRacer track",
                    self.object_positions.len()
                ),
            ));
        }
        for (i, p) in self.object_positions.iter().enumerate() {
            p.parse().map_err(|m| bad(&format!("object_positions[{i}]"), m))?;
        }
        // Positive, and small enough to be a `Duration` (every env turns it into one).
        if !(self.reward_time_limit > 0.0 && std::time::Duration::try_from_secs_f64(self.reward_time_limit).is_ok()) {
            return Err(bad(
                "reward_time_limit",
                format!(
                    "{} must be a positive number of seconds, at most about 1.8e19",
                    self.reward_time_limit
                ),
            ));
        }
        if self.max_steps == 0 {
            return Err(bad("max_steps", "must be ≥ 1"));
        }
        if self.number_of_reverse_counts == 0 || self.immobilized_steps == 0 {
            return Err(bad("number_of_reverse_counts / immobilized_steps", "must be ≥ 1"));
        }
        if !(self.step_seconds.is_finite() && self.step_seconds > 0.0 && self.step_seconds <= 1.0) {
            return Err(bad("step_seconds", format!("{} must be in (0, 1]", self.step_seconds)));
        }
        if !REWARD_FUNCTIONS.contains(&self.reward_function.as_str()) && !is_reward_file(&self.reward_function) {
            return Err(bad(
                "reward_function",
                format!(
                    "{:?} is not one of {} nor a Python file (a path ending in .py)",
                    self.reward_function,
                    REWARD_FUNCTIONS.join(", ")
                ),
            ));
        }
        self.validate_sensors()?;
        self.action_space.validate().map_err(|m| bad("action_space", m))?;
        self.car_params().validate().map_err(|m| bad("car", m))?;
        self.lidar_params()?.validate().map_err(|m| bad("lidar", m))?;
        if !(self.lidar.sector_clip.is_finite() && self.lidar.sector_clip > 0.0) {
            return Err(bad("lidar.sector_clip", "must be > 0 metres"));
        }
        if let Some(cam) = self.camera_config() {
            cam.validate().map_err(|m| bad("camera", m))?;
        }
        self.randomization.validate(self.camera_config().as_ref())?;
        self.obstacle_params()?.validate().map_err(|m| bad("obstacles", m))?;
        self.bot_params().validate().map_err(|m| bad("bot cars", m))?;
        Ok(())
    }

    fn validate_sensors(&self) -> Result<(), ConfigError> {
        let mut s = self.sensor.clone();
        s.sort();
        let len = s.len();
        s.dedup();
        if s.len() != len {
            return Err(bad("sensor", "lists a sensor twice"));
        }
        if s.contains(&Sensor::StereoCameras) && s.contains(&Sensor::FrontFacingCamera) {
            return Err(bad(
                "sensor",
                "STEREO_CAMERAS and FRONT_FACING_CAMERA cannot be used together",
            ));
        }
        if s.contains(&Sensor::Lidar) && s.contains(&Sensor::SectorLidar) {
            return Err(bad("sensor", "LIDAR and SECTOR_LIDAR cannot be used together"));
        }
        Ok(())
    }

    pub fn car_params(&self) -> CarParams {
        CarParams {
            speed_time_constant: self
                .car
                .speed_time_constant
                .unwrap_or(self.car.model.default_speed_time_constant()),
            steering_time_constant: self.car.steering_time_constant,
            substeps: self.car.substeps,
            min_speed: self.car.min_speed,
            max_speed: self.car.max_speed,
            max_steering_deg: self.car.max_steering_deg,
            model: self.car.model,
            dynamics: DynamicParams {
                mass: self.car.mass,
                yaw_inertia: self.car.yaw_inertia,
                cg_x: self.car.cg_x,
                friction: self.car.friction,
                cornering_stiffness: self.car.cornering_stiffness,
                drive_slip_stiffness: self.car.drive_slip_stiffness,
                substeps: self.car.dynamic_substeps,
            },
            ..CarParams::default()
        }
    }

    pub fn lidar_params(&self) -> Result<LidarParams, ConfigError> {
        let layout = match self.lidar.layout.as_str() {
            "uniform360" => LidarLayout::Uniform360,
            "simapp300" => LidarLayout::Simapp300,
            other => {
                return Err(bad(
                    "lidar.layout",
                    format!("{other:?}; expected \"uniform360\" or \"simapp300\""),
                ))
            }
        };
        Ok(LidarParams {
            layout,
            min_range: self.lidar.min_range,
            max_range: self.lidar.max_range,
            noise_std: self.lidar.noise_std,
            ..LidarParams::default()
        })
    }

    /// The camera, if a camera sensor is configured.
    pub fn camera_config(&self) -> Option<CameraConfig> {
        let kind = if self.sensor.contains(&Sensor::StereoCameras) {
            CameraKind::Stereo
        } else if self.sensor.contains(&Sensor::FrontFacingCamera) {
            CameraKind::Front
        } else {
            return None;
        };
        Some(CameraConfig {
            kind,
            width: self.camera.width,
            height: self.camera.height,
            hfov: self.camera.hfov,
            pitch: self.camera.pitch_deg.to_radians(),
            ..CameraConfig::default()
        })
    }

    pub fn obstacle_params(&self) -> Result<ObstacleParams, ConfigError> {
        let positions = self
            .object_positions
            .iter()
            .enumerate()
            .map(|(i, p)| p.parse().map_err(|m| bad(&format!("object_positions[{i}]"), m)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ObstacleParams {
            count: self.number_of_obstacles,
            randomize: self.randomize_obstacle_locations,
            positions,
            min_distance: self.min_distance_between_obstacles,
        })
    }

    pub fn bot_params(&self) -> BotParams {
        BotParams {
            count: self.number_of_bot_cars,
            speed: self.bot_car_speed,
            randomize: self.randomize_bot_car_locations,
            min_distance: self.min_distance_between_bot_cars,
            lane_change: self.is_lane_change,
            lower_lane_change_time: self.lower_lane_change_time,
            upper_lane_change_time: self.upper_lane_change_time,
            lane_change_distance: self.lane_change_distance,
            penalty_seconds: self.penalty_seconds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = EnvConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        let back = EnvConfig::from_toml_str(&text, "rt.toml").unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn a_car_model_key_alone_builds_that_models_default_car() {
        for model in [CarModel::Kinematic, CarModel::Dynamic] {
            let text = format!("[car]\nmodel = \"{}\"\n", model.name());
            let c = EnvConfig::from_toml_str(&text, "car.toml").unwrap();
            assert_eq!(c.car_params(), CarParams::for_model(model), "{model:?}");
        }
        assert_eq!(CarParams::for_model(CarModel::Dynamic).speed_time_constant, 0.0);
        assert_eq!(CarParams::for_model(CarModel::Kinematic), CarParams::default());
    }

    #[test]
    fn gt_keys_are_accepted() {
        let text = r#"
WORLD_NAME = "Vegas_track"
NUMBER_OF_OBSTACLES = 6
OBJECT_POSITIONS = ["0.25,1", "0.5,-1"]
BOT_CAR_SPEED = 0.5
IS_LANE_CHANGE = true
sensor = ["FRONT_FACING_CAMERA", "LIDAR"]
action_space = { steering_angle = { low = -30.0, high = 30.0 }, speed = { low = 0.5, high = 2.0 } }
[car]
speed_time_constant = 0.0
"#;
        let c = EnvConfig::from_toml_str(text, "gt.toml").unwrap();
        assert_eq!(c.world_name, "Vegas_track");
        assert_eq!(c.number_of_obstacles, 6);
        assert_eq!(
            c.obstacle_params().unwrap().positions,
            vec![(0.25, Lane::Inner), (0.5, Lane::Outer)]
        );
        assert_eq!(c.bot_params().speed, 0.5);
        assert_eq!(c.camera_config().unwrap().kind, CameraKind::Front);
        assert_eq!(c.action_space.type_name(), "continuous");
        assert_eq!(c.car_params().speed_time_constant, 0.0);
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            ("NUMBER_OF_OBSTACLE = 6", "NUMBER_OF_OBSTACLE"),
            ("number_of_obstacles = -1", "number_of_obstacles"),
            ("bot_car_speed = -0.2", "bot_car_speed"),
            ("reward_function = \"fast\"", "reward_function"),
            ("OBJECT_POSITIONS = [\"0.3,2\"]", "object_positions[0]"),
            ("OBJECT_POSITIONS = [\"1.5,1\"]", "object_positions[0]"),
            ("sensor = [\"STEREO_CAMERAS\", \"FRONT_FACING_CAMERA\"]", "sensor"),
            ("sensor = [\"RADAR\"]", "sensor"),
            ("lower_lane_change_time = 9.0", "lower_lane_change_time"),
            ("action_space = []", "action_space"),
            ("max_steps = 0", "max_steps"),
            ("reward_time_limit = 1e30", "reward_time_limit"),
            ("[car]\nsubsteps = 0", "car"),
            ("[lidar]\nlayout = \"spiral\"", "lidar.layout"),
            ("start_position = 1.0", "start_position"),
            ("NUMBER_OF_OBSTACLES = 51", "number_of_obstacles"),
            ("number_of_bot_cars = 21", "number_of_bot_cars"),
            ("number_of_obstacles = 18446744073709551616", "number_of_obstacles"),
            ("bot_car_speed = nan", "bot_car_speed"),
            ("bot_car_speed = inf", "bot_car_speed"),
            ("BOT_CAR_SPEED = -inf", "bot_car_speed"),
            ("[camera]\nwidth = 100000", "camera"),
            ("[camera]\nheight = 0", "camera"),
            ("[camera]\nhfov = nan", "camera"),
            ("[lidar]\nmin_range = 2.0\nmax_range = 1.0", "lidar"),
            ("[lidar]\nmax_range = inf", "lidar"),
            ("step_seconds = 0.0", "step_seconds"),
            ("immobilized_steps = 0", "immobilized_steps"),
            ("[car]\nmax_speed = nan", "car"),
            ("[car]\nmodel = \"drift\"", "model"),
            ("[car]\nmodel = 1", "model"),
            ("[car]\nfriction = 0.0", "friction"),
            ("[car]\nmass = -1.0", "mass"),
            ("[car]\nyaw_inertia = inf", "yaw_inertia"),
            ("[car]\ncg_x = 0.5", "cg_x"),
            ("[car]\ncornering_stiffness = nan", "cornering_stiffness"),
            ("[car]\ndrive_slip_stiffness = -1.0", "drive_slip_stiffness"),
            ("[car]\ndynamic_substeps = 0", "dynamic_substeps"),
        ];
        for (text, field) in cases {
            let e = EnvConfig::from_toml_str(text, "bad.toml").unwrap_err().to_string();
            assert!(e.contains("bad.toml") && e.contains(field), "{text}: {e}");
        }
    }

    #[test]
    fn object_position_lists_are_bounded() {
        let list = vec!["\"0.5,1\""; MAX_OBSTACLES + 1].join(", ");
        let e = EnvConfig::from_toml_str(&format!("OBJECT_POSITIONS = [{list}]"), "many.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("many.toml") && e.contains("object_positions") && e.contains("51 entries"),
            "{e}"
        );
    }

    #[test]
    fn config_files_that_are_not_configs_fail_fast() {
        let e = EnvConfig::from_toml_file(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/dev/zero") && e.contains("not a regular file"), "{e}");
        let path = std::env::temp_dir().join(format!("racer-config-{}.toml", std::process::id()));
        std::fs::write(&path, vec![b'#'; MAX_CONFIG_BYTES as usize + 1]).unwrap();
        let e = EnvConfig::from_toml_file(&path).unwrap_err().to_string();
        std::fs::remove_file(&path).unwrap();
        assert!(e.contains("racer-config") && e.contains("larger than 1024 kB"), "{e}");
    }

    #[test]
    fn car_model_key() {
        // `model = "kinematic"` is the default car, and it drives exactly as the default does.
        let c = EnvConfig::from_toml_str("[car]\nmodel = \"kinematic\"", "k.toml").unwrap();
        assert_eq!(c.car, CarConfig::default());
        assert_eq!(c.car_params(), CarParams::default());
        let drive = |p: &CarParams| {
            let mut s = crate::car::CarState::at_rest(crate::geometry::Pose::new(0.5, -1.0, 2.0));
            let mut poses = Vec::new();
            for k in 0..200 {
                let (steer, speed) = p.clip_command(40.0 * (0.13 * k as f64).cos(), 0.2 * (k % 25) as f64);
                s.advance(p, steer, speed, 1.0 / 15.0);
                poses.push([s.pose.pos.x, s.pose.pos.y, s.pose.yaw].map(f64::to_bits));
            }
            poses
        };
        assert_eq!(drive(&c.car_params()), drive(&CarParams::default()));

        let text = "[car]\nmodel = \"dynamic\"\nfriction = 0.8\ncornering_stiffness = 8.0\ndynamic_substeps = 8";
        let d = EnvConfig::from_toml_str(text, "d.toml").unwrap();
        let p = d.car_params();
        assert_eq!(p.model, CarModel::Dynamic);
        assert_eq!(
            (p.dynamics.friction, p.dynamics.cornering_stiffness, p.dynamics.substeps),
            (0.8, 8.0, 8)
        );
        assert_eq!(p.dynamics.mass, DynamicParams::default().mass);
        assert_ne!(drive(&p), drive(&CarParams::default()));
        let back = EnvConfig::from_toml_str(&toml::to_string(&d).unwrap(), "rt.toml").unwrap();
        assert_eq!(back, d);

        let e = EnvConfig::from_toml_str("[car]\nmodel = \"Dynamic\"", "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.toml") && e.contains("model") && e.contains("\"kinematic\", \"dynamic\""),
            "{e}"
        );
    }
}
