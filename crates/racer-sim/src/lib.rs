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
pub mod action;
pub mod car;
pub mod episode;
pub mod geometry;
pub mod params;
pub mod reward;
pub mod scene;
pub mod track;
pub mod vector;
