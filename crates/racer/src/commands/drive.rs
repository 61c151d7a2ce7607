//! `racer drive`: one lap with the scripted driver, with a trace and pictures; or, with
//! `--frames-sheet N`, a sheet of N episodes' first camera frames (to see what
//! `[randomization]` does to them).

use super::load_env_config;
use crate::pictures::{camera_rgb, write_camera_png, write_rgb_png, write_topdown_png};
use anyhow::Context;
use racer_sim::geometry::Vec2;
use racer_sim::trace::SIM_TRACE_HEADER;
use racer_sim::EpisodeStatus;
use racer_sim::VecEnv;
use racer_sim::{drive_episode, PurePursuit};
use racer_sim::{EnvShared, RacerEnv};
use racer_sim::{ObsBatch, ObsDtype};
use racer_sim::{Observer, ObserverError};
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct DriveArgs {
    #[command(flatten)]
    venue: super::TrackArgs,
    #[command(flatten)]
    race: super::RaceTypeArgs,
    /// Commanded speed, m/s.
    #[arg(long, default_value_t = 0.6)]
    speed: f64,
    /// Seed for obstacle and bot placement.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Optional environment TOML (its keys override the defaults; the flags above win).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "runs/drive")]
    out: PathBuf,
    /// Give up after this many steps.
    #[arg(long, default_value_t = 20_000)]
    max_steps: u64,
    /// Instead of driving: reset N episodes (1-64) and write one picture of each episode's
    /// first camera frame, `frames_sheet.png` (the config's `[randomization]` varies them).
    #[arg(long, value_name = "N")]
    frames_sheet: Option<usize>,
}

/// Most frames `--frames-sheet` puts on one picture.
const MAX_SHEET_FRAMES: usize = 64;

pub fn run(args: DriveArgs) -> anyhow::Result<()> {
    if args.max_steps == 0 {
        anyhow::bail!("--max-steps must be at least 1");
    }
    let mut cfg = load_env_config(args.config.as_deref())?;
    cfg.world_name = args.venue.track.clone();
    cfg.reverse_dir = args.venue.reverse;
    let cfg = cfg.with_race_type(args.race.race_type).for_evaluation();
    let shared = EnvShared::with_provider(&cfg, racer_python::PYTHON_REWARDS)
        .with_context(|| format!("building the environment for {}", args.venue.track))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    if let Some(n) = args.frames_sheet {
        let mut env = RacerEnv::new(shared.clone(), args.seed, 0, 1);
        return write_frames_sheet(&mut env, n, &args.out);
    }
    let camera = cfg
        .camera_config()
        .filter(|_| shared.obs_spec().parts.iter().any(|p| p.dtype == ObsDtype::U8));
    let trace_path = args.out.join("sim-trace.csv");
    let mut trace = std::io::BufWriter::new(
        std::fs::File::create(&trace_path).with_context(|| format!("creating {}", trace_path.display()))?,
    );
    writeln!(trace, "{SIM_TRACE_HEADER}")?;
    let mut lap = LapRecord {
        trace,
        trail: Vec::new(),
        first_frame: Vec::new(),
        nearest_object_frame: None,
    };
    let mut env = VecEnv::from_shared(shared.clone(), 1, args.seed, Some(1));
    let end = drive_episode(
        &mut env,
        &PurePursuit::new(args.speed),
        args.seed,
        args.max_steps,
        &mut lap,
    )?;
    lap.trace.flush()?;
    let env = &env.envs()[0];
    let top = args.out.join("topdown.png");
    write_topdown_png(&top, env.track(), &lap.trail, env.world().objects())?;
    let mut written = vec![trace_path.display().to_string(), top.display().to_string()];
    if let Some(c) = camera {
        let p0 = args.out.join("camera_start.png");
        write_camera_png(&p0, &c, &lap.first_frame, 3)?;
        written.push(p0.display().to_string());
        if let Some((_, frame)) = lap.nearest_object_frame {
            let p1 = args.out.join("camera_object.png");
            write_camera_png(&p1, &c, &frame, 3)?;
            written.push(p1.display().to_string());
        }
    }
    let p = env.params();
    if end.status.is_done() {
        println!(
            "{} {}{}: {} after {} steps, progress {:.1} %, {} {:.2} s simulated",
            args.venue.track,
            if args.venue.reverse { "(reversed) " } else { "" },
            args.race.race_type.name(),
            end.status.as_str(),
            p.steps,
            end.progress,
            if end.status == EpisodeStatus::LapComplete {
                "lap time"
            } else {
                "time"
            },
            end.time
        );
    } else {
        println!("stopped after {} steps at progress {:.1} %", p.steps, end.progress);
    }
    println!("wrote {}", written.join(", "));
    Ok(())
}

/// What `racer drive` keeps of its one episode, as the runner drives it: the trace, the
/// car's path and two camera frames.
struct LapRecord {
    trace: std::io::BufWriter<std::fs::File>,
    trail: Vec<Vec2>,
    /// The prepare step's observation (camera bytes).
    first_frame: Vec<u8>,
    /// The frame in which the next object was nearest while in view (over 0.5 m away),
    /// with that distance, for the picture of an object.
    nearest_object_frame: Option<(f64, Vec<u8>)>,
}

impl LapRecord {
    fn record(&mut self, env: &RacerEnv, done: bool) -> std::io::Result<()> {
        env.trace_row(-1, done, 0.0).write(&mut self.trace)?;
        let p = env.params();
        self.trail.push(Vec2::new(p.x, p.y));
        Ok(())
    }
}

impl Observer<VecEnv> for LapRecord {
    fn on_reset(&mut self, env: &VecEnv, obs: &ObsBatch) -> Result<(), ObserverError> {
        self.first_frame = obs.u8_row(0).to_vec();
        Ok(self.record(&env.envs()[0], false)?)
    }

    fn on_step(&mut self, env: &VecEnv) -> Result<(), ObserverError> {
        let batch = env.batch();
        let done = batch.terminated[0] || batch.truncated[0];
        let car = &env.envs()[0];
        self.record(car, done)?;
        let p = car.params();
        let frame = batch.obs.u8_row(0);
        if !frame.is_empty() && p.object_in_camera {
            let loc = p.objects_location[p.closest_objects[1]];
            let d = ((loc[0] - p.x).powi(2) + (loc[1] - p.y).powi(2)).sqrt();
            if d > 0.5 && self.nearest_object_frame.as_ref().is_none_or(|(b, _)| d < *b) {
                self.nearest_object_frame = Some((d, frame.to_vec()));
            }
        }
        Ok(())
    }
}

/// `--frames-sheet N`: N resets, each episode's first frame (the prepare step's observation)
/// side by side in a grid, 2× enlarged, written to `out/frames_sheet.png`.
fn write_frames_sheet(env: &mut RacerEnv, n: usize, out: &std::path::Path) -> anyhow::Result<()> {
    if !(1..=MAX_SHEET_FRAMES).contains(&n) {
        anyhow::bail!("--frames-sheet must be between 1 and {MAX_SHEET_FRAMES}, got {n}");
    }
    let shared = env.shared().clone();
    let Some(cam) = shared.config().camera_config() else {
        anyhow::bail!("--frames-sheet needs a camera sensor (STEREO_CAMERAS or FRONT_FACING_CAMERA) in the config");
    };
    let spec = shared.obs_spec();
    let off = spec
        .parts
        .iter()
        .find(|p| p.dtype == ObsDtype::U8)
        .map_or(0, |p| p.offset);
    let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
    // Stereo frames are two images wide: two to a row keeps the sheet about square.
    let cols = n.min(if cam.channels() == 2 { 2 } else { 4 });
    let rows = n.div_ceil(cols);
    let gap = 16;
    let mut tiles = Vec::with_capacity(n);
    for _ in 0..n {
        env.reset(&mut f, &mut u);
        tiles.push(camera_rgb(&cam, &u[off..off + cam.image_len()], 2));
    }
    let (tw, th) = (tiles[0].0, tiles[0].1);
    let (w, h) = (cols * tw + (cols - 1) * gap, rows * th + (rows - 1) * gap);
    let mut sheet = vec![255u8; w * h * 3];
    for (i, (_, _, px)) in tiles.iter().enumerate() {
        let (x0, y0) = ((i % cols) * (tw + gap), (i / cols) * (th + gap));
        for y in 0..th {
            let dst = ((y0 + y) * w + x0) * 3;
            sheet[dst..dst + tw * 3].copy_from_slice(&px[y * tw * 3..(y + 1) * tw * 3]);
        }
    }
    let path = out.join("frames_sheet.png");
    write_rgb_png(&path, w, h, &sheet)?;
    println!(
        "wrote {} ({n} episodes' first frames, left to right, top to bottom)",
        path.display()
    );
    Ok(())
}
