//! # racer-sim
//!
//! A headless, deterministic, vectorised re-implementation of the AWS DeepRacer simulator:
//! tracks, the car, stereo cameras, LiDAR, obstacles, bot cars, the episode rules and the
//! AWS reward parameters. No neural-network dependency: learners talk to it through
//! [`vector::VectorEnv`].
//!
//! Module map (each file has one job):
//! - [`geometry`]: planar vectors, poses, oriented rectangles, ray casts.
//! - [`track`]: track files, the centreline/border/lane lines and the simapp's queries.
//! - [`scene`]: the objects on the track, as the sensors see them.
//! - [`objects`]: obstacle boxes and bot cars: placement, bot motion, collisions with the agent.
//! - [`lidar`]: the LiDAR beam layout, exact ray casts against the objects, sector LiDAR.
//! - [`camera`]: the stereo / front RGB camera images (floor texture, mip-mapping, boxes).
//! - [`car`]: car dimensions, actuator lag, the kinematic bicycle (default) and the
//!   dynamic single-track model with tyre slip (`[car] model = "dynamic"`).
//! - [`action`]: `model_metadata.json` action spaces and action decoding.
//! - [`params`]: the AWS reward-function parameters and the progress formula.
//! - [`reward`]: reward functions over the parameters (the paper's three), by name.
//! - [`episode`]: episode statuses and terminated/truncated.
//! - [`randomization`]: per-episode domain randomisation (`[randomization]`; off by default).
//! - [`vector`]: the vectorised environment interface learners consume.
//! - [`vec_env`]: N racer envs stepped in parallel ([`VecEnv`]).
//! - [`scenario`]: the race types (their names once) and how an agent's config becomes an
//!   evaluation or a race env ([`EvalProtocol`]).
//! - [`episodes`]: the one episode runner ([`run_episodes`]) and the [`Driver`] and
//!   [`Observer`] it takes.
//!
//! Most users need only the names re-exported here.
pub mod action;
pub mod camera;
pub mod car;
pub mod config;
pub mod driver;
pub mod env;
pub mod episode;
pub mod episodes;
pub mod error;
pub mod geometry;
pub mod lidar;
pub mod objects;
pub mod params;
pub mod randomization;
pub mod reward;
pub mod scenario;
pub mod scene;
pub mod trace;
pub mod track;
pub mod vec_env;
pub mod vector;

pub use config::EnvConfig;
pub use env::{EnvBuildError, EnvShared, RacerEnv};
pub use episodes::{run_episodes, AtEpisodeEnd, Driver, EpisodePlan, Observer, RunError};
pub use scenario::{EvalProtocol, RaceType, Venue};
pub use vec_env::VecEnv;
pub use vector::{ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsSpec, StepBatch, VectorEnv};
