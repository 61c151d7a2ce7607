//! `racer probe`: reward parameters for poses read from stdin.

use anyhow::{bail, Context};
use racer_sim::config::{EnvConfig, Sensor};
use racer_sim::geometry::Pose;
use racer_sim::track::MAX_COORDINATE;
use racer_sim::{EnvShared, RacerEnv};
use std::io::{BufRead, Write};

#[derive(clap::Args)]
pub struct ProbeArgs {
    #[command(flatten)]
    venue: super::TrackArgs,
}

pub fn run(args: ProbeArgs) -> anyhow::Result<()> {
    let cfg = EnvConfig {
        world_name: args.venue.track.clone(),
        reverse_dir: args.venue.reverse,
        sensor: vec![Sensor::Lidar],
        ..EnvConfig::default()
    }
    .for_evaluation();
    let shared = EnvShared::with_provider(&cfg, racer_python::PYTHON_REWARDS)
        .with_context(|| format!("loading track {}", args.venue.track))?;
    let mut env = RacerEnv::new(shared, 0, 0, 1);
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for (i, line) in stdin.lock().lines().enumerate() {
        let line = line.context("reading stdin")?;
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let pose = parse_pose(text).with_context(|| format!("stdin line {}: {text:?}", i + 1))?;
        let params = env.probe(pose);
        serde_json::to_writer(&mut out, params)?;
        writeln!(out)?;
    }
    Ok(())
}

/// `x,y,yaw_deg` (commas and/or whitespace).
fn parse_pose(text: &str) -> anyhow::Result<Pose> {
    let fields: Vec<&str> = text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .collect();
    if fields.len() != 3 {
        bail!("expected 3 numbers `x,y,yaw_deg`, found {}", fields.len());
    }
    let mut v = [0.0; 3];
    for (k, f) in fields.iter().enumerate() {
        v[k] = f.parse::<f64>().with_context(|| format!("{f:?} is not a number"))?;
        if !v[k].is_finite() {
            bail!("{f:?} is not a finite number");
        }
        // Beyond this no track exists, and distances would overflow to infinity (JSON null).
        if k < 2 && v[k].abs() > MAX_COORDINATE {
            bail!("{f:?} is beyond ±{MAX_COORDINATE} m, the largest coordinate a track may have");
        }
    }
    Ok(Pose::new(v[0], v[1], v[2].to_radians()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_parsing() {
        let p = parse_pose("1.5, 2 ,90").unwrap();
        assert_eq!((p.pos.x, p.pos.y), (1.5, 2.0));
        assert!((p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(parse_pose("1 2").unwrap_err().to_string().contains("3 numbers"));
        assert!(parse_pose("1 2 x").is_err());
        assert!(parse_pose("1 2 nan").is_err());
        // Issue 8: 1e300 printed "distance_from_center": null.
        let e = parse_pose("1e300, 0, 0").unwrap_err().to_string();
        assert!(e.contains("beyond"), "{e}");
    }
}
