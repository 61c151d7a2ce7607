//! The racer command-line program as a library: [`run`] parses arguments, runs one command
//! and prints the error chain once on failure. The work lives in the library crates
//! (racer-sim, racer-rl). Two front ends call it: the `racer` binary built from source
//! (`src/main.rs`) and the `racer` command of the Python package (`racer-py-train`), which runs
//! it inside the user's Python with the libtorch of their `torch`.

pub mod analysis;
mod commands;
mod drfc;
mod evaluation;
mod experiment;
mod export;
mod files;
mod live;
mod pictures;
mod progress;
mod results;
mod run_lock;
mod simtrace;
mod stats;
mod tables;
mod training;
mod view;

use clap::{Parser, Subcommand};
use std::ffi::OsString;

/// Train and evaluate AWS DeepRacer agents on a fast Rust simulator.
#[derive(Parser)]
#[command(name = "racer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Drive one lap with the scripted pure-pursuit driver; write a sim-trace CSV, a top-down
    /// PNG and the camera images.
    Drive(commands::drive::DriveArgs),
    /// Read base_link poses `x,y,yaw_deg` from stdin; print the AWS reward parameters of each
    /// as one JSON line (progress as on the first step of an episode started at waypoint 0).
    Probe(commands::probe::ProbeArgs),
    /// Measure simulator steps per second (time trial with cameras + LiDAR on one core and on
    /// all cores, object avoidance, head-to-bot, sensors off).
    BenchSim(commands::bench_sim::BenchSimArgs),
    /// Measure the learner: forward latency, one PPO minibatch step with the paper's network
    /// at 2×120×160, whole PPO iterations on the simulator, FLOP/s.
    BenchLearn(commands::bench_learn::BenchLearnArgs),
    /// Train one experiment (TOML) into a stage directory: checkpoints, progress.csv/jsonl,
    /// TensorBoard events, DONE.
    Train(commands::train::TrainArgs),
    /// A DeepRacer-for-Cloud model folder as a racer experiment TOML.
    ImportDrfc(commands::import_drfc::ImportDrfcArgs),
    /// Run a manifest's stages in dependency order (resuming an interrupted run), then the
    /// final evaluation.
    Pipeline(commands::pipeline::PipelineArgs),
    /// Evaluate a checkpoint on one track and race type (deterministic policy, N spread
    /// starts, bootstrap 95 % intervals); writes results.json and results.md.
    Eval(commands::eval::EvalArgs),
    /// A checkpoint as a DeepRacer model folder for the car: model_metadata.json, a frozen
    /// TensorFlow graph (agent/model.pb), model.onnx, and the .tar.gz the car uploads.
    Export(commands::export::ExportArgs),
    /// A league-format race: N laps, off-track and crash resets after a time penalty, the
    /// total and lap times, resets and penalties (race.json, race.md, sim-trace.csv, --gif).
    Race(commands::race::RaceArgs),
    /// Draw the paper's figures (PNG + SVG) and write report.md (Table 6, training metrics)
    /// from a run directory (`<stage>/progress.csv`, `eval/results.json`).
    Report(commands::report::ReportArgs),
    /// Film one deterministic evaluation episode of a checkpoint as an animated GIF: top-down
    /// track with the car, its trail, obstacles, bots and the racing line, and the camera
    /// images it saw.
    Video(commands::video::VideoArgs),
    /// List the built-in tracks (all 127 of the DeepRacer simapp): length, road width,
    /// waypoints, direction; `--json` for machine-readable output, `--sheet OUT.png` draws
    /// them all as a grid of top-down thumbnails.
    Tracks(commands::tracks::TracksArgs),
    /// The racing line of a track (minimum curvature, the car's margin from the
    /// borders) with its speed profile and lap time: line.csv (x, y, distance, offset,
    /// curvature, speed) for reward functions and line.png coloured by speed.
    Line(commands::line::LineArgs),
    /// Serve a local web page of a run directory on 127.0.0.1: the reward graph, a live
    /// picture of a training env with its cameras and LiDAR, steps/s and ETA, Table 6 and the
    /// league table, and per-iteration analysis of the training sim-traces.
    View(view::ViewArgs),
}

/// Runs the program on `args` (the first one is the program's name, as in `std::env::args`)
/// and returns its exit status: 0 on success (and for `--help`), 2 for a usage or command
/// error, whose message is already printed to stderr.
pub fn run<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0; usage errors to stderr with 2.
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(2);
        }
    };
    let result = match cli.command {
        Command::Drive(a) => commands::drive::run(a),
        Command::Probe(a) => commands::probe::run(a),
        Command::BenchSim(a) => commands::bench_sim::run(a),
        Command::BenchLearn(a) => commands::bench_learn::run(a),
        Command::Train(a) => commands::train::run(a),
        Command::ImportDrfc(a) => commands::import_drfc::run(a),
        Command::Pipeline(a) => commands::pipeline::run(a),
        Command::Eval(a) => commands::eval::run(a),
        Command::Race(a) => commands::race::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Report(a) => commands::report::run(a),
        Command::Video(a) => commands::video::run(a),
        Command::Tracks(a) => commands::tracks::run(a),
        Command::Line(a) => commands::line::run(a),
        Command::View(a) => view::run(a),
    };
    match result {
        Ok(()) => 0,
        Err(err) => {
            if err.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return 0;
            }
            eprintln!("racer: error: {err:#}");
            2
        }
    }
}
