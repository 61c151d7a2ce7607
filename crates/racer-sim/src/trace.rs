//! Per-step traces in the DeepRacer sim-trace CSV layout, so the community's log-analysis
//! tools (deepracer-log-guru, the AWS log-analysis notebooks) can read them.

use std::io::Write;

/// The sim-trace header, in the simapp's column order.
pub const SIM_TRACE_HEADER: &str = "episode,steps,X,Y,yaw,steer,throttle,action,reward,done,all_wheels_on_track,progress,closest_waypoint,track_len,tstamp,episode_status,pause_duration";

/// One sim-trace row. `x`, `y` are the model point (the reward params' x, y), `yaw` the
/// heading in degrees, `steer`/`throttle` the commanded steering (deg) and speed (m/s),
/// `action` the discrete index (−1 for continuous actions), `tstamp` simulated seconds.
#[derive(Debug, Clone, PartialEq)]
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
}
