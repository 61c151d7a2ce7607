//! `racer line TRACK` as a user runs it: line.csv parses with the documented columns and
//! stays on the road, line.png is a picture, `--reverse` and the options work, and every
//! mistake (unknown or open track, bad option, a margin wider than the road) is exit code 2
//! with a message naming it.

mod common;
use common::{racer, s, text, tmp};
use racer_sim::track::{LoadOptions, Track};
use std::path::Path;

/// The rows of a line.csv, after checking its header.
fn read_line_csv(path: &Path) -> Vec<[f64; 6]> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header, ["x", "y", "distance", "offset", "curvature", "speed"]);
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            let v: Vec<f64> = rec.iter().map(|f| f.parse().unwrap()).collect();
            v.try_into().unwrap()
        })
        .collect()
}

fn png_size(path: &Path) -> (u32, u32) {
    let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let r = d.read_info().unwrap();
    (r.info().width, r.info().height)
}

#[test]
fn line_writes_a_csv_on_the_road_and_a_picture() {
    let d = tmp("racer-line");
    let out = d.join("fwd");
    let o = racer(&["line", "reInvent2019_track", "--out", s(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("reInvent2019_track: racing line") && stdout.contains("lap "),
        "{stdout}"
    );
    assert!(stdout.contains(s(&out.join("line.csv"))), "{stdout}");
    let rows = read_line_csv(&out.join("line.csv"));
    assert!(rows.len() > 300, "{} rows", rows.len());
    let track = Track::builtin("reInvent2019_track", LoadOptions::default()).unwrap();
    for (i, r) in rows.iter().enumerate() {
        let p = racer_sim::geometry::Vec2::new(r[0], r[1]);
        assert!(track.on_road(p), "row {i} is off the road: {r:?}");
        assert!(r[3].abs() < 0.5 * 1.067, "row {i}: offset {}", r[3]);
        assert!(r[5] > 0.0 && r[5] <= 4.0 + 1e-9, "row {i}: speed {}", r[5]);
        if i > 0 {
            assert!(r[2] > rows[i - 1][2], "distance grows: row {i}");
        }
    }
    assert_eq!(png_size(&out.join("line.png")), (1400, 900));

    // Reversed, and a lower top speed, go where asked and say so.
    let rev = d.join("rev");
    let o = racer(&[
        "line",
        "--track",
        "reInvent2019_track",
        "--reverse",
        "--max-speed",
        "2",
        "--out",
        s(&rev),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("(reversed)"),
        "{}",
        text(&o)
    );
    let back = read_line_csv(&rev.join("line.csv"));
    assert!(back.iter().all(|r| r[5] <= 2.0 + 1e-9));
    assert!(rev.join("line.png").is_file());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn line_mistakes_are_named() {
    let d = tmp("racer-line-err");
    let cases: [(&[&str], &str); 6] = [
        (&["line", "reInvent2019"], "unknown track \"reInvent2019\""),
        (&["line", "Straight_track"], "open drag strip"),
        (&["line", "reInvent2019_wide", "--max-speed", "-1"], "--max-speed"),
        (&["line", "reInvent2019_wide", "--spacing", "5"], "--spacing"),
        (
            &["line", "reInvent2019_wide", "--margin", "0.6"],
            "too narrow for a racing line 0.600 m",
        ),
        (
            &["line", "Vegas_track", "--track", "Vegas_track"],
            "cannot be used with",
        ),
    ];
    for (args, want) in cases {
        let mut args = args.to_vec();
        let out = d.join("out");
        args.extend(["--out", s(&out)]);
        let o = racer(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: expected {want:?} in {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
