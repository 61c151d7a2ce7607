//! # racer-sim
//!
//! A headless, deterministic, vectorised re-implementation of the AWS DeepRacer simulator:
//! tracks, the car, stereo cameras, LiDAR, obstacles, bot cars, the episode rules and the
//! AWS reward parameters. No neural-network dependency: learners talk to it through
//! [`vector::VectorEnv`].
//!
//! The public modules are namespaces a user reaches into: [`geometry`] (planar vectors,
//! poses, oriented rectangles), [`track`] (track files, the centreline, border and lane
//! lines, the simapp's queries), [`car`] (dimensions, actuator lag, the kinematic and dynamic
//! models, the [`car::Command`]), [`camera`] and [`lidar`] (the sensors), [`objects`] (boxes
//! and bot cars), [`action`] (`model_metadata.json` action spaces), [`config`] (the
//! [`EnvConfig`] TOML), [`reward`] (reward functions and the provider of reward files),
//! [`scenario`] (the race types, their names once, and how an agent's config becomes an
//! evaluation or a race env) and [`trace`] (sim-trace rows).
//!
//! The rest is reached through the names re-exported here:
//! - the environment: [`EnvShared`] (what all envs of a config share) and [`RacerEnv`] (one
//!   env's episode rules), with [`EpisodeStatus`], [`RewardParams`] (the AWS reward
//!   parameters) and what `[randomization]` drew ([`EpisodeRandomization`]);
//! - the vector interface learners consume ([`VectorEnv`], [`ObsSpec`], [`ObsBatch`],
//!   [`Actions`], [`StepBatch`]) and its implementation, [`VecEnv`] (N envs on a thread pool,
//!   with [`EnvTap`]s that see one env's steps);
//! - the one episode runner, [`run_episodes`], with the [`Driver`] and [`Observer`] it takes,
//!   and the scripted [`PurePursuit`] driver.
pub mod action;
pub mod camera;
pub mod car;
pub mod config;
pub mod geometry;
pub mod lidar;
pub mod objects;
pub mod reward;
pub mod scenario;
pub mod trace;
pub mod track;

mod driver;
mod env;
mod episode;
mod episodes;
mod error;
mod params;
mod randomization;
mod scene;
mod vec_env;
mod vector;

pub use config::EnvConfig;
pub use driver::{drive_episode, fastest_lapping_speed, EpisodeEnd, PurePursuit, PursuitDriver};
pub use env::{EnvBuildError, EnvShared, RacerEnv, StepOutcome, TrackWidthClamp, MAX_ABS_REWARD};
pub use episode::EpisodeStatus;
pub use episodes::{run_episodes, AtEpisodeEnd, Driver, EpisodePlan, Observer, ObserverError, RunError};
pub use error::ConfigError;
pub use params::RewardParams;
pub use randomization::{EpisodeRandomization, RandomizationConfig, MAX_VARIANTS};
pub use scenario::{EvalProtocol, RaceType, Venue};
pub use scene::{ObjectKind, SceneObject};
pub use vec_env::{EnvObs, EnvTap, VecEnv};
pub use vector::{
    check_action_batch, check_spaces_fit, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsDtype, ObsPart,
    ObsSpec, StepBatch, VectorEnv,
};
