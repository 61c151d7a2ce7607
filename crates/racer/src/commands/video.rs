//! `racer video`: one deterministic evaluation episode of a checkpointed policy as an
//! animated GIF. Each frame: a status line (step, progress, speed, status), the camera
//! image(s) the agent saw (enlarged 2×), and the top-down track with the car, its trail,
//! obstacles and bots, over the track's racing line (`racer line`, thin light cyan).

use crate::evaluation::check_agent_fits;
use crate::pictures::{
    camera_rgb, draw_racing_line, draw_scene, draw_track, reference_racing_line, register_font, TopDownView,
    RACING_LINE_COLOUR,
};
use anyhow::{bail, Context};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use racer_rl::checkpoint::LoadedPolicy;
use racer_rl::eval::PolicyDriver;
use racer_rl::DeviceChoice;
use racer_sim::config::EnvConfig;
use racer_sim::geometry::{OrientedRect, Vec2};
use racer_sim::scenario::race_config;
use racer_sim::EpisodeStatus;
use racer_sim::SceneObject;
use racer_sim::VecEnv;
use racer_sim::{run_episodes, EpisodePlan, Observer, ObserverError};
use racer_sim::{EnvShared, RacerEnv};
use racer_sim::{ObsBatch, ObsDtype};
use std::path::PathBuf;

/// By default a GIF has at most this many frames: longer episodes are drawn every 2nd step
/// (every 3rd beyond twice this, …) unless `--every` says otherwise.
pub const MAX_FRAMES: usize = 250;
/// Height of the status line, pixels.
const TEXT_H: u32 = 22;
/// Gap between the picture parts, pixels.
const GAP: u32 = 4;

/// `racer video` arguments.
#[derive(clap::Args)]
pub struct VideoArgs {
    /// Checkpoint JSON (`RUN_DIR/<stage>/checkpoints/iter_NNNNNN.json`).
    checkpoint: PathBuf,
    #[command(flatten)]
    venue: super::TrackArgs,
    #[command(flatten)]
    race: super::RaceTypeArgs,
    #[command(flatten)]
    agent_env: super::AgentEnvArgs,
    /// Seed for obstacle and bot placement.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output GIF [default: the checkpoint's path with .gif].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Stop after this many steps if the episode has not ended.
    #[arg(long, default_value_t = 20_000)]
    max_steps: u64,
    /// Playback frames per second of simulated time (the simulator steps at 15 Hz).
    #[arg(long, default_value_t = 15)]
    fps: u32,
    /// Draw every k-th step [default: 1 for episodes up to 250 steps, 2 up to 500, …].
    #[arg(long)]
    every: Option<usize>,
    /// Frame width in pixels (at least the width of the enlarged camera images).
    #[arg(long, default_value_t = 640)]
    width: u32,
}

/// What to film.
#[derive(Debug, Clone)]
pub struct VideoOptions {
    pub checkpoint: PathBuf,
    /// The environment (track, race type, sensors); made an evaluation config here.
    pub env: EnvConfig,
    pub seed: u64,
    pub max_steps: u64,
    pub fps: u32,
    pub every: Option<usize>,
    pub width: u32,
    pub out: PathBuf,
}

/// What was filmed.
#[derive(Debug, Clone)]
pub struct VideoSummary {
    /// Env steps taken.
    pub steps: u64,
    /// Frames in the GIF.
    pub frames: usize,
    /// Frame size, pixels.
    pub size: (u32, u32),
    pub status: EpisodeStatus,
    pub progress: f64,
    /// GIF file size.
    pub bytes: u64,
}

/// Runs `racer video`.
pub fn run(args: VideoArgs) -> anyhow::Result<()> {
    if args.max_steps == 0 {
        bail!("--max-steps must be at least 1");
    }
    let agent = args.agent_env.env_of(&args.checkpoint)?;
    // A video is the start of a race: the agent at the start line of the track asked for.
    let env = race_config(&agent, &args.venue.track, args.race.race_type, args.venue.reverse);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.checkpoint.with_extension("gif"));
    let s = write_video(&VideoOptions {
        checkpoint: args.checkpoint,
        env,
        seed: args.seed,
        max_steps: args.max_steps,
        fps: args.fps,
        every: args.every,
        width: args.width,
        out: out.clone(),
    })?;
    println!(
        "{}: {} after {} steps, progress {:.1} %; wrote {} ({} frames of {}×{}, {:.1} MB)",
        args.venue.track,
        s.status.as_str(),
        s.steps,
        s.progress,
        out.display(),
        s.frames,
        s.size.0,
        s.size.1,
        s.bytes as f64 / 1e6
    );
    Ok(())
}

/// One recorded step: what a GIF frame shows.
pub struct Shot {
    pub car: OrientedRect,
    /// How much of the trail had been driven.
    pub trail_len: usize,
    pub objects: Vec<SceneObject>,
    pub camera: Option<Vec<u8>>,
    /// The status line.
    pub text: String,
}

/// Films one deterministic (argmax / mean action) evaluation episode and writes the GIF.
pub fn write_video(opts: &VideoOptions) -> anyhow::Result<VideoSummary> {
    let ckpt = &opts.checkpoint;
    let cfg = opts.env.clone().for_evaluation();
    let shared = EnvShared::with_provider(&cfg, racer_python::PYTHON_REWARDS)
        .with_context(|| format!("building the environment for {}", cfg.world_name))?;
    let spec = shared.obs_spec().clone();
    let loaded = LoadedPolicy::load(ckpt, Some(DeviceChoice::Cpu))
        .with_context(|| format!("loading checkpoint {}", ckpt.display()))?;
    check_agent_fits(ckpt, &loaded, &shared)?;

    let camera_part = spec.parts.iter().find(|p| p.dtype == ObsDtype::U8).cloned();
    let cam_cfg = cfg.camera_config().filter(|_| camera_part.is_some());
    let mut env = VecEnv::from_shared(shared, 1, opts.seed, Some(1));
    let mut driver = PolicyDriver::new(&loaded.policy, loaded.device, true, opts.seed);
    let mut film = Film::default();
    let plan = EpisodePlan {
        episodes: 1,
        seed: opts.seed,
        max_steps: opts.max_steps,
    };
    run_episodes(&mut env, &mut driver, &plan, &mut film).with_context(|| format!("driving {}", ckpt.display()))?;
    let racer = &env.envs()[0];
    let (frames, size) = write_gif(
        &opts.out,
        &film.shots,
        &film.trail,
        racer.track(),
        cam_cfg.as_ref(),
        &GifOptions {
            fps: opts.fps,
            every: opts.every,
            width: opts.width,
        },
    )?;
    Ok(VideoSummary {
        steps: film.shots.len().saturating_sub(1) as u64,
        frames,
        size,
        status: racer.status(),
        progress: racer.params().progress,
        bytes: std::fs::metadata(&opts.out).map(|m| m.len()).unwrap_or(0),
    })
}

/// Films an episode: one shot after the reset and after every step.
#[derive(Default)]
struct Film {
    trail: Vec<Vec2>,
    shots: Vec<Shot>,
}

impl Film {
    fn record(&mut self, env: &RacerEnv, obs: &ObsBatch) {
        let p = env.params();
        let text = format!(
            "step {}   progress {:.1} %   {:.2} m/s   {}",
            self.shots.len(),
            p.progress,
            env.car().speed,
            env.status().as_str()
        );
        self.shots.push(shot(env, obs, &mut self.trail, text));
    }
}

impl Observer<VecEnv> for Film {
    fn on_reset(&mut self, env: &VecEnv, obs: &ObsBatch) -> Result<(), ObserverError> {
        self.record(&env.envs()[0], obs);
        Ok(())
    }
    fn on_step(&mut self, env: &VecEnv) -> Result<(), ObserverError> {
        self.record(&env.envs()[0], &env.batch().obs);
        Ok(())
    }
}

/// Records what a frame shows of `env` now (the trail gains the car's model point).
pub fn shot(env: &RacerEnv, obs: &ObsBatch, trail: &mut Vec<Vec2>, text: String) -> Shot {
    let p = env.params();
    trail.push(Vec2::new(p.x, p.y));
    let camera_part = env.shared().obs_spec().parts.iter().find(|p| p.dtype == ObsDtype::U8);
    Shot {
        car: env.shared().car_params().footprint(&env.car().pose),
        trail_len: trail.len(),
        objects: env.world().objects().to_vec(),
        camera: camera_part.map(|c| obs.u8_data[c.offset..c.offset + c.len()].to_vec()),
        text,
    }
}

/// How a GIF is laid out and timed.
pub struct GifOptions {
    /// Playback frames per second of simulated time.
    pub fps: u32,
    /// Draw every k-th shot (default: enough to keep at most [`MAX_FRAMES`]).
    pub every: Option<usize>,
    /// Frame width, pixels (at least the enlarged camera images').
    pub width: u32,
}

/// Writes `shots` as an animated GIF: the status line, the camera image(s) enlarged 2× when
/// the car has cameras, and the top-down track with the trail, the objects and the car.
/// Returns the number of frames and their size.
pub fn write_gif(
    out: &std::path::Path,
    shots: &[Shot],
    trail: &[Vec2],
    track: &racer_sim::track::Track,
    cam_cfg: Option<&racer_sim::camera::CameraConfig>,
    opts: &GifOptions,
) -> anyhow::Result<(usize, (u32, u32))> {
    if shots.is_empty() {
        bail!("nothing to draw into {}", out.display());
    }
    let every = opts.every.unwrap_or(shots.len().div_ceil(MAX_FRAMES)).max(1);
    let mut picked: Vec<usize> = (0..shots.len()).step_by(every).collect();
    if picked.last() != Some(&(shots.len() - 1)) {
        picked.push(shots.len() - 1);
    }

    // Layout: status line, camera row (2× when it fits, else 1×), top-down view below.
    let cam_scale = 2;
    let cam_w = cam_cfg.map_or(0, |c| {
        let views = if c.channels() == 2 { 2 } else { 1 };
        (views * c.width * cam_scale + (views - 1) * GAP as usize) as u32
    });
    let width = opts.width.max(cam_w).max(64);
    let cam_h = cam_cfg.map_or(0, |c| (c.height * cam_scale) as u32);
    let view = TopDownView::fit(track, width, width);
    let top_y = TEXT_H + if cam_h > 0 { cam_h + GAP } else { 0 };
    let height = top_y + view.height;
    let (w, h) = (width as usize, height as usize);

    let mut background = vec![0u8; view.width as usize * view.height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut background, (view.width, view.height)).into_drawing_area();
        draw_track(&root, &view, track)?;
        // The racing line (`racer line`) for reference, always: a thin light-cyan line
        // under the trail and the car, absent where the road is too narrow for one.
        if let Some(line) = reference_racing_line(track) {
            draw_racing_line(&root, &view, &line, RACING_LINE_COLOUR)?;
        }
    }
    register_font();
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let palette = palette();
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), width as u16, height as u16, &palette)
        .with_context(|| format!("writing {}", out.display()))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .with_context(|| format!("writing {}", out.display()))?;
    let delay = ((100.0 * every as f64 / opts.fps.max(1) as f64).round() as u16).max(2);
    let mut frame = vec![0u8; w * h * 3];
    let mut scene = background.clone();
    let mut indices = vec![0u8; w * h];
    for (k, &i) in picked.iter().enumerate() {
        let s = &shots[i];
        frame.fill(255);
        if let (Some(c), Some(img)) = (cam_cfg, &s.camera) {
            let (cw, ch, rgb) = camera_rgb(c, img, cam_scale);
            let x0 = (w - cw) / 2;
            blit(&mut frame, w, &rgb, cw, ch, x0, TEXT_H as usize);
        }
        scene.copy_from_slice(&background);
        {
            let root = BitMapBackend::with_buffer(&mut scene, (view.width, view.height)).into_drawing_area();
            draw_scene(
                &root,
                &view,
                &trail[..s.trail_len.min(trail.len())],
                &s.objects,
                Some(&s.car),
            )?;
        }
        let x0 = (w - view.width as usize) / 2;
        blit(
            &mut frame,
            w,
            &scene,
            view.width as usize,
            view.height as usize,
            x0,
            top_y as usize,
        );
        {
            let root = BitMapBackend::with_buffer(&mut frame, (width, height)).into_drawing_area();
            root.draw(&Text::new(
                s.text.as_str(),
                (8, TEXT_H as i32 / 2),
                ("sans-serif", 15)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(|e| anyhow::anyhow!("drawing the status line: {e}"))?;
        }
        for (j, px) in frame.chunks_exact(3).enumerate() {
            indices[j] = quantize(px[0], px[1], px[2]);
        }
        let last = k + 1 == picked.len();
        let f = gif::Frame {
            width: width as u16,
            height: height as u16,
            // Hold the last frame for a second.
            delay: if last { delay.max(100) } else { delay },
            buffer: std::borrow::Cow::Borrowed(&indices),
            ..gif::Frame::default()
        };
        enc.write_frame(&f)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    drop(enc);
    Ok((picked.len(), (width, height)))
}

fn blit(dst: &mut [u8], dst_w: usize, src: &[u8], w: usize, h: usize, x0: usize, y0: usize) {
    for y in 0..h {
        let d = ((y0 + y) * dst_w + x0) * 3;
        dst[d..d + w * 3].copy_from_slice(&src[y * w * 3..(y + 1) * w * 3]);
    }
}

/// The GIF's global palette: the 6×6×6 colour cube (indices 0–215) and 40 greys (216–255),
/// so greyscale camera images keep 40 levels and the drawing colours stay close.
pub fn palette() -> Vec<u8> {
    let mut p = Vec::with_capacity(256 * 3);
    for r in 0..6u32 {
        for g in 0..6u32 {
            for b in 0..6u32 {
                p.extend([(r * 51) as u8, (g * 51) as u8, (b * 51) as u8]);
            }
        }
    }
    for i in 0..40u32 {
        let v = ((i * 255 + 19) / 39) as u8;
        p.extend([v, v, v]);
    }
    p
}

/// The palette index of a colour: greys (channels within 12 of each other) to the grey ramp,
/// others to the nearest cube colour.
pub fn quantize(r: u8, g: u8, b: u8) -> u8 {
    let mx = r.max(g).max(b);
    let mn = r.min(g).min(b);
    if mx - mn < 12 {
        let l = (r as u32 + g as u32 + b as u32) / 3;
        return 216 + ((l * 39 + 127) / 255) as u8;
    }
    let q = |c: u8| (c as u32 + 25) / 51;
    (q(r) * 36 + q(g) * 6 + q(b)) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use racer_rl::policy::PolicyConfig;
    use racer_rl::{PpoConfig, Trainer, TrainerConfig};
    use racer_sim::scenario::RaceType;
    use std::path::Path;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("racer-video-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A small-camera env and an untrained policy checkpoint for it.
    fn tiny_checkpoint(dir: &Path) -> (EnvConfig, PathBuf) {
        checkpoint_for(dir, "[camera]\nwidth = 60\nheight = 40\n")
    }

    /// An untrained policy checkpoint for the env of `toml`.
    fn checkpoint_for(dir: &Path, toml: &str) -> (EnvConfig, PathBuf) {
        let env = EnvConfig::from_toml_str(toml, "tiny.toml").unwrap();
        let shared = EnvShared::new(&env).unwrap();
        let cfg = TrainerConfig {
            ppo: PpoConfig::default(),
            policy: PolicyConfig {
                camera_latent: 16,
                lidar_latent: 8,
                head_hidden: vec![16],
                ..PolicyConfig::default()
            },
            seed: 3,
            device: DeviceChoice::Cpu,
        };
        let t = Trainer::new(cfg, shared.obs_spec(), &shared.action_space().spec()).unwrap();
        let json = t
            .save_checkpoint(&dir.join("checkpoints"), "iter_000000", None)
            .unwrap();
        (env, json)
    }

    fn options(env: EnvConfig, ckpt: PathBuf, out: PathBuf) -> VideoOptions {
        VideoOptions {
            checkpoint: ckpt,
            env,
            seed: 1,
            max_steps: 10,
            fps: 15,
            every: None,
            width: 320,
            out,
        }
    }

    /// Decodes a GIF: (width, height, frame count, first and last frame as RGB).
    fn decode(path: &Path) -> (u16, u16, usize, Vec<Vec<u8>>) {
        let mut o = gif::DecodeOptions::new();
        o.set_color_output(gif::ColorOutput::RGBA);
        let mut d = o.read_info(std::fs::File::open(path).unwrap()).unwrap();
        let (w, h) = (d.width(), d.height());
        let mut frames = Vec::new();
        while let Some(f) = d.read_next_frame().unwrap() {
            assert_eq!((f.width, f.height), (w, h));
            frames.push(f.buffer.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect());
        }
        (w, h, frames.len(), frames)
    }

    #[test]
    fn video_of_ten_steps() {
        let dir = tmp("ten");
        let (env, ckpt) = tiny_checkpoint(&dir);
        let out = dir.join("episode.gif");
        let s = write_video(&options(env, ckpt, out.clone())).unwrap();
        assert!(s.steps <= 10);
        if s.status == EpisodeStatus::InProgress {
            assert_eq!(s.steps, 10);
        }
        let (w, h, n, frames) = decode(&out);
        assert_eq!(n, s.frames);
        assert_eq!(n as u64, s.steps + 1, "one frame per state, the reset included");
        assert_eq!((w as u32, h as u32), s.size);
        assert_eq!(w, 320);
        // Frames differ (the camera and the car move) and hold the track's colours.
        assert_ne!(frames[0], frames[n - 1]);
        if std::env::var_os("RACER_VIDEO_FRAMES").is_some() {
            for (k, f) in [(0, &frames[0]), (n - 1, &frames[n - 1])] {
                crate::pictures::write_rgb_png(&dir.join(format!("frame_{k}.png")), w as usize, h as usize, f).unwrap();
            }
            eprintln!("frames in {}", dir.display());
        } else {
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    #[test]
    fn front_camera_lidar_only_and_bots() {
        for (name, toml, race, camera_rows) in [
            (
                "front",
                "sensor = [\"FRONT_FACING_CAMERA\"]\n[camera]\nwidth = 60\nheight = 40\n",
                RaceType::HeadToBot,
                80,
            ),
            ("lidar", "sensor = [\"LIDAR\"]\n", RaceType::ObjectAvoidance, 0),
        ] {
            let dir = tmp(name);
            let (env, ckpt) = checkpoint_for(&dir, toml);
            let out = dir.join("v.gif");
            let mut o = options(env.with_race_type(race), ckpt, out.clone());
            o.max_steps = 3;
            let s = write_video(&o).unwrap();
            let (w, h, n, _) = decode(&out);
            assert_eq!(n, s.frames, "{name}");
            assert_eq!(w, 320, "{name}");
            let top = TEXT_H + if camera_rows > 0 { camera_rows + GAP } else { 0 };
            let view = TopDownView::fit(EnvShared::new(&o.env).unwrap().track(false), 320, 320);
            assert_eq!(h as u32, top + view.height, "{name}");
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    #[test]
    fn long_episodes_skip_frames_and_every_overrides() {
        let dir = tmp("every");
        let (env, ckpt) = tiny_checkpoint(&dir);
        let out = dir.join("e.gif");
        let mut o = options(env, ckpt, out.clone());
        o.every = Some(4);
        let s = write_video(&o).unwrap();
        // States 0..=steps, every 4th plus the last.
        let states = s.steps as usize + 1;
        let expected = states.div_ceil(4) + usize::from(!(states - 1).is_multiple_of(4));
        assert_eq!(s.frames, expected);
        assert_eq!(decode(&out).2, expected);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn paper_camera_frames_stay_small() {
        // The default 160×120 stereo camera: a lap of ~500 steps is ≤ 250 frames.
        let dir = tmp("size");
        let env = EnvConfig::default();
        let shared = EnvShared::new(&env).unwrap();
        let cfg = TrainerConfig {
            device: DeviceChoice::Cpu,
            ..TrainerConfig::default()
        };
        let t = Trainer::new(cfg, shared.obs_spec(), &shared.action_space().spec()).unwrap();
        let ckpt = t.save_checkpoint(&dir, "iter_000000", None).unwrap();
        let mut o = options(env.with_race_type(RaceType::ObjectAvoidance), ckpt, dir.join("oa.gif"));
        o.max_steps = 30;
        o.width = 640;
        let s = write_video(&o).unwrap();
        assert_eq!(s.size.0, 644, "two 2× cameras side by side set the width");
        let per_frame = s.bytes as f64 / s.frames as f64;
        assert!(per_frame < 25_000.0, "{per_frame} bytes per frame");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn mismatched_env_is_a_clear_error() {
        let dir = tmp("mismatch");
        let (_, ckpt) = tiny_checkpoint(&dir);
        let e = write_video(&options(EnvConfig::default(), ckpt.clone(), dir.join("x.gif"))).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("cannot drive this environment"), "{msg}");
        assert!(
            msg.contains("STEREO_CAMERAS") && msg.contains("40, 60") && msg.contains("120, 160"),
            "{msg}"
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn palette_round_trips_drawing_colours() {
        let p = palette();
        assert_eq!(p.len(), 768);
        for (r, g, b) in [(0, 0, 0), (255, 255, 255), (70, 70, 75), (220, 20, 30), (120, 170, 110)] {
            let i = quantize(r, g, b) as usize * 3;
            let d = (p[i] as i32 - r as i32).abs()
                + (p[i + 1] as i32 - g as i32).abs()
                + (p[i + 2] as i32 - b as i32).abs();
            assert!(d <= 75, "({r},{g},{b}) → {:?}", &p[i..i + 3]);
        }
    }
}
