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
pub mod geometry;
pub mod lidar;
pub mod objects;
pub mod scene;
pub mod track;
pub mod vector;
