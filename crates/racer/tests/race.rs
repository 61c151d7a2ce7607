//! `racer race` (issue 10, item 3): a league-format race's result adds up — every reset in
//! the sim trace, every penalty second in the total — and the race ends at its limits.

use std::path::PathBuf;

mod common;
use common::{racer, text};

/// A one-iteration LiDAR agent: it cannot see the road, so it leaves it again and again.
fn untrained_checkpoint(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-race-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let exp = d.join("exp.toml");
    std::fs::write(
        &exp,
        "name = \"blind\"\nnum_envs = 2\nthreads = 1\ndevice = \"cpu\"\niterations = 1\neval_episodes = 0\n\
         checkpoint_interval = 1\n[env]\nsensor = [\"LIDAR\"]\n[ppo]\nrollout_steps = 64\nminibatch_size = 32\nepochs = 1\n",
    )
    .unwrap();
    let run = d.join("run");
    let o = racer(&["train", exp.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    run.join("checkpoints/iter_000001.json")
}

#[test]
fn the_race_result_adds_up_and_the_race_stops_at_its_limits() {
    let ck = untrained_checkpoint("limits");
    let out = ck.with_file_name("race");
    let o = racer(&[
        "race",
        ck.to_str().unwrap(),
        "--race-type",
        "object_avoidance",
        "--laps",
        "2",
        "--max-resets",
        "4",
        "--off-track-penalty",
        "3",
        "--collision-penalty",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--gif",
    ]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("| # | agent | track |") && t.contains("DNF"), "{t}");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("race.json")).unwrap()).unwrap();
    assert_eq!(r["agent"], "run", "the stage directory names the agent");
    assert_eq!(r["finished"], false);
    let resets = &r["resets"];
    let n = |k: &str| resets[k].as_u64().unwrap();
    let total = n("off_track") + n("crashed") + n("reversed") + n("immobilized");
    assert_eq!(total, 5, "stops at the first reset past --max-resets: {r}");
    let penalties = 3.0 * (n("off_track") + n("reversed") + n("immobilized")) as f64 + 5.0 * n("crashed") as f64;
    assert!((r["penalty_seconds"].as_f64().unwrap() - penalties).abs() < 1e-9, "{r}");

    // The sim trace has a row per step, and the resets are the rows with a pause.
    let mut rdr = csv::Reader::from_path(out.join("sim-trace.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    assert_eq!(rows.len() as u64, r["steps"].as_u64().unwrap());
    let paused: Vec<f64> = rows
        .iter()
        .map(|row| row[16].parse::<f64>().unwrap())
        .filter(|p| *p > 0.0)
        .collect();
    assert_eq!(paused.len() as u64, total);
    assert!((paused.iter().sum::<f64>() - penalties).abs() < 1e-9);
    // Race time: one step period per step, plus the penalties served.
    let steps = r["steps"].as_u64().unwrap() as f64;
    let served = penalties - paused.last().unwrap(); // the last reset ended the race
    let want = steps / 15.0 + served;
    assert!((r["total_time"].as_f64().unwrap() - want).abs() < 1e-6, "{r} vs {want}");
    let gif = std::fs::read(out.join("race.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");

    // Several agents: each races, one league table ranks them (same agent twice: the same
    // race, told apart by name).
    let league = ck.with_file_name("league");
    let o = racer(&[
        "race",
        ck.to_str().unwrap(),
        ck.to_str().unwrap(),
        "--max-resets",
        "2",
        "--out",
        league.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let l: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(league.join("league.json")).unwrap()).unwrap();
    let l = l.as_array().unwrap();
    assert_eq!(
        (l[0]["agent"].as_str(), l[1]["agent"].as_str()),
        (Some("run/iter_000001"), Some("run/iter_000001 (2)"))
    );
    assert_eq!(l[0]["steps"], l[1]["steps"], "the same agent drives the same race");
    assert!(league.join("run_iter_000001__2_/sim-trace.csv").is_file() && league.join("league.md").is_file());

    let o = racer(&["race", ck.to_str().unwrap(), "--laps", "0"]);
    assert!(!o.status.success() && text(&o).contains("--laps must be at least 1"));
}
