//! `racer tracks` as a user runs it (the table, `--json`, `--sheet`), and what a race on the
//! open `Straight_track` says: a clear error, exit code 2.

use racer_rl::policy::PolicyConfig;
use racer_rl::{DeviceChoice, Trainer, TrainerConfig};
use racer_sim::config::EnvConfig;
use racer_sim::track::{builtin_track_names, LoadOptions, Track};
use racer_sim::EnvShared;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn racer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_racer")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One table row: length, median width, minimum width, waypoints, direction.
struct Row {
    length: f64,
    median: f64,
    min: f64,
    waypoints: usize,
    direction: String,
}

fn parse_table(stdout: &str) -> Vec<(String, Row)> {
    stdout
        .lines()
        .skip(1)
        .filter(|l| !l.contains("built-in tracks:"))
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert!(f.len() >= 6, "{l}");
            let row = Row {
                length: f[1].parse().unwrap(),
                median: f[2].parse().unwrap(),
                min: f[3].parse().unwrap(),
                waypoints: f[4].parse().unwrap(),
                direction: f[5..].join(" "),
            };
            (f[0].to_string(), row)
        })
        .collect()
}

#[test]
fn table_lists_every_track_with_the_loaders_numbers() {
    let out = racer(&["tracks"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    let header = stdout.lines().next().unwrap();
    for col in [
        "track",
        "length (m)",
        "width median (m)",
        "width min (m)",
        "waypoints",
        "direction",
    ] {
        assert!(header.contains(col), "{header}");
    }
    assert!(
        stdout.contains("127 built-in tracks: 126 loops, 1 open (Straight_track)"),
        "{stdout}"
    );
    let rows = parse_table(&stdout);
    let names: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, builtin_track_names(), "every built-in track, in order");
    assert_eq!(names.len(), 127);
    let get = |n: &str| &rows.iter().find(|(m, _)| m == n).unwrap().1;

    // tracks/SOURCES.md (measured independently of this code): reInvent2019_wide 16.635 m,
    // 111 waypoints used of 112 rows, 1.0668 m wide; reInvent2019_track 23.118 m / 154;
    // Vegas_track 22.551 m / 150; reinvent_base 17.709 m, 0.7619 m mean width.
    let wide = get("reInvent2019_wide");
    assert!((wide.length - 16.635).abs() < 0.002 && wide.waypoints == 111 && wide.direction == "ccw");
    assert!((wide.median - 1.067).abs() < 0.001 && (wide.min - 1.067).abs() < 0.001);
    assert!((get("reInvent2019_track").length - 23.118).abs() < 0.002);
    assert_eq!(get("reInvent2019_track").waypoints, 154);
    assert!((get("Vegas_track").length - 22.551).abs() < 0.002);
    assert_eq!(get("Vegas_track").waypoints, 150);
    assert!((get("reinvent_base").length - 17.709).abs() < 0.002);
    assert!((get("reinvent_base").median - 0.762).abs() < 0.001);
    // shared/tracks/simapp/SOURCES.md: loops from 16.6 m (reInvent2019_wide) to 89.2 m
    // (penbay_pro); most league tracks 1.067 m wide; Austin 1.429, Oval_track 0.666.
    let loops: Vec<&(String, Row)> = rows.iter().filter(|(_, r)| !r.direction.starts_with("open")).collect();
    assert!(loops.iter().all(|(_, r)| r.direction == "ccw" || r.direction == "cw"));
    let longest = loops.iter().max_by(|a, b| a.1.length.total_cmp(&b.1.length)).unwrap();
    assert_eq!(longest.0, "penbay_pro");
    assert!((longest.1.length - 89.2).abs() < 0.05, "{}", longest.1.length);
    let shortest = loops.iter().min_by(|a, b| a.1.length.total_cmp(&b.1.length)).unwrap();
    assert!(shortest.0.starts_with("reInvent2019_wide") && (shortest.1.length - 16.6).abs() < 0.05);
    let standard = loops.iter().filter(|(_, r)| (r.median - 1.067).abs() < 0.001).count();
    assert!(standard > loops.len() / 2, "{standard} of {} at 1.067 m", loops.len());
    assert!((get("Austin").median - 1.429).abs() < 0.002);
    assert!((get("Oval_track").median - 0.666).abs() < 0.002);
    assert!(
        loops
            .iter()
            .all(|(_, r)| r.min <= r.median && r.min > 0.59 && r.median < 1.5),
        "widths"
    );
    // The open one: listed, marked.
    let straight = get("Straight_track");
    assert!(straight.direction.starts_with("open") && straight.direction.contains("drag strip"));
    assert!((straight.length - 5.71).abs() < 0.01 && straight.waypoints == 22);

    // Against the loader itself, on tracks of every kind (project, league, cw, narrow).
    for name in [
        "reInvent2019_wide",
        "Vegas_track",
        "2022_reinvent_champ_cw",
        "penbay_pro",
        "Oval_track",
    ] {
        let t = Track::builtin(name, LoadOptions::default()).unwrap();
        let r = get(name);
        assert!(
            (r.length - t.length()).abs() < 0.0006,
            "{name}: {} vs {}",
            r.length,
            t.length()
        );
        assert_eq!(r.waypoints, t.waypoints().len(), "{name}");
        assert_eq!(r.direction, if t.is_ccw() { "ccw" } else { "cw" }, "{name}");
        let loc = t.locate(t.center().point_at(0.5));
        assert!(
            loc.track_width >= r.min - 0.01,
            "{name}: {} < {}",
            loc.track_width,
            r.min
        );
    }
}

#[test]
fn json_and_a_thumbnail_sheet() {
    let dir = tmp("tracks");
    let png_path = dir.join("sheet.png");
    let out = racer(&[
        "tracks",
        "--json",
        "--sheet",
        s(&png_path),
        "--columns",
        "4",
        "--thumb",
        "100",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("wrote") && stderr.contains("sheet.png"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let arr = v.as_array().unwrap();
    let names: Vec<&str> = arr.iter().map(|t| t["name"].as_str().unwrap()).collect();
    assert_eq!(names, builtin_track_names());
    let wide = &arr[0];
    assert_eq!(wide["name"], "reInvent2019_wide");
    assert!((wide["length_m"].as_f64().unwrap() - 16.635).abs() < 0.001);
    assert_eq!(wide["waypoints"], 111);
    assert_eq!(wide["file_rows"], 112);
    assert_eq!(wide["direction"], "ccw");
    assert_eq!(wide["open"], false);
    let straight = arr.iter().find(|t| t["name"] == "Straight_track").unwrap();
    assert_eq!(straight["open"], true);
    assert_eq!(straight["direction"], "open");

    // 127 thumbnails, 4 a row: 32 rows of a 34 px label over a 100 px square, 6 px gaps.
    let dec = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (4 * 100 + 5 * 6, 32 * (100 + 34) + 33 * 6));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    // Every thumbnail has road (draw_track's asphalt grey) on its floor.
    let px = |x: u32, y: u32| {
        let i = (y * info.width + x) as usize * 3;
        (buf[i], buf[i + 1], buf[i + 2])
    };
    for k in 0..127u32 {
        let (x0, y0) = (6 + (k % 4) * 106, 6 + (k / 4) * 140 + 34);
        let road = (0..100)
            .flat_map(|y| (0..100).map(move |x| (x, y)))
            .filter(|&(x, y)| px(x0 + x, y0 + y) == (70, 70, 75))
            .count();
        assert!(
            road > 50,
            "thumbnail {k} ({}) has {road} road pixels",
            names[k as usize]
        );
        assert_eq!(
            px(x0 + 1, y0 + 1),
            (120, 170, 110),
            "thumbnail {k}: floor in the corner"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn races_on_straight_track_are_refused_clearly() {
    let dir = tmp("straight");
    let check = |out: std::process::Output, what: &str| {
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
        for part in [
            "Straight_track",
            "open drag strip",
            "not a closed loop",
            "not supported",
        ] {
            assert!(stderr.contains(part), "{what}: {part:?} missing from {stderr}");
        }
    };
    check(
        racer(&["drive", "--track", "Straight_track", "--out", s(&dir.join("drive"))]),
        "drive",
    );

    let ckpt = untrained_checkpoint(&dir);
    check(
        racer(&["eval", s(&ckpt), "--track", "Straight_track", "--episodes", "1"]),
        "eval",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// An untrained small agent of the default env, saved under `dir/tt/checkpoints/`.
fn untrained_checkpoint(dir: &Path) -> PathBuf {
    let env = EnvConfig::default();
    let shared = EnvShared::new(&env).unwrap();
    let tc = TrainerConfig {
        policy: PolicyConfig {
            camera_latent: 16,
            head_hidden: vec![16],
            ..PolicyConfig::default()
        },
        device: DeviceChoice::Cpu,
        ..TrainerConfig::default()
    };
    let t = Trainer::new(tc, shared.obs_spec(), &shared.action_space().spec()).unwrap();
    t.save_checkpoint(&dir.join("tt").join("checkpoints"), "iter_000000", None)
        .unwrap()
}

#[test]
fn eval_on_a_set_of_tracks_writes_one_row_per_track() {
    let dir = tmp("eval-set");
    let ckpt = untrained_checkpoint(&dir);
    let out = dir.join("held_out");
    let args = |tracks: &str| {
        let o = s(&out).to_string();
        let c = s(&ckpt).to_string();
        vec![
            "eval".to_string(),
            c,
            "--track".into(),
            tracks.into(),
            "--episodes".into(),
            "1".into(),
            "--max-steps".into(),
            "30".into(),
            "--out".into(),
            o,
        ]
    };
    let run = |tracks: &str| {
        let a = args(tracks);
        racer(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    // A repeated or unknown track is refused before anything is driven or written.
    for (tracks, says) in [
        ("Oval_track,Oval_track", "\"Oval_track\" is listed twice"),
        ("Oval_track,no_such_track", "no_such_track"),
    ] {
        let o = run(tracks);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(!o.status.success() && err.contains(says), "{tracks}: {err}");
        assert!(!out.exists(), "{tracks}: wrote {}", out.display());
    }
    let o = run("Oval_track,Bowtie_track");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let tracks: Vec<&str> = json["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["track"].as_str().unwrap())
        .collect();
    assert_eq!(tracks, ["Oval_track", "Bowtie_track"]);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for row in ["| Oval_track |", "| Bowtie_track |", "| **mean, other tracks** |"] {
        assert!(md.lines().any(|l| l.starts_with(row)), "{row} missing:\n{md}");
    }
    assert!(md.contains("(2 tracks)"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}
