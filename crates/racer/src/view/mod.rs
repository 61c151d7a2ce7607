//! `racer view`: a local web page that shows a run while it trains and afterwards — the
//! console's reward graph with the stage boundaries of a pipeline, a live picture of one
//! training env (the top-down track with the car, its trail, boxes and bots, beside the
//! camera images and LiDAR it sees), the stage's iteration, steps, steps/s and ETA, Table 6
//! and the league table, and an analysis page per stage and iteration drawn from the
//! training sim-traces.
//!
//! The server (axum on a one-thread tokio runtime, bound to 127.0.0.1 only) reads the run
//! directory at each request ([`run_dir`]) and serves one self-contained page
//! (`view/page.html`: plain JavaScript and canvas, no build step, nothing fetched from the
//! internet) that polls it. It shares nothing with a trainer but files: live frames come
//! from the trainer's own env 0 ([`crate::live`]) while a page watches, so the view can be
//! started, stopped and opened in any number of browsers without touching the run, and
//! `racer train --view` / `racer pipeline --view` serve the same page from inside the run.

pub mod run_dir;

use anyhow::Context;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use run_dir::RunDir;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// The page (HTML, CSS and JavaScript in one file).
const PAGE: &str = include_str!("page.html");

/// DeepRacer-for-Cloud's viewer port (`DR_WEBVIEWER_PORT`).
pub const DEFAULT_PORT: u16 = 8100;

/// `--view` and `--port` of `racer train` and `racer pipeline`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewFlags {
    /// Serve the live view of this run on http://127.0.0.1:PORT/ while it trains (see
    /// `racer view --help`).
    #[arg(long)]
    pub view: bool,
    /// The view's port (0: any free port).
    #[arg(long, default_value_t = DEFAULT_PORT, requires = "view")]
    pub port: u16,
}

/// What the page's server knows besides the files.
struct ViewState {
    run: RunDir,
    /// How an in-process run ended (`racer train --view`): the page says so.
    ended: Mutex<Option<String>>,
    /// Track outlines by (name, reversed), built once.
    tracks: Mutex<HashMap<(String, bool), Arc<serde_json::Value>>>,
}

/// A running view server.
pub struct ViewServer {
    state: Arc<ViewState>,
    url: String,
}

/// How long `--view` keeps serving after its run ended, so open pages read how it ended.
const LINGER: std::time::Duration = std::time::Duration::from_secs(4);

impl ViewServer {
    /// Binds 127.0.0.1:`port` now (a port in use is an error here, before any training
    /// starts) and serves `run` on a thread of its own until the process ends.
    pub fn start(run: RunDir, port: u16) -> anyhow::Result<ViewServer> {
        let listener = std::net::TcpListener::bind(("127.0.0.1", port)).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AddrInUse {
                anyhow::anyhow!(
                    "port {port} on 127.0.0.1 is in use (another `racer view`?): pass --port with \
                     another number, or --port 0 for any free one"
                )
            } else {
                anyhow::Error::new(e).context(format!("listening on 127.0.0.1:{port}"))
            }
        })?;
        listener.set_nonblocking(true).context("setting up the view's socket")?;
        let url = format!("http://{}/", listener.local_addr().context("the view's address")?);
        let state = Arc::new(ViewState {
            run,
            ended: Mutex::new(None),
            tracks: Mutex::new(HashMap::new()),
        });
        let app = router(Arc::clone(&state));
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .context("starting the view's runtime")?;
        std::thread::Builder::new()
            .name("racer-view".into())
            .spawn(move || {
                runtime.block_on(async move {
                    match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => {
                            if let Err(e) = axum::serve(l, app).await {
                                eprintln!("racer: the view server stopped: {e}");
                            }
                        }
                        Err(e) => eprintln!("racer: the view server could not start: {e}"),
                    }
                })
            })
            .context("starting the view's thread")?;
        Ok(ViewServer { state, url })
    }

    /// The page's address.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Records how the run ended (shown on the page) and keeps serving for a moment so
    /// that open pages read it before the process exits.
    pub fn finish(&self, outcome: &anyhow::Result<()>) {
        let text = match outcome {
            Ok(()) => "finished".to_string(),
            Err(e) => format!("failed: {e:#}"),
        };
        *self.state.ended.lock().unwrap_or_else(|e| e.into_inner()) = Some(text);
        std::thread::sleep(LINGER);
    }
}

/// Runs `work` with the view of `run` served beside it when `flags.view`: the server is
/// bound first (a port in use stops before any training), and the page learns how the
/// run ended.
pub fn serve_while<T>(flags: &ViewFlags, run: RunDir, work: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
    if !flags.view {
        return work();
    }
    let server = ViewServer::start(run, flags.port)?;
    println!("view: {} (live while this run trains)", server.url());
    let result = work();
    let outcome = result.as_ref().map(|_| ()).map_err(|e| anyhow::anyhow!("{e:#}"));
    server.finish(&outcome);
    result
}

fn router(state: Arc<ViewState>) -> Router {
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/run", get(api_run))
        .route("/api/curves", get(api_curves))
        .route("/api/live", get(api_live))
        .route("/api/track", get(api_track))
        .route("/api/analysis", get(api_analysis))
        .with_state(state)
}

#[derive(Serialize)]
struct RunReply {
    run_dir: String,
    pipeline: bool,
    stages: Vec<run_dir::StageState>,
    /// The stage that trains now, else the last one started.
    current: Option<String>,
    results_md: Option<String>,
    league_md: Option<String>,
    /// How a `--view` run ended, when it has.
    ended: Option<String>,
}

async fn api_run(State(s): State<Arc<ViewState>>) -> Json<RunReply> {
    Json(run_reply(&s))
}

fn run_reply(s: &ViewState) -> RunReply {
    let stages = s.run.stages();
    let current = stages
        .iter()
        .find(|st| st.status == run_dir::StageStatus::Training)
        .or_else(|| {
            stages
                .iter()
                .rev()
                .find(|st| st.status != run_dir::StageStatus::Pending)
        })
        .map(|st| st.name.clone());
    RunReply {
        run_dir: s.run.root.display().to_string(),
        pipeline: s.run.is_pipeline(),
        current,
        results_md: s.run.table("results.md"),
        league_md: s.run.table("league.md"),
        ended: s.ended.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        stages,
    }
}

fn curves_reply(s: &ViewState) -> serde_json::Value {
    serde_json::json!({ "columns": run_dir::CURVE_COLUMNS, "stages": s.run.curves() })
}

async fn api_curves(State(s): State<Arc<ViewState>>) -> Json<serde_json::Value> {
    Json(curves_reply(&s))
}

#[derive(Deserialize)]
struct LiveQuery {
    /// The stage whose frames to send; none: the stage that trains now, following a
    /// pipeline from stage to stage.
    stage: Option<String>,
}

/// `/api/live`: what the live page shows, pushed as Server-Sent Events when it changes, so
/// an open page costs its browser no requests between changes: `run` (the [`RunReply`],
/// checked every second), `curves` (every 2 s) and `frame` (the stage's `live/frame.json`,
/// checked every 100 ms). While the stream is open its stage gets the heartbeat that keeps
/// the trainer writing frames; a closed page drops the stream, and the frames stop.
async fn api_live(State(s): State<Arc<ViewState>>, Query(q): Query<LiveQuery>) -> Response {
    if let Some(stage) = &q.stage {
        if s.run.known_stage_dir(stage).is_none() {
            return not_found(format!("no stage {stage:?} in this run"));
        }
    }
    let live = LiveStream {
        state: s,
        fixed: q.stage,
        stage: None,
        frame_time: None,
        run: String::new(),
        curves: String::new(),
        tick: 0,
        queue: std::collections::VecDeque::new(),
    };
    let stream = futures_util::stream::unfold(live, |mut live| async move {
        let event = live.next_event().await;
        Some((Ok::<_, std::convert::Infallible>(event), live))
    });
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

/// The state of one page's event stream.
struct LiveStream {
    state: Arc<ViewState>,
    fixed: Option<String>,
    /// The stage whose frames are sent now.
    stage: Option<String>,
    frame_time: Option<std::time::SystemTime>,
    /// The last `run` and `curves` sent.
    run: String,
    curves: String,
    tick: u64,
    queue: std::collections::VecDeque<Event>,
}

impl LiveStream {
    const TICK: std::time::Duration = std::time::Duration::from_millis(100);

    async fn next_event(&mut self) -> Event {
        loop {
            if let Some(e) = self.queue.pop_front() {
                return e;
            }
            if self.tick > 0 {
                tokio::time::sleep(Self::TICK).await;
            }
            self.poll();
            self.tick += 1;
        }
    }

    /// One tick: queues what changed.
    fn poll(&mut self) {
        let s = Arc::clone(&self.state);
        if self.tick.is_multiple_of(10) {
            let reply = run_reply(&s);
            let stage = self.fixed.clone().or_else(|| reply.current.clone());
            if stage != self.stage {
                self.stage = stage;
                self.frame_time = None;
            }
            if let Some(dir) = self.stage.as_deref().and_then(|n| s.run.known_stage_dir(n)) {
                run_dir::touch_heartbeat(&dir);
            }
            let text = serde_json::to_string(&reply).unwrap_or_default();
            if text != self.run {
                self.queue.push_back(Event::default().event("run").data(&text));
                self.run = text;
            }
        }
        if self.tick.is_multiple_of(20) {
            let text = curves_reply(&s).to_string();
            if text != self.curves {
                self.queue.push_back(Event::default().event("curves").data(&text));
                self.curves = text;
            }
        }
        let Some(dir) = self.stage.as_deref().and_then(|n| s.run.known_stage_dir(n)) else {
            return;
        };
        let path = dir.join(crate::live::LIVE_DIR).join(crate::live::FRAME_FILE);
        let time = std::fs::metadata(&path).and_then(|m| m.modified()).ok();
        if time.is_some() && time != self.frame_time {
            if let Ok(text) = std::fs::read_to_string(&path) {
                self.frame_time = time;
                self.queue.push_back(Event::default().event("frame").data(text));
            }
        }
    }
}

fn not_found(what: String) -> Response {
    (StatusCode::NOT_FOUND, Json(serde_json::json!({ "error": what }))).into_response()
}

#[derive(Deserialize)]
struct TrackQuery {
    /// The stage whose track (its config's `env.world_name`, loaded as it trained) to draw:
    /// the page never names a file, so the server reads no track the run does not use.
    stage: String,
    #[serde(default)]
    reversed: bool,
}

/// A stage's track outline for the page: borders and centre line as `[x, y]` lists
/// (`analysis::track_outline`), read once per stage and direction.
fn cached_track(s: &ViewState, stage: &str, reversed: bool) -> anyhow::Result<Arc<serde_json::Value>> {
    let key = (stage.to_string(), reversed);
    if let Some(t) = s.tracks.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return Ok(Arc::clone(t));
    }
    let dir = s
        .run
        .known_stage_dir(stage)
        .ok_or_else(|| anyhow::anyhow!("no stage {stage:?} in this run"))?;
    let track = crate::analysis::stage_track(&dir)?;
    let track = if reversed { track.reversed() } else { track };
    let t = Arc::new(serde_json::to_value(crate::analysis::track_outline(&track))?);
    s.tracks
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(key, Arc::clone(&t));
    Ok(t)
}

async fn api_track(State(s): State<Arc<ViewState>>, Query(q): Query<TrackQuery>) -> Response {
    match cached_track(&s, &q.stage, q.reversed) {
        Ok(t) => Json(t.as_ref().clone()).into_response(),
        Err(e) => not_found(format!("{e:#}")),
    }
}

#[derive(Deserialize)]
struct AnalysisQuery {
    stage: String,
    /// None: the newest iteration whose trace holds a finished episode (the newest file is
    /// often the iteration still being written, with none yet).
    iteration: Option<u64>,
}

/// One iteration's analysis (per-episode table, reward per waypoint, actions) with each
/// episode's path (`[x, y, reward, speed]` per step) and the track to draw it on.
async fn api_analysis(State(s): State<Arc<ViewState>>, Query(q): Query<AnalysisQuery>) -> Response {
    let Some(dir) = s.run.known_stage_dir(&q.stage) else {
        return not_found(format!("no stage {:?} in this run", q.stage));
    };
    match analysis_json(&dir, q.iteration) {
        Ok(v) => Json(v).into_response(),
        Err(e) => not_found(format!("{e:#}")),
    }
}

fn analysis_json(dir: &Path, iteration: Option<u64>) -> anyhow::Result<serde_json::Value> {
    let iteration = match iteration {
        Some(i) => i,
        None => match crate::analysis::last_iteration_with_episodes(dir)? {
            Some(i) => i,
            None => *crate::analysis::trace_iterations(dir)?
                .last()
                .ok_or_else(|| anyhow::anyhow!("{}: no training sim-trace yet", dir.display()))?,
        },
    };
    let a = crate::analysis::analyse(dir, iteration)?;
    let paths: Vec<serde_json::Value> = a
        .episodes
        .iter()
        .map(|e| {
            let pts: Vec<[f64; 4]> = e.points.iter().map(|p| [p.x, p.y, p.reward, p.speed]).collect();
            serde_json::json!({ "episode": e.episode, "reversed": e.reversed, "points": pts })
        })
        .collect();
    Ok(serde_json::json!({
        "iteration": iteration,
        "analysis": a.analysis,
        "paths": paths,
        "track": crate::analysis::track_outline(&a.track),
    }))
}

/// `racer view` arguments.
#[derive(clap::Args)]
pub struct ViewArgs {
    /// A run directory: a `racer pipeline` out_dir (every stage, selectable) or a `racer
    /// train --out` stage directory.
    run_dir: std::path::PathBuf,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = DEFAULT_PORT)]
    port: u16,
}

/// Runs `racer view`: serves the page until interrupted.
pub fn run(args: ViewArgs) -> anyhow::Result<()> {
    let run = RunDir::open(&args.run_dir)?;
    let server = ViewServer::start(run, args.port)?;
    println!("racer view: {} (Ctrl-C to stop)", server.url());
    loop {
        std::thread::park();
    }
}
