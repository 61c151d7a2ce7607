//! Per-step traces in the DeepRacer sim-trace CSV layout, so the community's log-analysis
//! tools (deepracer-log-guru, the AWS log-analysis notebooks) can read them.

use std::io::Write;

/// The sim-trace header, in the simapp's column order.
pub const SIM_TRACE_HEADER: &str = "episode,steps,X,Y,yaw,steer,throttle,action,reward,done,all_wheels_on_track,progress,closest_waypoint,track_len,tstamp,episode_status,pause_duration";

/// One sim-trace row. `x`, `y` are the model point (the reward params' x, y), `yaw` the
/// heading in degrees, `steer`/`throttle` the commanded steering (deg) and speed (m/s),
/// `action` the discrete index (−1 for continuous actions), `tstamp` simulated seconds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TraceRow<'a> {
    pub episode: u64,
    pub steps: u64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub steer: f64,
    pub throttle: f64,
    pub action: i64,
    pub reward: f64,
    pub done: bool,
    pub all_wheels_on_track: bool,
    pub progress: f64,
    pub closest_waypoint: usize,
    pub track_len: f64,
    pub tstamp: f64,
    pub episode_status: &'a str,
    pub pause_duration: f64,
}

fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

impl TraceRow<'_> {
    /// Writes the row as one CSV line (Python-style booleans, as the simapp writes them).
    pub fn write(&self, out: &mut impl Write) -> std::io::Result<()> {
        writeln!(
            out,
            "{},{},{:.4},{:.4},{:.4},{:.1},{:.2},{},{:.4},{},{},{:.4},{},{:.2},{:.3},{},{:.1}",
            self.episode,
            self.steps,
            self.x,
            self.y,
            self.yaw,
            self.steer,
            self.throttle,
            self.action,
            self.reward,
            py_bool(self.done),
            py_bool(self.all_wheels_on_track),
            self.progress,
            self.closest_waypoint,
            self.track_len,
            self.tstamp,
            self.episode_status,
            self.pause_duration
        )
    }
}

/// The sim trace of one env across a training run, as the simapp writes
/// `training-simtrace/<N>-iteration.csv`: each episode opens with its `prepare` row, `tstamp`
/// (simulated seconds) runs on from episode to episode, and an episode is handed out once it
/// has ended ([`SimTrace::take_finished`]), so a file holds whole episodes. Numbering the
/// episodes is the writer's: it knows which file they go to.
///
/// A [`crate::VecEnv`] fills it as a tap of the env it steps ([`crate::VecEnv::tap_env`]); the caller drains it at each
/// iteration's end and calls [`SimTrace::cut`] when it drops the env mid-episode (a new env
/// after a checkpoint).
#[derive(Debug, Clone, Default)]
pub struct SimTrace {
    /// Simulated seconds before the current episode (the last row's `tstamp`).
    clock: f64,
    current: Vec<TraceRow<'static>>,
    finished: Vec<Vec<TraceRow<'static>>>,
}

impl SimTrace {
    /// A trace whose next episode starts at `clock` simulated seconds (a resumed run goes on
    /// from its last row's `tstamp`).
    pub fn starting_at(clock: f64) -> Self {
        SimTrace {
            clock,
            ..Default::default()
        }
    }

    /// The clock the next episode starts at.
    pub fn clock(&self) -> f64 {
        self.clock
    }

    /// Opens an episode with its `prepare` row (its `tstamp` is put on the clock here). An
    /// episode still open is cut first.
    pub fn start(&mut self, mut row: TraceRow<'static>) {
        self.cut();
        row.tstamp += self.clock;
        self.current.push(row);
    }

    /// One step of the open episode (`row.tstamp`: seconds since the episode began). With
    /// `row.done` the episode is finished. Ignored with no episode open.
    pub fn step(&mut self, mut row: TraceRow<'static>) {
        if self.current.is_empty() {
            return;
        }
        row.tstamp += self.clock;
        let done = row.done;
        self.current.push(row);
        if done {
            self.close();
        }
    }

    /// Ends the open episode where it stands (its env is being dropped). An episode that
    /// has only its `prepare` row never ran: it is forgotten.
    pub fn cut(&mut self) {
        if self.current.len() <= 1 {
            self.current.clear();
            return;
        }
        self.close();
    }

    fn close(&mut self) {
        if let Some(last) = self.current.last() {
            // The clock as the file records it (ms), so a run resumed from the file goes on
            // from exactly where an uninterrupted one does.
            self.clock = format!("{:.3}", last.tstamp).parse().unwrap_or(last.tstamp);
        }
        self.finished.push(std::mem::take(&mut self.current));
    }

    /// The episodes that ended since the last call, in order, each its rows.
    pub fn take_finished(&mut self) -> Vec<Vec<TraceRow<'static>>> {
        std::mem::take(&mut self.finished)
    }
}

/// Writes `rows` under the header as one CSV file's bytes.
pub fn to_csv(rows: &[TraceRow<'_>]) -> Vec<u8> {
    let mut out = Vec::with_capacity(64 * (rows.len() + 1));
    out.extend_from_slice(SIM_TRACE_HEADER.as_bytes());
    out.push(b'\n');
    for row in rows {
        row.write(&mut out).expect("writing to a Vec cannot fail");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_matches_header_columns() {
        let row = TraceRow {
            episode: 0,
            steps: 2,
            x: 1.0,
            y: 2.0,
            yaw: 90.0,
            steer: -15.0,
            throttle: 0.6,
            action: 3,
            reward: 0.5,
            done: false,
            all_wheels_on_track: true,
            progress: 1.25,
            closest_waypoint: 4,
            track_len: 16.64,
            tstamp: 0.067,
            episode_status: "in_progress",
            pause_duration: 0.0,
        };
        let mut buf = Vec::new();
        row.write(&mut buf).unwrap();
        let line = String::from_utf8(buf).unwrap();
        let fields: Vec<&str> = line.trim_end().split(',').collect();
        assert_eq!(fields.len(), SIM_TRACE_HEADER.split(',').count());
        assert_eq!(fields[9], "False");
        assert_eq!(fields[10], "True");
        assert_eq!(fields[15], "in_progress");
    }

    fn row(steps: u64, tstamp: f64, done: bool) -> TraceRow<'static> {
        TraceRow {
            episode: 99,
            steps,
            reward: 1.0,
            done,
            tstamp,
            episode_status: if steps == 1 { "prepare" } else { "in_progress" },
            ..Default::default()
        }
    }

    #[test]
    fn episodes_are_handed_out_whole_on_one_clock() {
        let mut t = SimTrace::starting_at(10.0);
        t.start(row(1, 0.0, false));
        t.step(row(2, 0.5, false));
        assert!(t.take_finished().is_empty(), "an open episode is not handed out");
        t.step(row(3, 1.0, true));
        t.start(row(1, 0.0, false));
        t.step(row(2, 0.5, false));
        let episodes = t.take_finished();
        assert_eq!(episodes.len(), 1);
        assert_eq!(
            episodes[0].iter().map(|r| r.tstamp).collect::<Vec<_>>(),
            [10.0, 10.5, 11.0]
        );
        // Cut: the open episode ends where it stands; the next starts at its last time.
        t.cut();
        let episodes = t.take_finished();
        assert_eq!((episodes.len(), episodes[0].len(), episodes[0][1].tstamp), (1, 2, 11.5));
        assert_eq!(t.clock(), 11.5);
        // A lone prepare row is forgotten.
        t.start(row(1, 0.0, false));
        t.cut();
        assert!(t.take_finished().is_empty());
        assert_eq!(t.clock(), 11.5);
        // A step with no open episode is ignored.
        t.step(row(2, 0.5, true));
        assert!(t.take_finished().is_empty());
    }

    #[test]
    fn csv_has_the_header_and_one_line_per_row() {
        let text = String::from_utf8(to_csv(&[row(1, 0.0, false), row(2, 0.1, true)])).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], SIM_TRACE_HEADER);
        assert_eq!(lines.len(), 3);
        assert!(lines[2].contains(",True,"), "{}", lines[2]);
    }
}
