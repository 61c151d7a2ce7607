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
//! - [`camera`]: the stereo / front RGB camera images (floor texture, mip-mapping, boxes).
pub mod camera;
pub mod geometry;
pub mod scene;
pub mod track;
pub mod vector;
