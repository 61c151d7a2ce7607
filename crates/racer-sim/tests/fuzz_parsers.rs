//! Property-based fuzzing of everything that reads user input: track CSV text, track `.npy`
//! bytes and the environment's TOML config. The one property is "an error or a usable
//! value, in bounded time": no panic, no hang, no unbounded allocation. Every call runs on
//! its own thread under a deadline, so a hang fails the case instead of stalling the run.
//!
//! Inputs are both unstructured (arbitrary text and bytes, which mostly exercise the first
//! rejection) and structured-but-perturbed (real tracks and valid configs with values
//! swapped for extremes), which get past the syntax into validation and loading.

use proptest::prelude::*;
use proptest::test_runner::TestCaseError;
use racer_sim::config::EnvConfig;
use racer_sim::scenario::RaceType;
use racer_sim::track::{LoadOptions, Track, MAX_COORDINATE};
use racer_sim::Actions;
use racer_sim::{EnvShared, RacerEnv};
use std::time::{Duration, Instant};

/// Inputs generated per fuzz target (there are six targets). `RACER_FUZZ_CASES=<n>` runs
/// more for a deeper search.
pub const FUZZ_CASES: u32 = 512;

/// Longest one parse may take. Loading the largest accepted tracks takes well under this.
const PARSE_LIMIT: Duration = Duration::from_secs(2);

/// Longest building an environment from a valid config and stepping it may take: the
/// camera's texture and ray tables dominate, about 1.5 s for a 2048 × 2048 stereo pair.
const ENV_LIMIT: Duration = Duration::from_secs(15);

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("RACER_FUZZ_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(FUZZ_CASES),
        // Shrinking a hang costs a deadline per attempt; a short search is enough to report.
        max_shrink_iters: 64,
        ..ProptestConfig::default()
    }
}

/// Runs `f` on a fresh thread, failing the case if it panics or takes longer than `limit`.
fn bounded<T: Send + 'static>(
    what: &str,
    limit: Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, TestCaseError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = Instant::now();
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
        let _ = tx.send(r);
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => {
            let took = t0.elapsed();
            prop_assert!(took <= limit, "{}: took {:?} (limit {:?})", what, took, limit);
            Ok(v)
        }
        Ok(Err(p)) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            Err(TestCaseError::fail(format!("{what}: panicked: {msg}")))
        }
        Err(_) => Err(TestCaseError::fail(format!("{what}: still running after {limit:?}"))),
    }
}

// ---------------------------------------------------------------------------------------
// Tracks.

type Row = [f64; 6];

/// A built-in track's rows as stored in the file.
fn raw_rows(name: &str) -> Vec<Row> {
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

fn base_tracks() -> &'static [Vec<Row>] {
    static BASES: std::sync::OnceLock<Vec<Vec<Row>>> = std::sync::OnceLock::new();
    BASES.get_or_init(|| {
        let mut circle: Vec<Row> = (0..16)
            .map(|k| {
                let (s, c) = (std::f64::consts::TAU * k as f64 / 16.0).sin_cos();
                [3.0 * c, 3.0 * s, 2.5 * c, 2.5 * s, 3.5 * c, 3.5 * s]
            })
            .collect();
        circle.push(circle[0]);
        vec![
            raw_rows("reInvent2019_wide"),
            raw_rows("Vegas_track"),
            raw_rows("Oval_track"),
            circle,
        ]
    })
}

/// Values that break naive arithmetic.
fn nasty_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        Just(1e300),
        Just(-1e300),
        Just(MAX_COORDINATE),
        Just(-MAX_COORDINATE),
        Just(MAX_COORDINATE * (1.0 + 1e-15)),
        Just(1e-9),
        any::<f64>(),
        -100.0..100.0f64,
    ]
}

fn scale_factor() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(1e-12),
        Just(1e-3),
        Just(0.1),
        Just(-1.0),
        Just(1e3),
        Just(1.3e3),
        Just(1e6),
        Just(1e9),
        Just(1e300),
        0.05..20.0f64,
        -1e4..1e4f64,
    ]
}

#[derive(Debug, Clone)]
enum RowOp {
    Scale(f64),
    Translate(f64, f64),
    SetCell(usize, usize, f64),
    Truncate(usize),
    Duplicate(usize, usize),
    DropClosing,
    Reverse,
    SwapBorders,
    /// Borders moved towards the centre by this fraction (1: zero width).
    Squash(f64),
    Jitter(usize, f64, f64),
    /// Resample every row `k` times by linear interpolation (denser tracks).
    Densify(usize),
}

fn row_op() -> impl Strategy<Value = RowOp> {
    prop_oneof![
        scale_factor().prop_map(RowOp::Scale),
        (nasty_f64(), -50.0..50.0f64).prop_map(|(x, y)| RowOp::Translate(x, y)),
        (any::<usize>(), 0..6usize, nasty_f64()).prop_map(|(r, c, v)| RowOp::SetCell(r, c, v)),
        (0..8usize).prop_map(RowOp::Truncate),
        (any::<usize>(), 1..50usize).prop_map(|(r, k)| RowOp::Duplicate(r, k)),
        Just(RowOp::DropClosing),
        Just(RowOp::Reverse),
        Just(RowOp::SwapBorders),
        prop_oneof![Just(1.0), Just(0.9999), Just(0.75), 0.0..1.0f64].prop_map(RowOp::Squash),
        (any::<usize>(), -3.0..3.0f64, -3.0..3.0f64).prop_map(|(r, x, y)| RowOp::Jitter(r, x, y)),
        (1..40usize).prop_map(RowOp::Densify),
    ]
}

fn apply(rows: &mut Vec<Row>, op: &RowOp) {
    let n = rows.len();
    match *op {
        RowOp::Scale(k) => rows.iter_mut().for_each(|r| *r = r.map(|v| v * k)),
        RowOp::Translate(dx, dy) => rows.iter_mut().for_each(|r| {
            for c in 0..3 {
                r[2 * c] += dx;
                r[2 * c + 1] += dy;
            }
        }),
        RowOp::SetCell(r, c, v) if n > 0 => rows[r % n][c] = v,
        RowOp::Truncate(k) => rows.truncate(k),
        RowOp::Duplicate(r, k) if n > 0 => {
            let row = rows[r % n];
            rows.splice(r % n..r % n, std::iter::repeat_n(row, k));
        }
        RowOp::DropClosing => {
            rows.pop();
        }
        RowOp::Reverse => rows.reverse(),
        RowOp::SwapBorders => rows.iter_mut().for_each(|r| *r = [r[0], r[1], r[4], r[5], r[2], r[3]]),
        RowOp::Squash(f) => rows.iter_mut().for_each(|r| {
            for c in [2, 4] {
                r[c] += (r[0] - r[c]) * f;
                r[c + 1] += (r[1] - r[c + 1]) * f;
            }
        }),
        RowOp::Jitter(r, dx, dy) if n > 0 => {
            let row = &mut rows[r % n];
            for c in 0..3 {
                row[2 * c] += dx;
                row[2 * c + 1] += dy;
            }
        }
        RowOp::Densify(k) if n > 1 => {
            let mut out = Vec::with_capacity(n * k);
            for w in rows.windows(2) {
                for s in 0..k {
                    let t = s as f64 / k as f64;
                    out.push(std::array::from_fn(|c| w[0][c] + (w[1][c] - w[0][c]) * t));
                }
            }
            out.push(rows[n - 1]);
            *rows = out;
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
struct CsvStyle {
    header: bool,
    bom: bool,
    crlf: bool,
    comment: bool,
    padding: &'static str,
}

fn csv_style() -> impl Strategy<Value = CsvStyle> {
    (
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
        prop_oneof![Just(""), Just(" "), Just("\t")],
    )
        .prop_map(|(header, bom, crlf, comment, padding)| CsvStyle {
            header,
            bom,
            crlf,
            comment,
            padding,
        })
}

fn to_csv(rows: &[Row], style: &CsvStyle) -> String {
    let nl = if style.crlf { "\r\n" } else { "\n" };
    let mut s = String::new();
    if style.bom {
        s.push('\u{feff}');
    }
    if style.comment {
        s.push_str("# generated");
        s.push_str(nl);
    }
    if style.header {
        s.push_str("center_x,center_y,inner_x,inner_y,outer_x,outer_y");
        s.push_str(nl);
    }
    for r in rows {
        let fields: Vec<String> = r.iter().map(|v| format!("{}{v:?}", style.padding)).collect();
        s.push_str(&fields.join(","));
        s.push_str(nl);
    }
    s
}

/// What a loaded track must satisfy, however odd its file was.
fn check_track(t: &Track) -> Result<(), TestCaseError> {
    prop_assert!(t.length().is_finite() && t.length() > 0.0, "length {}", t.length());
    let (lo, hi) = t.bounds();
    for v in [lo.x, lo.y, hi.x, hi.y] {
        prop_assert!(v.abs() <= MAX_COORDINATE, "bound {} beyond MAX_COORDINATE", v);
    }
    for k in 0..8 {
        let p = t.center().point_at(t.length() * k as f64 / 8.0);
        let loc = t.locate(p);
        prop_assert!(loc.distance_from_center.is_finite() && loc.track_width.is_finite());
        let _ = t.on_road(p);
    }
    Ok(())
}

fn load_csv(name: &str, text: String) -> Result<(), TestCaseError> {
    let what = format!("from_csv_str({name})");
    let r = bounded(&what, PARSE_LIMIT, move || {
        Track::from_csv_str("fuzz.csv", &text, LoadOptions::default()).map(|t| {
            let r = t.reversed();
            (t, r)
        })
    })?;
    match r {
        Ok((t, rev)) => {
            check_track(&t)?;
            check_track(&rev)
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.contains("fuzz.csv"), "error does not name the file: {}", msg);
            Ok(())
        }
    }
}

// ---------------------------------------------------------------------------------------
// .npy bytes.

fn npy_bytes(descr: &str, fortran: bool, shape: &str, data: &[u8]) -> Vec<u8> {
    let order = if fortran { "True" } else { "False" };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': {order}, 'shape': {shape}, }}");
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len().min(u16::MAX as usize) as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[derive(Debug, Clone)]
enum ByteOp {
    Xor(usize, u8),
    Truncate(usize),
    Append(Vec<u8>),
    Version(u8, u8),
    HeaderLen(u32),
}

fn byte_op() -> impl Strategy<Value = ByteOp> {
    prop_oneof![
        (any::<usize>(), 1..=255u8).prop_map(|(i, x)| ByteOp::Xor(i, x)),
        any::<usize>().prop_map(ByteOp::Truncate),
        proptest::collection::vec(any::<u8>(), 1..64).prop_map(ByteOp::Append),
        (0..5u8, 0..3u8).prop_map(|(a, b)| ByteOp::Version(a, b)),
        prop_oneof![
            Just(0u32),
            Just(1),
            Just(118),
            Just(u16::MAX as u32),
            Just(u32::MAX),
            any::<u32>()
        ]
        .prop_map(ByteOp::HeaderLen),
    ]
}

fn apply_bytes(b: &mut Vec<u8>, op: &ByteOp) {
    match op {
        ByteOp::Xor(i, x) if !b.is_empty() => {
            // Mostly the header, where a flipped byte changes the meaning most.
            let n = b.len().min(128);
            let i = if i % 4 == 0 { i % b.len() } else { i % n };
            b[i] ^= x;
        }
        ByteOp::Truncate(k) => b.truncate(k % (b.len() + 1)),
        ByteOp::Append(extra) => b.extend_from_slice(extra),
        ByteOp::Version(major, minor) if b.len() >= 8 => {
            b[6] = *major;
            b[7] = *minor;
        }
        ByteOp::HeaderLen(len) if b.len() >= 12 => {
            if b[6] == 1 {
                b[8..10].copy_from_slice(&(*len as u16).to_le_bytes());
            } else {
                b[8..12].copy_from_slice(&len.to_le_bytes());
            }
        }
        _ => {}
    }
}

fn descr() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => Just("<f8".to_string()),
        2 => Just("<f4".to_string()),
        1 => Just(">f8".to_string()),
        1 => Just("<f2".to_string()),
        1 => Just("<i8".to_string()),
        1 => Just("|u1".to_string()),
        1 => Just("|O".to_string()),
        1 => Just("<c16".to_string()),
        1 => Just("<U10".to_string()),
        1 => Just("<f99999999999999999999".to_string()),
        1 => "[<>|=]?[a-zA-Z][0-9]{0,6}",
    ]
}

fn shape_text(rows: usize) -> impl Strategy<Value = String> {
    prop_oneof![
        4 => Just(format!("({rows}, 6)")),
        1 => Just(format!("({rows},6)")),
        1 => Just(format!("[{rows}, 6]")),
        1 => Just(format!("({}, 6)", rows + 1)),
        1 => Just(format!("({}, 6)", rows.saturating_sub(1))),
        1 => Just("(6, 6, 6)".to_string()),
        1 => Just("(0, 6)".to_string()),
        1 => Just("()".to_string()),
        1 => "\\([0-9]{1,25}, ?[0-9]{1,25}\\)",
        1 => "\\(([0-9]{1,20}, ){0,8}[0-9]{1,20}\\)",
        1 => "[\\[\\](),0-9 L_-]{0,40}",
    ]
}

fn load_npy(bytes: Vec<u8>) -> Result<(), TestCaseError> {
    let r = bounded("from_npy_bytes", PARSE_LIMIT, move || {
        Track::from_npy_bytes("fuzz.npy", &bytes, LoadOptions::default())
    })?;
    match r {
        Ok(t) => check_track(&t),
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.contains("fuzz.npy"), "error does not name the file: {}", msg);
            Ok(())
        }
    }
}

// ---------------------------------------------------------------------------------------
// Environment config.

/// What a config key holds, to generate values of the right type most of the time (a
/// wrong type only ever reaches the deserializer's type check).
#[derive(Debug, Clone, Copy)]
enum Kind {
    Bool,
    Count,
    Float,
    Fraction,
    World,
    Reward,
    Layout,
    CarModel,
    Sensors,
    Positions,
    Actions,
    Unknown,
}

/// Every key the config accepts (as `table.key` for the sub-tables), a few of the simapp
/// aliases, and keys it must reject.
const CONFIG_KEYS: &[(&str, Kind)] = &[
    ("world_name", Kind::World),
    ("WORLD_NAME", Kind::World),
    ("reverse_dir", Kind::Bool),
    ("change_start_position", Kind::Bool),
    ("alternate_driving_direction", Kind::Bool),
    ("round_robin_advance_dist", Kind::Fraction),
    ("start_position", Kind::Fraction),
    ("number_of_obstacles", Kind::Count),
    ("NUMBER_OF_OBSTACLES", Kind::Count),
    ("randomize_obstacle_locations", Kind::Bool),
    ("object_positions", Kind::Positions),
    ("OBJECT_POSITIONS", Kind::Positions),
    ("min_distance_between_obstacles", Kind::Float),
    ("number_of_bot_cars", Kind::Count),
    ("NUMBER_OF_BOT_CARS", Kind::Count),
    ("bot_car_speed", Kind::Float),
    ("BOT_CAR_SPEED", Kind::Float),
    ("randomize_bot_car_locations", Kind::Bool),
    ("min_distance_between_bot_cars", Kind::Float),
    ("is_lane_change", Kind::Bool),
    ("lower_lane_change_time", Kind::Float),
    ("upper_lane_change_time", Kind::Float),
    ("lane_change_distance", Kind::Float),
    ("penalty_seconds", Kind::Float),
    ("number_of_reverse_counts", Kind::Count),
    ("max_steps", Kind::Count),
    ("immobilized_steps", Kind::Count),
    ("immobilized_distance", Kind::Float),
    ("step_seconds", Kind::Fraction),
    ("sanitize_waypoints", Kind::Bool),
    ("reward_function", Kind::Reward),
    ("sensor", Kind::Sensors),
    ("SENSOR", Kind::Sensors),
    ("action_space", Kind::Actions),
    ("car.speed_time_constant", Kind::Float),
    ("car.steering_time_constant", Kind::Float),
    ("car.substeps", Kind::Count),
    ("car.min_speed", Kind::Float),
    ("car.max_speed", Kind::Float),
    ("car.max_steering_deg", Kind::Float),
    ("car.model", Kind::CarModel),
    ("car.model", Kind::CarModel),
    ("car.mass", Kind::Float),
    ("car.yaw_inertia", Kind::Float),
    ("car.cg_x", Kind::Float),
    ("car.friction", Kind::Float),
    ("car.cornering_stiffness", Kind::Float),
    ("car.drive_slip_stiffness", Kind::Float),
    ("car.dynamic_substeps", Kind::Count),
    ("lidar.layout", Kind::Layout),
    ("lidar.min_range", Kind::Float),
    ("lidar.max_range", Kind::Float),
    ("lidar.noise_std", Kind::Float),
    ("lidar.sector_clip", Kind::Float),
    ("camera.width", Kind::Count),
    ("camera.height", Kind::Count),
    ("camera.hfov", Kind::Float),
    ("camera.pitch_deg", Kind::Float),
    ("bogus", Kind::Unknown),
    ("car.bogus", Kind::Unknown),
];

fn strings(v: &'static [&'static str]) -> BoxedStrategy<toml::Value> {
    prop_oneof![4 => proptest::sample::select(v).prop_map(|s| s.to_string()), 1 => ".{0,12}"]
        .prop_map(toml::Value::String)
        .boxed()
}

fn count() -> BoxedStrategy<toml::Value> {
    prop_oneof![
        8 => proptest::sample::select(&[0i64, 1, 2, 3, 5, 6, 15, 20, 21, 50, 51, 1000, 2048, 2049][..]),
        1 => proptest::sample::select(&[-1i64, u32::MAX as i64, u32::MAX as i64 + 1, i64::MAX, i64::MIN][..]),
        1 => any::<i64>(),
    ]
    .prop_map(toml::Value::Integer)
    .boxed()
}

fn float() -> BoxedStrategy<toml::Value> {
    prop_oneof![2 => nasty_f64(), 2 => 0.0..1.0f64, 2 => 0.0..5.0f64, 1 => 0.0..200.0f64]
        .prop_map(toml::Value::Float)
        .boxed()
}

fn typed_value(kind: Kind) -> BoxedStrategy<toml::Value> {
    use toml::Value;
    let range = || {
        (nasty_f64(), nasty_f64(), any::<bool>()).prop_map(|(a, b, order)| {
            let (lo, hi) = if order { (a.min(b), a.max(b)) } else { (a, b) };
            let mut t = toml::Table::new();
            t.insert("low".into(), Value::Float(lo));
            t.insert("high".into(), Value::Float(hi));
            Value::Table(t)
        })
    };
    match kind {
        Kind::Bool => any::<bool>().prop_map(Value::Boolean).boxed(),
        Kind::Count => count(),
        Kind::Float => float(),
        Kind::Fraction => prop_oneof![3 => 0.0..1.0f64, 1 => nasty_f64()]
            .prop_map(Value::Float)
            .boxed(),
        Kind::World => strings(&[
            "reInvent2019_wide",
            "Oval_track",
            "reinvent_base",
            "reInvent2019_track_cw",
            "/dev/zero",
            "/dev/zero.npy",
            "/nonexistent/track.npy",
            "/tmp",
            "",
        ]),
        Kind::Reward => strings(&[
            "time_trial",
            "object_avoidance",
            "head_to_bot",
            "follow_center_line",
            "",
        ]),
        Kind::Layout => strings(&["uniform360", "simapp300", ""]),
        Kind::CarModel => strings(&["dynamic", "kinematic", "Dynamic", ""]),
        Kind::Sensors => proptest::collection::vec(
            proptest::sample::select(&["STEREO_CAMERAS", "FRONT_FACING_CAMERA", "LIDAR", "SECTOR_LIDAR"][..]),
            0..4,
        )
        .prop_map(|v| Value::Array(v.into_iter().map(|s| Value::String(s.into())).collect()))
        .boxed(),
        Kind::Positions => proptest::collection::vec(
            prop_oneof![
                (nasty_f64(), -2..3i64).prop_map(|(f, l)| Value::String(format!("{f},{l}"))),
                (0.0..1.0f64, prop_oneof![Just(1i64), Just(-1)])
                    .prop_map(|(f, l)| Value::Array(vec![Value::Float(f), Value::Integer(l)])),
                (nasty_f64(), any::<i64>()).prop_map(|(f, l)| Value::Array(vec![Value::Float(f), Value::Integer(l)])),
            ],
            0..80,
        )
        .prop_map(Value::Array)
        .boxed(),
        Kind::Actions => prop_oneof![
            proptest::collection::vec(
                (
                    prop_oneof![-30.0..30.0f64, nasty_f64()],
                    prop_oneof![0.1..4.0f64, nasty_f64()]
                )
                    .prop_map(|(a, v)| {
                        let mut t = toml::Table::new();
                        t.insert("steering_angle".into(), Value::Float(a));
                        t.insert("speed".into(), Value::Float(v));
                        Value::Table(t)
                    }),
                0..6,
            )
            .prop_map(Value::Array),
            (range(), range()).prop_map(|(a, v)| {
                let mut t = toml::Table::new();
                t.insert("steering_angle".into(), a);
                t.insert("speed".into(), v);
                Value::Table(t)
            }),
        ]
        .boxed(),
        Kind::Unknown => any_value(),
    }
}

/// Any TOML value, nested a little.
fn any_value() -> BoxedStrategy<toml::Value> {
    use toml::Value;
    let leaf = prop_oneof![
        count(),
        float(),
        any::<bool>().prop_map(Value::Boolean),
        ".{0,12}".prop_map(Value::String),
    ];
    leaf.prop_recursive(3, 16, 4, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..4).prop_map(Value::Array),
            proptest::collection::btree_map("[a-z_]{1,8}", inner, 0..3)
                .prop_map(|m| Value::Table(m.into_iter().collect())),
        ]
    })
    .boxed()
}

/// A key and a value for it: usually of the key's type, sometimes anything at all.
fn config_edit() -> impl Strategy<Value = (&'static str, toml::Value)> {
    (0..CONFIG_KEYS.len()).prop_flat_map(|i| {
        let (key, kind) = CONFIG_KEYS[i];
        (Just(key), prop_oneof![9 => typed_value(kind), 1 => any_value()])
    })
}

fn base_config(k: usize) -> EnvConfig {
    let mut c = EnvConfig::default();
    match k % 5 {
        0 => c.sensor = vec![],
        1 => c = c.with_race_type(RaceType::ObjectAvoidance),
        2 => {
            c = c.with_race_type(RaceType::HeadToBot);
            c.is_lane_change = true;
            c.sensor = vec![racer_sim::config::Sensor::SectorLidar];
        }
        3 => c.world_name = "Oval_track".into(),
        _ => c.sensor = vec![racer_sim::config::Sensor::Lidar],
    }
    c
}

fn set_key(table: &mut toml::Table, key: &str, v: toml::Value) {
    // An alias next to its field is a duplicate-field error; replace the field instead.
    if key.chars().all(|c| c.is_ascii_uppercase() || c == '_') {
        table.remove(&key.to_ascii_lowercase());
    }
    match key.split_once('.') {
        Some((outer, inner)) => {
            let t = table
                .entry(outer.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(t) = t {
                t.insert(inner.to_string(), v);
            } else {
                *t = v;
            }
        }
        None => {
            table.insert(key.to_string(), v);
        }
    }
}

/// Parses and validates `text`; a config that passes is built into an environment and
/// driven for a few steps.
fn parse_config(text: String, drive: bool) -> Result<(), TestCaseError> {
    let r = bounded("EnvConfig::from_toml_str", PARSE_LIMIT, move || {
        EnvConfig::from_toml_str(&text, "fuzz.toml")
    })?;
    let cfg = match r {
        Ok(cfg) => cfg,
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.contains("fuzz.toml"), "error does not name the file: {}", msg);
            return Ok(());
        }
    };
    prop_assert!(
        cfg.validate().is_ok(),
        "from_toml_str returned a config that fails validate()"
    );
    if !drive {
        return Ok(());
    }
    bounded("EnvShared::new + steps", ENV_LIMIT, move || -> Result<(), String> {
        let shared = match EnvShared::new(&cfg) {
            Ok(s) => s,
            // A valid config can still name a track that does not load.
            Err(e) => {
                return if e.to_string().contains("world_name") {
                    Ok(())
                } else {
                    Err(e.to_string())
                }
            }
        };
        let spec = shared.obs_spec().clone();
        let (mut f, mut u) = (vec![0f32; spec.f32_len], vec![0u8; spec.u8_len]);
        let mut env = RacerEnv::new(shared.clone(), 1, 0, 1);
        env.reset(&mut f, &mut u);
        for k in 0..12 {
            let steer = [(k as f32 * 0.37).sin(), 1.0];
            let index = [(k % 3) as i64];
            let cmd = match shared.action_space().type_name() {
                "continuous" => env.decode(&Actions::Continuous(&steer), 0),
                _ => env
                    .decode(&Actions::Discrete(&index), 0)
                    .or_else(|_| env.decode(&Actions::Discrete(&[0]), 0)),
            }
            .map_err(|e| e.to_string())?;
            let out = env.step(cmd, &mut f, &mut u).unwrap();
            if out.status.is_done() {
                env.reset(&mut f, &mut u);
            }
        }
        Ok(())
    })?
    .map_err(TestCaseError::fail)
}

// ---------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config())]

    #[test]
    fn csv_arbitrary_text(text in prop_oneof![
        ".{0,300}",
        "[0-9eE+.,\\- \n#a-fINnaty]{0,600}",
        proptest::collection::vec("[-+]?[0-9]{1,4}(\\.[0-9]{0,6})?(e[-+]?[0-9]{1,3})?", 0..60)
            .prop_map(|v| v.chunks(6).map(|c| c.join(",")).collect::<Vec<_>>().join("\n")),
    ]) {
        load_csv("arbitrary", text)?;
    }

    #[test]
    fn csv_perturbed_tracks(
        base in 0..4usize,
        ops in proptest::collection::vec(row_op(), 1..4),
        style in csv_style(),
    ) {
        let mut rows = base_tracks()[base].clone();
        for op in &ops {
            apply(&mut rows, op);
        }
        load_csv("perturbed", to_csv(&rows, &style))?;
    }

    #[test]
    fn npy_arbitrary_bytes(bytes in prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..400),
        proptest::collection::vec(any::<u8>(), 0..400).prop_map(|b| [&b"\x93NUMPY\x01\x00"[..], &b].concat()),
        (".{0,200}", proptest::collection::vec(any::<u8>(), 0..200)).prop_map(|(h, d)| {
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend_from_slice(&(h.len() as u16).to_le_bytes());
            b.extend_from_slice(h.as_bytes());
            b.extend_from_slice(&d);
            b
        }),
    ]) {
        load_npy(bytes)?;
    }

    #[test]
    fn npy_perturbed_tracks(
        base in 0..4usize,
        f32_data in any::<bool>(),
        fortran in prop_oneof![9 => Just(false), 1 => Just(true)],
        descr in descr(),
        shape in shape_text(112),
        row_ops in proptest::collection::vec(row_op(), 0..2),
        byte_ops in proptest::collection::vec(byte_op(), 0..3),
    ) {
        let mut rows = base_tracks()[base].clone();
        for op in &row_ops {
            apply(&mut rows, op);
        }
        let n = rows.len();
        let data: Vec<u8> = if f32_data {
            rows.iter().flatten().flat_map(|&v| (v as f32).to_le_bytes()).collect()
        } else {
            rows.iter().flatten().flat_map(|v| v.to_le_bytes()).collect()
        };
        // The generated shape assumes 112 rows; make the common case match the data.
        let shape = shape.replace("112", &n.to_string());
        let descr = match descr.as_str() {
            "<f8" | "<f4" => (if f32_data { "<f4" } else { "<f8" }).to_string(),
            _ => descr,
        };
        let mut bytes = npy_bytes(&descr, fortran, &shape, &data);
        for op in &byte_ops {
            apply_bytes(&mut bytes, op);
        }
        load_npy(bytes)?;
    }

    #[test]
    fn config_arbitrary_text(text in prop_oneof![
        ".{0,300}",
        "([a-z_]{1,12} = [-+0-9.e\"a-z\\[\\],{} ]{0,12}\n){0,8}",
        "(\\[[a-z]{1,6}\\]\n)?([A-Z_]{1,24} = [-+0-9.einaf]{1,10}\n){0,6}",
    ]) {
        parse_config(text, false)?;
    }

    #[test]
    fn config_perturbed_values(
        base in 0..5usize,
        edits in proptest::collection::vec(config_edit(), 1..5),
    ) {
        let mut table = match toml::Value::try_from(base_config(base)).unwrap() {
            toml::Value::Table(t) => t,
            _ => unreachable!(),
        };
        for (key, v) in edits {
            set_key(&mut table, key, v);
        }
        // Some generated values have no TOML text (e.g. a key only `toml` would reject).
        if let Ok(text) = toml::to_string(&table) {
            parse_config(text, true)?;
        }
    }
}

/// Deep nesting is where recursive parsers overflow their stack (an abort, not a panic).
#[test]
fn deeply_nested_inputs_are_errors() {
    for depth in [100, 10_000] {
        let text = format!("sensor = {}{}", "[".repeat(depth), "]".repeat(depth));
        assert!(EnvConfig::from_toml_str(&text, "deep.toml").is_err());
        let text = format!("a = {}", "{ a = ".repeat(depth));
        assert!(EnvConfig::from_toml_str(&text, "deep.toml").is_err());
    }
}
