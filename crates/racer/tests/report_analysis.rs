//! `racer report`'s sim-trace analysis as a user runs it: a run directory whose stages hold
//! hand-written `training-simtrace/<N>-iteration.csv` files on a real track; the PNGs must
//! exist at their sizes and show the paths, report.md must hold one table row per episode,
//! and bad input must be a clear error.

mod common;
use common::{racer, s};
use racer_sim::track::{LoadOptions, Track};
use std::fmt::Write;
use std::path::{Path, PathBuf};

const TRACK_SIZE: (u32, u32) = (1400, 860);
const WAYPOINT_SIZE: (u32, u32) = (1400, 760);
const ACTION_SIZE: (u32, u32) = (1200, 640);
/// The colour bar's strip at the right of a track figure, left out when looking for paths.
const BAR_W: u32 = 190;

fn tmp(name: &str) -> PathBuf {
    common::tmp(&format!("racer-report-analysis-{name}"))
}

/// One episode along the centre line from arc length `s0`, accelerating from 0.2 m/s by
/// 0.15 m/s per step; the reward falls from 1 towards 0 over its `steps` steps. `action`:
/// the discrete index of step k, or `None` for continuous actions.
fn episode(
    track: &Track,
    number: u64,
    s0: f64,
    steps: u64,
    t0: f64,
    action: impl Fn(u64) -> Option<i64>,
) -> (String, f64) {
    let dt = 1.0 / 15.0;
    let c = track.center();
    let n = track.waypoints().len();
    let mut out = String::new();
    let (mut s, mut v, mut t) = (s0, 0.2, t0);
    for k in 1..=steps + 1 {
        let prepare = k == 1;
        if !prepare {
            s += v * dt;
            v += 0.15;
            t += dt;
        }
        let p = c.point_at(s);
        let wp = ((s / c.length() * (n - 1) as f64).ceil() as usize) % (n - 1);
        let reward = if prepare {
            0.0
        } else {
            1.0 - (k as f64 - 1.0) / steps as f64
        };
        let a = action(k);
        let (steer, throttle) = match a {
            Some(i) => (-30.0 + 15.0 * i as f64, 1.0),
            None => (-25.0 + 7.0 * (k % 8) as f64, 0.5 + 0.4 * (k % 9) as f64),
        };
        let (a, steer, throttle) = if prepare {
            (-1, 0.0, 0.0)
        } else {
            (a.unwrap_or(-1), steer, throttle)
        };
        let last = k == steps + 1;
        let status = if prepare {
            "prepare"
        } else if last {
            "off_track"
        } else {
            "in_progress"
        };
        let _ = writeln!(
            out,
            "{number},{k},{:.4},{:.4},0.0,{steer:.1},{throttle:.2},{a},{reward:.4},{},{},{:.4},{wp},{:.2},{t:.3},{status},0.0",
            p.x,
            p.y,
            if last { "True" } else { "False" },
            if last { "False" } else { "True" },
            100.0 * (s - s0) / c.length(),
            c.length(),
        );
    }
    (out, t)
}

fn write_stage(run: &Path, name: &str, track: &str, iterations: &[Vec<String>]) {
    let dir = run.join(name);
    std::fs::create_dir_all(dir.join("training-simtrace")).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        format!("name = \"{name}\"\niterations = 2\n[env]\nworld_name = \"{track}\"\n"),
    )
    .unwrap();
    for (i, episodes) in iterations.iter().enumerate() {
        let mut text = format!("{}\n", racer_sim::trace::SIM_TRACE_HEADER);
        for e in episodes {
            text.push_str(e);
        }
        std::fs::write(dir.join("training-simtrace").join(format!("{i}-iteration.csv")), text).unwrap();
    }
}

/// Width, height and RGB pixels of a PNG.
fn png(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(f)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{}", path.display());
    let px = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, px)
}

fn distinct_colours(px: &[[u8; 3]]) -> usize {
    px.iter().collect::<std::collections::HashSet<_>>().len()
}

/// Pixels left of the colour bar in the colour map's blue end: no colour of the track
/// (floor, road, borders, centre line, start line) has a strong blue with little red.
fn path_pixels(w: u32, px: &[[u8; 3]]) -> usize {
    px.iter()
        .enumerate()
        .filter(|(i, p)| (*i as u32 % w) < w - BAR_W && p[2] > 180 && p[0] < 90)
        .count()
}

/// The table rows of report.md's section on `stage` at `iteration`.
fn table_rows(md: &str, stage: &str, iteration: u64) -> usize {
    let head = format!("### `{stage}`, iteration {iteration} (");
    let section = md
        .split(&head)
        .nth(1)
        .unwrap_or_else(|| panic!("no {head:?} in:\n{md}"));
    let section = section.split("\n#").next().unwrap();
    let rows = section.lines().filter(|l| l.starts_with('|')).count();
    assert!(rows >= 2, "no table under {head:?}:\n{section}");
    rows - 2
}

#[test]
fn report_draws_the_sim_trace_analysis() {
    let run = tmp("figures");
    let track = Track::builtin("reInvent2019_wide", LoadOptions::default()).unwrap();
    let len = track.center().length();
    let discrete = |k: u64| Some((k % 5) as i64);
    // hand_wide: iteration 0 has 2 episodes, iteration 1 has 3 (the last, drawn by default).
    let (e0, t) = episode(&track, 0, 0.0, 30, 0.0, discrete);
    let (e1, t) = episode(&track, 1, 0.3 * len, 20, t, discrete);
    let (e2, t) = episode(&track, 10, 0.1 * len, 40, t, discrete);
    let (e3, t) = episode(&track, 11, 0.5 * len, 25, t, discrete);
    let (e4, _) = episode(&track, 12, 0.8 * len, 15, t, discrete);
    write_stage(
        &run,
        "hand_wide",
        "reInvent2019_wide",
        &[vec![e0, e1], vec![e2, e3, e4]],
    );
    std::fs::write(
        run.join("hand_wide").join("progress.csv"),
        "time/iterations,time/total_timesteps,race/progress_mean\n1,2048,5\n2,4096,9\n",
    )
    .unwrap();
    // hand_cont: continuous actions; its last file ended no episode, so iteration 0 is drawn.
    let (c0, _) = episode(&track, 0, 0.2 * len, 35, 0.0, |_| None);
    write_stage(&run, "hand_cont", "reInvent2019_wide", &[vec![c0.clone()], vec![]]);
    // hand_lost: its track file is not where its config says; the report goes on without it.
    write_stage(&run, "hand_lost", "elsewhere/custom.npy", &[vec![c0]]);

    let started = std::time::Instant::now();
    let out = racer(&["report", s(&run), "--analyse", "hand_wide:0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    eprintln!("racer report: {:.2} s", started.elapsed().as_secs_f64());
    let report = run.join("report");
    for (stage, iteration) in [("hand_wide", 1), ("hand_wide", 0), ("hand_cont", 0)] {
        let stem = |what: &str| report.join(format!("simtrace_{stage}_iter{iteration}_{what}.png"));
        for (what, size) in [("track_reward", TRACK_SIZE), ("track_speed", TRACK_SIZE)] {
            let (w, h, px) = png(&stem(what));
            assert_eq!((w, h), size, "{stage} {iteration} {what}");
            assert!(distinct_colours(&px) > 200, "{stage} {iteration} {what}: looks blank");
            // Both the reward (falling to 0) and the speed (from 0.2 m/s) reach the blue end.
            let path = path_pixels(w, &px);
            assert!(path > 300, "{stage} {iteration} {what}: {path} path pixels");
        }
        for (what, size) in [("waypoints", WAYPOINT_SIZE), ("actions", ACTION_SIZE)] {
            let (w, h, px) = png(&stem(what));
            assert_eq!((w, h), size, "{stage} {iteration} {what}");
            assert!(distinct_colours(&px) > 20, "{stage} {iteration} {what}: looks blank");
            // Bars: the waypoint figure's blue and grey, the actions' colour map.
            let bars = px
                .iter()
                .filter(|p| **p != [255, 255, 255] && p[0].abs_diff(p[2]) > 60)
                .count()
                + px.iter().filter(|p| **p == [140, 140, 140]).count();
            assert!(bars > 10_000, "{stage} {iteration} {what}: {bars} bar pixels");
        }
    }
    assert!(!report.join("simtrace_hand_cont_iter1_track_reward.png").exists());
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert_eq!(table_rows(&md, "hand_wide", 1), 3, "{md}");
    assert_eq!(table_rows(&md, "hand_wide", 0), 2, "{md}");
    assert_eq!(table_rows(&md, "hand_cont", 0), 1, "{md}");
    // Episode 10: 41 rows, 40 steps of 1/15 s, off track.
    assert!(md.contains("| 10 | forward | "), "{md}");
    assert!(
        md.contains("| 41 | ") && md.contains(" | 2.67 | ") && md.contains("| off_track |"),
        "{md}"
    );
    assert!(md.contains("![`hand_wide` iteration 1:"), "{md}");
    assert!(
        md.contains("stage `hand_lost`: its track is unknown") && md.contains("custom.npy"),
        "{md}"
    );
    assert!(!md.contains("### `hand_lost`"), "{md}");

    // Bad requests: exit code 2 and a message naming what is wrong.
    let out = racer(&["report", s(&run), "--analyse", "hand_wide:5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("5-iteration.csv") && err.contains("0–1"), "{err}");
    let out = racer(&["report", s(&run), "--analyse", "hand_wide"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("STAGE:ITERATION"), "{err}");
    let out = racer(&["report", s(&run), "--analyse", "nowhere:1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("nowhere") && err.contains("hand_wide"), "{err}");
    // A malformed trace is an error naming the file and line, not a panic.
    let bad = run.join("hand_cont").join("training-simtrace").join("0-iteration.csv");
    let text = std::fs::read_to_string(&bad).unwrap();
    std::fs::write(&bad, text.replacen(",in_progress,", ",in_progress,x,", 1)).unwrap();
    let out = racer(&["report", s(&run)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("0-iteration.csv") && err.contains("line 3"), "{err}");
    if std::env::var_os("RACER_KEEP_REPORT").is_some() {
        eprintln!("report in {}", report.display());
    } else {
        let _ = std::fs::remove_dir_all(run);
    }
}
