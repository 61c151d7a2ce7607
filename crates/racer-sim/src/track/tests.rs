use super::*;
use proptest::prelude::*;

/// Loaded once: property tests query the same tracks hundreds of times.
fn cached(name: &'static str) -> &'static Track {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<&'static str, &'static Track>>> = OnceLock::new();
    let mut m = CACHE.get_or_init(Default::default).lock().unwrap();
    m.entry(name)
        .or_insert_with(|| Box::leak(Box::new(Track::builtin(name, LoadOptions::default()).unwrap())))
}

fn wide() -> &'static Track {
    cached("reInvent2019_wide")
}

fn wide_reversed() -> &'static Track {
    static R: std::sync::OnceLock<Track> = std::sync::OnceLock::new();
    R.get_or_init(|| wide().reversed())
}

/// A 4 × 2 m rectangle track, 1 m wide, CCW, with a start on the bottom edge.
fn rect_rows() -> Vec<[f64; 6]> {
    let c = [(0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (0.0, 2.0), (0.0, 0.0)];
    let i = [(0.5, 0.5), (3.5, 0.5), (3.5, 1.5), (0.5, 1.5), (0.5, 0.5)];
    let o = [(-0.5, -0.5), (4.5, -0.5), (4.5, 2.5), (-0.5, 2.5), (-0.5, -0.5)];
    (0..5)
        .map(|k| [c[k].0, c[k].1, i[k].0, i[k].1, o[k].0, o[k].1])
        .collect()
}

#[test]
fn builtin_tracks_match_shared_statistics() {
    // Figures from tracks/SOURCES.md (computed from the files independently).
    let cases = [
        ("reInvent2019_wide", 112, 111, 16.635),
        ("reInvent2019_track", 155, 154, 23.118),
        ("Vegas_track", 151, 150, 22.551),
        ("reinvent_base", 119, 119, 17.709),
        ("Oval_track", 102, 101, 19.550),
    ];
    for (name, rows, used, len) in cases {
        let t = Track::builtin(name, LoadOptions::default()).unwrap();
        assert_eq!(t.file_rows(), rows, "{name}");
        assert_eq!(t.waypoints().len(), used, "{name}");
        assert!((t.length() - len).abs() < 0.001, "{name}: {}", t.length());
        assert!(t.is_ccw(), "{name} runs CCW forward");
        assert!(!t.reversed().is_ccw());
        let raw = Track::builtin(
            name,
            LoadOptions {
                sanitize_waypoints: false,
            },
        )
        .unwrap();
        assert_eq!(raw.waypoints().len(), rows);
        assert!((raw.length() - t.length()).abs() < 1e-9);
    }
    assert!(Track::builtin("nope", LoadOptions::default()).is_err());
}

#[test]
fn track_width_on_project_tracks() {
    for name in ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"] {
        let t = Track::builtin(name, LoadOptions::default()).unwrap();
        let loc = t.locate(t.center().point_at(1.0));
        assert!((loc.track_width - 1.0668).abs() < 2e-3, "{name}: {}", loc.track_width);
    }
}

#[test]
fn find_prev_next_matches_bisect() {
    let nd = [0.0, 0.25, 0.5, 0.75, 1.0];
    assert_eq!(find_prev_next(&nd, 0.0), [0, 1]);
    assert_eq!(find_prev_next(&nd, 0.1), [0, 1]);
    assert_eq!(find_prev_next(&nd, 0.25), [1, 2]);
    assert_eq!(find_prev_next(&nd, 0.99), [3, 4]);
    assert_eq!(find_prev_next(&nd, 1.0), [4, 0]);
    assert_eq!(find_prev_next(&nd, -0.1), [4, 0]);
}

#[test]
fn rectangle_track_locate() {
    let t = Track::from_rows("rect", "rect", rect_rows(), LoadOptions::default()).unwrap();
    assert!((t.length() - 12.0).abs() < 1e-12);
    // On the bottom edge, 0.2 m inside (towards the inner border, left of travel when CCW).
    let loc = t.locate(Vec2::new(1.0, 0.2));
    assert!((loc.s - 1.0).abs() < 1e-12);
    assert!((loc.distance_from_center - 0.2).abs() < 1e-12);
    assert!(loc.is_left_of_center);
    assert_eq!(loc.closest_waypoints, [0, 1]);
    assert!((loc.track_width - 1.0).abs() < 1e-12);
    let right = t.locate(Vec2::new(1.0, -0.2));
    assert!(!right.is_left_of_center);
    // Reversed: the same point on the inner side is now on the right.
    let r = t.reversed();
    assert!(r.is_reversed());
    assert!(!r.locate(Vec2::new(1.0, 0.2)).is_left_of_center);
    assert!(r.locate(Vec2::new(1.0, -0.2)).is_left_of_center);
    // Reversed arc length runs the other way: (1,0) is 1 m before the end.
    assert!((r.locate(Vec2::new(1.0, 0.0)).s - 11.0).abs() < 1e-12);
    // Objects use the band test.
    assert!(t.object_is_left_of_center(Vec2::new(1.0, 0.2)));
    assert!(!t.object_is_left_of_center(Vec2::new(1.0, -0.2)));
    assert!(!r.object_is_left_of_center(Vec2::new(1.0, 0.2)));
    // Road membership.
    assert!(t.on_road(Vec2::new(1.0, 0.4)));
    assert!(!t.on_road(Vec2::new(1.0, 0.6)));
    assert!(!t.on_road(Vec2::new(1.0, -0.6)));
    assert!(t.on_road(Vec2::new(1.0, -0.4)));
}

#[test]
fn unknown_names_get_a_short_message_with_suggestions() {
    let msg = |n: &str| Track::builtin(n, LoadOptions::default()).unwrap_err().to_string();
    let m = msg("Vegas_trak");
    assert!(
        m.contains("did you mean `Vegas_track`?") && m.contains("racer tracks"),
        "{m}"
    );
    let m = msg("2022_reinvent_champ");
    assert!(
        m.contains("`2022_reinvent_champ_ccw`") && m.contains("`2022_reinvent_champ_cw`"),
        "{m}"
    );
    let m = msg("xyzzy");
    assert!(!m.contains("did you mean") && m.len() < 200, "{m}");
    assert_eq!(edit_distance("kitten", "sitting"), 3);
    assert_eq!(edit_distance("", "abc"), 3);
}

#[test]
fn malformed_files_are_clear_errors() {
    let opts = LoadOptions::default();
    let mut open = rect_rows();
    open[4] = [0.1, 0.0, 0.5, 0.5, -0.5, -0.5];
    let e = Track::from_rows("t", "open.csv", open, opts).unwrap_err().to_string();
    assert!(e.contains("open.csv") && e.contains("closed"), "{e}");

    let mut nan = rect_rows();
    nan[2][3] = f64::NAN;
    let e = Track::from_rows("t", "nan.npy", nan, opts).unwrap_err().to_string();
    assert!(e.contains("nan.npy") && e.contains("row 2, column 3"), "{e}");

    let short = vec![[0.0; 6], [1.0, 0.0, 1.0, 0.5, 1.0, -0.5], [0.0; 6]];
    let e = Track::from_rows("t", "short.csv", short, opts).unwrap_err().to_string();
    assert!(e.contains("short.csv") && e.contains("at least 3"), "{e}");

    // Inner border crossing itself: swap two inner points into a bow-tie.
    let mut bow = rect_rows();
    bow[1][2..4].copy_from_slice(&[3.5, 1.5]);
    bow[2][2..4].copy_from_slice(&[3.5, 0.5]);
    let e = Track::from_rows("t", "bow.csv", bow, opts).unwrap_err().to_string();
    assert!(e.contains("bow.csv") && e.contains("crosses itself"), "{e}");

    let e = Track::from_csv_str("x.csv", "a,b,c\n1,2,3\n", opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.csv") && e.contains("line 2") && e.contains("expected 6"),
        "{e}"
    );

    let e = Track::from_csv_str("y.csv", "1,2,3,4,5,6\n1,2,x,4,5,6\n", opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("y.csv") && e.contains("line 2"), "{e}");

    let e = Track::from_npy_bytes("bad.npy", b"not numpy", opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.npy"), "{e}");

    let e = Track::from_path(Path::new("/nonexistent/t.npy"), opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/t.npy"), "{e}");
}

#[test]
fn npy_wrong_shape_is_an_error() {
    use npyz::WriterBuilder;
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[4, 3])
            .writer(&mut buf)
            .begin_nd()
            .unwrap();
        w.extend([0.0f64; 12]).unwrap();
        w.finish().unwrap();
    }
    let e = Track::from_npy_bytes("shape.npy", &buf, LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("shape.npy") && e.contains("(N, 6)"), "{e}");
}

#[test]
fn csv_round_trip_matches_npy() {
    let t = wide();
    let mut text = String::from("center_x,center_y,inner_x,inner_y,outer_x,outer_y\n");
    let raw = Track::builtin(
        "reInvent2019_wide",
        LoadOptions {
            sanitize_waypoints: false,
        },
    )
    .unwrap();
    for ((c, i), o) in raw
        .center()
        .points()
        .iter()
        .zip(raw.inner_border().points())
        .zip(raw.outer_border().points())
    {
        text.push_str(&format!(
            "{:.17},{:.17},{:.17},{:.17},{:.17},{:.17}\n",
            c.x, c.y, i.x, i.y, o.x, o.y
        ));
    }
    let c = Track::from_csv_str("wide.csv", &text, LoadOptions::default()).unwrap();
    assert_eq!(c.waypoints().len(), t.waypoints().len());
    assert!((c.length() - t.length()).abs() < 1e-12);
}

/// The rows of a built-in track as stored (no sanitising).
fn raw_rows(name: &str) -> Vec<[f64; 6]> {
    let t = Track::builtin(
        name,
        LoadOptions {
            sanitize_waypoints: false,
        },
    )
    .unwrap();
    let (c, i, o) = (
        t.center().points(),
        t.inner_border().points(),
        t.outer_border().points(),
    );
    (0..c.len())
        .map(|k| [c[k].x, c[k].y, i[k].x, i[k].y, o[k].x, o[k].y])
        .collect()
}

fn scaled(rows: &[[f64; 6]], k: f64) -> Vec<[f64; 6]> {
    rows.iter().map(|r| r.map(|v| v * k)).collect()
}

/// A circular track of `n` waypoints (plus the closing row), `width` m wide.
fn circle_rows(n: usize, radius: f64, width: f64) -> Vec<[f64; 6]> {
    let mut rows: Vec<[f64; 6]> = (0..n)
        .map(|k| {
            let (s, c) = (std::f64::consts::TAU * k as f64 / n as f64).sin_cos();
            let (ri, ro) = (radius - width / 2.0, radius + width / 2.0);
            [radius * c, radius * s, ri * c, ri * s, ro * c, ro * s]
        })
        .collect();
    rows.push(rows[0]);
    rows
}

/// Runs `f` on another thread and fails if it takes longer than `secs` (a hang stays a
/// failure instead of stalling the test run).
fn within<T: Send + 'static>(secs: f64, what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = std::time::Instant::now();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(std::time::Duration::from_secs_f64(secs)) {
        Ok(v) => v,
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => panic!("{what}: still running after {secs} s"),
        Err(_) => panic!("{what}: panicked after {:.2} s", t0.elapsed().as_secs_f64()),
    }
}

/// The grids' answers equal the exact ones on a lattice over the track and around it.
fn assert_grids_exact(t: &Track, n: usize) {
    let (lo, hi) = t.bounds();
    let pad = 0.1 * (hi.x - lo.x).max(hi.y - lo.y);
    for a in 0..n {
        for b in 0..n {
            let p = Vec2::new(
                lo.x - pad + (hi.x - lo.x + 2.0 * pad) * (a as f64 + 0.37) / n as f64,
                lo.y - pad + (hi.y - lo.y + 2.0 * pad) * (b as f64 + 0.61) / n as f64,
            );
            for line in [t.center(), t.inner_border(), t.outer_border()] {
                assert_eq!(line.project(p), line.project_brute_force(p), "{} at {p:?}", t.name());
            }
            assert_eq!(t.on_road(p), t.on_road_exact(p), "{} at {p:?}", t.name());
        }
    }
}

#[test]
fn scaled_up_tracks_load_in_bounded_time_or_are_rejected() {
    let rows = raw_rows("reInvent2019_wide");
    // ×1e3 spans 7.3 km, inside MAX_COORDINATE: it loads, on coarser grids.
    let big = within(5.0, "×1e3", {
        let r = scaled(&rows, 1e3);
        move || Track::from_rows("x1e3", "x1e3.csv", r, LoadOptions::default())
    })
    .unwrap();
    assert!((big.length() - 1e3 * wide().length()).abs() < 1e-6 * big.length());
    assert_grids_exact(&big, 60);
    for k in [1e6, 1e9, 1e300] {
        let r = scaled(&rows, k);
        let e = within(5.0, &format!("×{k:e}"), move || {
            Track::from_rows("t", "huge.csv", r, LoadOptions::default())
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("huge.csv") && e.contains("row 0, column 0") && e.contains("beyond ±10000 m"),
            "×{k:e}: {e}"
        );
    }
}

#[test]
fn row_count_is_bounded() {
    let e = within(5.0, "100k rows", || {
        Track::from_rows("t", "many.csv", circle_rows(100_000, 10.0, 1.0), LoadOptions::default())
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("many.csv") && e.contains("100001 rows") && e.contains("at most 10000"),
        "{e}"
    );
    // The largest accepted file still loads in bounded time, on grids that stay exact.
    let t = within(20.0, "MAX_ROWS rows", || {
        Track::from_rows(
            "t",
            "max.csv",
            circle_rows(MAX_ROWS - 1, 10.0, 1.0),
            LoadOptions::default(),
        )
    })
    .unwrap();
    assert_grids_exact(&t, 12);
    let text: String = circle_rows(MAX_ROWS + 1, 10.0, 1.0)
        .iter()
        .map(|r| format!("{},{},{},{},{},{}\n", r[0], r[1], r[2], r[3], r[4], r[5]))
        .collect();
    let e = Track::from_csv_str("many.csv", &text, LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("many.csv") && e.contains("more than 10000 rows"), "{e}");
}

#[test]
fn grid_cells_past_the_candidate_budget_scan_everything() {
    let mut line = TrackLine::new(
        circle_rows(400, 5.0, 1.0)
            .iter()
            .map(|r| Vec2::new(r[0], r[1]))
            .collect(),
    );
    let full = SegmentGrid::build(line.points());
    line.grid = SegmentGrid::build_capped(line.points(), full.segs.len() / 3);
    let g = &line.grid;
    let empty = g.starts.windows(2).filter(|w| w[0] == w[1]).count();
    assert!(empty > 0 && empty < g.nx * g.ny, "{empty} of {} cells", g.nx * g.ny);
    for a in 0..80 {
        for b in 0..80 {
            let p = Vec2::new(
                -7.0 + 14.0 * (a as f64 + 0.3) / 80.0,
                -7.0 + 14.0 * (b as f64 + 0.7) / 80.0,
            );
            assert_eq!(line.project(p), line.project_brute_force(p), "{p:?}");
        }
    }
}

#[test]
fn hairline_tracks_are_rejected() {
    // Borders 1e-9 m apart at every row.
    let hair: Vec<[f64; 6]> = rect_rows()
        .iter()
        .map(|r| {
            let (cx, cy) = (r[0], r[1]);
            let (dx, dy) = ((r[2] - cx).signum() * 0.5e-9, (r[3] - cy).signum() * 0.5e-9);
            [
                cx,
                cy,
                cx + dx * 0.5f64.sqrt(),
                cy + dy * 0.5f64.sqrt(),
                cx - dx * 0.5f64.sqrt(),
                cy - dy * 0.5f64.sqrt(),
            ]
        })
        .collect();
    let e = Track::from_rows("t", "hair.csv", hair, LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("hair.csv") && e.contains("row 0") && e.contains("1.000e-9 m wide") && e.contains("0.3 m"),
        "{e}"
    );
    // Wide at every row, but an outer vertex comes within 5 cm of the inner border.
    let mut pinched = rect_rows();
    pinched.insert(1, [2.0, 0.0, 3.0, 0.5, 1.0, 0.45]);
    let e = Track::from_rows("t", "pinch.csv", pinched, LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("pinch.csv") && e.contains("row 1") && e.contains("5.000e-2 m wide") && e.contains("inner border"),
        "{e}"
    );
    // A track just wider than the limit loads.
    Track::from_rows("t", "ok.csv", circle_rows(64, 3.0, 0.31), LoadOptions::default()).unwrap();
}

#[test]
fn identical_rows_count_as_one_distinct_point() {
    for sanitize in [true, false] {
        let rows = vec![[1.0, 2.0, 1.0, 2.5, 1.0, 1.5]; 10];
        let e = Track::from_rows(
            "t",
            "same.csv",
            rows,
            LoadOptions {
                sanitize_waypoints: sanitize,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("same.csv") && e.contains("only 1 distinct centre point;"),
            "{e}"
        );
    }
    // Alternating between two points is two distinct points, however many rows.
    let (a, b) = ([0.0, 0.0, 0.0, 0.5, 0.0, -0.5], [1.0, 0.0, 1.0, 0.5, 1.0, -0.5]);
    let e = Track::from_rows("t", "ab.csv", vec![a, b, a, b, a], LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("only 2 distinct centre points"), "{e}");
}

#[test]
fn csv_quirks() {
    let opts = LoadOptions::default();
    let body: String = rect_rows()
        .iter()
        .map(|r| format!("{},{},{},{},{},{}\n", r[0], r[1], r[2], r[3], r[4], r[5]))
        .collect();
    // A byte-order mark, CRLF line ends, comments before the header.
    let text = format!("\u{feff}{}", body.replace('\n', "\r\n"));
    assert_eq!(
        Track::from_csv_str("bom.csv", &text, opts).unwrap().waypoints().len(),
        5
    );
    let text = format!("# exported\ncx,cy,ix,iy,ox,oy\n{body}");
    assert_eq!(
        Track::from_csv_str("hdr.csv", &text, opts).unwrap().waypoints().len(),
        5
    );
    // A first line with numbers and a typo is a broken row, not a header.
    let text = format!("0,0,0.5,0.5,-0.5,-0.5x\n{body}");
    let e = Track::from_csv_str("typo.csv", &text, opts).unwrap_err().to_string();
    assert!(e.contains("typo.csv") && e.contains("line 1"), "{e}");
    // A megabyte-long line is quoted by its start only.
    let text = format!("{body}{}\n", "9,".repeat(500_000));
    let e = Track::from_csv_str("long.csv", &text, opts).unwrap_err().to_string();
    assert!(e.contains("long.csv") && e.contains("line 6") && e.len() < 300, "{e}");
    let text = format!("{body}1,2,3,4,5,6,x\n");
    let e = Track::from_csv_str("cols.csv", &text, opts).unwrap_err().to_string();
    assert!(e.contains("line 6") && e.contains("not six"), "{e}");
}

/// A valid `.npy` header with `shape` and `descr` replaced by the given text.
fn npy_with_header(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut header = dict.to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_headers_that_npyz_trusts_are_checked_first() {
    let opts = LoadOptions::default();
    let data: Vec<u8> = rect_rows().iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    let good = npy_with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (5, 6), }", &data);
    Track::from_npy_bytes("good.npy", &good, opts).unwrap();
    let cases = [
        // Dimensions whose product overflows u64 (npyz multiplies them unchecked).
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 6), }",
            "product",
        ),
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (0, 4294967296, 4294967296), }",
            "product",
        ),
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (99999999999999999999999, 6), }",
            "product",
        ),
        // More rows than the data holds, or than are accepted.
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (9, 6), }",
            "truncated",
        ),
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (123456789, 6), }",
            "at most 10000",
        ),
        ("{'descr': '<i8', 'fortran_order': False, 'shape': (5, 6), }", "float64"),
    ];
    for (dict, expect) in cases {
        let bytes = npy_with_header(dict, &data);
        let e = within(5.0, dict, move || Track::from_npy_bytes("h.npy", &bytes, opts))
            .unwrap_err()
            .to_string();
        assert!(e.contains("h.npy") && e.contains(expect), "{dict}: {e}");
    }
    // Deep nesting (the header parser recurses per bracket).
    let deep = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': {}6{}, }}",
        "(".repeat(3000),
        ")".repeat(3000)
    );
    let e = Track::from_npy_bytes("deep.npy", &npy_with_header(&deep, &data), opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("deep.npy") && e.contains("3001 deep"), "{e}");
    // A header length beyond the file, and one beyond numpy's limit (version 2: u32).
    let mut cut = good.clone();
    cut.truncate(40);
    let e = Track::from_npy_bytes("cut.npy", &cut, opts).unwrap_err().to_string();
    assert!(e.contains("cut.npy") && e.contains("truncated"), "{e}");
    let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
    v2.extend_from_slice(&u32::MAX.to_le_bytes());
    let e = Track::from_npy_bytes("v2.npy", &v2, opts).unwrap_err().to_string();
    assert!(e.contains("v2.npy") && e.contains("4294967295 bytes"), "{e}");
}

#[test]
fn from_path_refuses_what_is_not_a_track_file() {
    let opts = LoadOptions::default();
    let e = Track::from_path(Path::new("/dev/zero"), opts).unwrap_err().to_string();
    assert!(e.contains("/dev/zero") && e.contains(".npy or .csv"), "{e}");
    let dir = std::env::temp_dir().join(format!("racer-track-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("d.csv")).unwrap();
    let e = Track::from_path(&dir.join("d.csv"), opts).unwrap_err().to_string();
    assert!(e.contains("d.csv"), "{e}");
    let big = dir.join("big.csv");
    std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
    let e = Track::from_path(&big, opts).unwrap_err().to_string();
    assert!(e.contains("big.csv") && e.contains("larger than 16 MiB"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn border_crossing_search_matches_the_quadratic_scan() {
    // The sweep must report the same (lowest) pair as trying every pair in order.
    fn quadratic(a: &[Vec2], b: &[Vec2], same: bool) -> Option<(usize, usize)> {
        let n = a.len() - 1;
        for i in 0..n {
            for j in 0..b.len() - 1 {
                if same && (j < i + 2 || (i == 0 && j == n - 1)) {
                    continue;
                }
                if segments_cross(a[i], a[i + 1], b[j], b[j + 1]) {
                    return Some((i, j));
                }
            }
        }
        None
    }
    let mut rng = rand_pcg::Pcg64::new(7, 11);
    use rand::Rng;
    for case in 0..300 {
        let n = 4 + case % 40;
        let mut pts: Vec<Vec2> = (0..n)
            .map(|_| Vec2::new(rng.gen_range(0.0..10.0), rng.gen_range(0.0..10.0)))
            .collect();
        pts.push(pts[0]);
        let mut other: Vec<Vec2> = (0..n)
            .map(|_| Vec2::new(rng.gen_range(0.0..10.0), rng.gen_range(0.0..10.0)))
            .collect();
        other.push(other[0]);
        assert_eq!(first_crossing(&pts, &pts, true), quadratic(&pts, &pts, true));
        assert_eq!(first_crossing(&pts, &other, false), quadratic(&pts, &other, false));
    }
}

proptest! {
    #[test]
    fn projection_is_the_nearest_point(px in 0.0..8.0f64, py in 0.0..5.5f64) {
        let t = wide();
        let p = Vec2::new(px, py);
        let proj = t.center().project(p);
        // No vertex and no sampled point is nearer than the projection.
        let pts = t.center().points();
        for w in pts.windows(2) {
            for k in 0..=8 {
                let q = w[0].lerp(w[1], k as f64 / 8.0);
                prop_assert!(p.dist(q) + 1e-9 >= proj.dist);
            }
        }
        // The projected point is at arc length s.
        prop_assert!((t.center().point_at(proj.s) - proj.point).norm() < 1e-9);
    }

    #[test]
    fn grid_projection_equals_brute_force(px in -2.0..10.0f64, py in -2.0..7.5f64) {
        for name in ["reInvent2019_wide", "Vegas_track"] {
            let t = cached(name);
            let p = Vec2::new(px, py);
            for line in [t.center(), t.inner_border(), t.outer_border(), t.inner_lane()] {
                prop_assert_eq!(line.project(p), line.project_brute_force(p));
            }
        }
    }

    #[test]
    fn road_grid_equals_polygon_test(px in -1.0..9.5f64, py in -1.0..7.0f64) {
        for name in ["reInvent2019_wide", "reInvent2019_track"] {
            let t = cached(name);
            let p = Vec2::new(px, py);
            prop_assert_eq!(t.on_road(p), t.on_road_exact(p));
        }
    }

    #[test]
    fn reversed_projection_mirrors_arc_length(s in 0.01..16.6f64) {
        let t = wide();
        let r = wide_reversed();
        let p = t.center().point_at(s);
        let sf = t.locate(p).s;
        let sr = r.locate(p).s;
        prop_assert!(((sf + sr) - t.length()).abs() < 1e-6, "sf {} sr {}", sf, sr);
    }

    #[test]
    fn closest_waypoints_bracket_the_projection(s in 0.0..16.63f64) {
        let t = wide();
        let loc = t.locate(t.center().point_at(s));
        let [prev, next] = loc.closest_waypoints;
        let nd = t.ndists();
        prop_assert!(nd[prev] <= loc.ndist);
        if next != 0 { prop_assert!(loc.ndist < nd[next]); }
        prop_assert_eq!(next, (prev + 1) % nd.len());
    }

    #[test]
    fn left_of_center_flips_with_direction(s in 0.0..16.63f64, off in 0.05..0.45f64) {
        let t = wide();
        let r = wide_reversed();
        let c = t.center().point_at(s);
        let left = t.center().direction_at(s).perp();
        let p = c + left * off;   // left of travel in the forward (CCW) direction
        prop_assert!(t.locate(p).is_left_of_center);
        prop_assert!(!r.locate(p).is_left_of_center);
        let q = c - left * off;
        prop_assert!(!t.locate(q).is_left_of_center);
        prop_assert!(r.locate(q).is_left_of_center);
    }
}
