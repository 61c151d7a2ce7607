//! Per-iteration metrics: `progress.csv` (SB3's file name and column names; the file is
//! rewritten with a wider header when new columns appear, as SB3 does), `progress.jsonl`,
//! and a TensorBoard event file, all under one log directory.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::tensorboard::EventWriter;
use crate::RlError;

/// Writes one row of scalars per iteration to CSV, JSON lines and TensorBoard.
pub struct MetricsLogger {
    dir: PathBuf,
    columns: Vec<String>,
    rows: Vec<BTreeMap<String, f64>>,
    jsonl: File,
    /// Created with the first row, so a run stopped before it leaves no empty event file.
    tb: Option<EventWriter>,
}

impl MetricsLogger {
    /// Creates (or appends to) the logs in `dir`. An existing `progress.csv` is read back, so
    /// that a resumed run's rows follow the earlier ones (the CSV is rewritten from memory
    /// whenever its header widens).
    pub fn create(dir: &Path) -> Result<Self, RlError> {
        std::fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        let jp = dir.join("progress.jsonl");
        let jsonl = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&jp)
            .map_err(|e| RlError::io(&jp, e))?;
        let (columns, rows) = read_csv(&dir.join("progress.csv"))?;
        Ok(MetricsLogger {
            dir: dir.to_path_buf(),
            columns,
            rows,
            jsonl,
            tb: None,
        })
    }

    /// The log directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Logs one row at `step` (the global env step, TensorBoard's x axis).
    pub fn log(&mut self, step: u64, scalars: &[(String, f64)]) -> Result<(), RlError> {
        let row: BTreeMap<String, f64> = scalars.iter().cloned().collect();
        let widened = scalars.iter().any(|(k, _)| !self.columns.contains(k));
        for (k, _) in scalars {
            if !self.columns.contains(k) {
                self.columns.push(k.clone());
            }
        }
        self.rows.push(row.clone());
        let csv = self.dir.join("progress.csv");
        if widened || self.rows.len() == 1 {
            let mut f = File::create(&csv).map_err(|e| RlError::io(&csv, e))?;
            let mut text = self.columns.join(",");
            text.push('\n');
            for r in &self.rows {
                text.push_str(&self.csv_line(r));
            }
            f.write_all(text.as_bytes()).map_err(|e| RlError::io(&csv, e))?;
        } else {
            let mut f = OpenOptions::new()
                .append(true)
                .open(&csv)
                .map_err(|e| RlError::io(&csv, e))?;
            f.write_all(self.csv_line(&row).as_bytes())
                .map_err(|e| RlError::io(&csv, e))?;
        }
        let obj: serde_json::Map<String, serde_json::Value> = scalars
            .iter()
            .map(|(k, v)| {
                (
                    k.clone(),
                    serde_json::Number::from_f64(*v)
                        .map(serde_json::Value::Number)
                        .unwrap_or(serde_json::Value::Null),
                )
            })
            .collect();
        let jp = self.dir.join("progress.jsonl");
        writeln!(self.jsonl, "{}", serde_json::Value::Object(obj)).map_err(|e| RlError::io(&jp, e))?;
        let tb = match &mut self.tb {
            Some(tb) => tb,
            None => self.tb.insert(EventWriter::create(&self.dir)?),
        };
        tb.add_scalars(step as i64, scalars)?;
        tb.flush()
    }

    fn csv_line(&self, r: &BTreeMap<String, f64>) -> String {
        let mut s: String = self
            .columns
            .iter()
            .map(|c| r.get(c).map(|v| format!("{v}")).unwrap_or_default())
            .collect::<Vec<_>>()
            .join(",");
        s.push('\n');
        s
    }
}

/// One CSV row: column → value.
type Row = BTreeMap<String, f64>;

/// Reads a `progress.csv` written by [`MetricsLogger`]: its columns and rows (empty cells
/// are missing values). A missing file is no rows.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Row>), RlError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), Vec::new())),
        Err(e) => return Err(RlError::io(path, e)),
    };
    let mut lines = text.lines();
    let Some(header) = lines.next().filter(|h| !h.is_empty()) else {
        return Ok((Vec::new(), Vec::new()));
    };
    let columns: Vec<String> = header.split(',').map(str::to_string).collect();
    let mut rows = Vec::new();
    for line in lines.filter(|l| !l.is_empty()) {
        let row = columns
            .iter()
            .zip(line.split(','))
            .filter_map(|(c, v)| v.parse::<f64>().ok().map(|x| (c.clone(), x)))
            .collect();
        rows.push(row);
    }
    Ok((columns, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_widens_header() {
        let dir = std::env::temp_dir().join(format!("racer-metrics-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut m = MetricsLogger::create(&dir).unwrap();
        m.log(1, &[("a".into(), 1.0)]).unwrap();
        m.log(2, &[("a".into(), 2.0), ("b".into(), 3.0)]).unwrap();
        m.log(3, &[("a".into(), 4.0), ("b".into(), 5.0)]).unwrap();
        let csv = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
        assert_eq!(csv, "a,b\n1,\n2,3\n4,5\n");
        assert_eq!(
            std::fs::read_to_string(dir.join("progress.jsonl"))
                .unwrap()
                .lines()
                .count(),
            3
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn no_event_file_before_the_first_row() {
        // A run stopped (SIGINT, a failed first iteration) before logging anything used to
        // leave an empty events.out.tfevents.* behind.
        let dir = std::env::temp_dir().join(format!("racer-metrics-lazy-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let events = |d: &Path| {
            std::fs::read_dir(d)
                .unwrap()
                .flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with("events.out.tfevents."))
                .count()
        };
        let mut m = MetricsLogger::create(&dir).unwrap();
        assert_eq!(events(&dir), 0);
        m.log(1, &[("a".into(), 1.0)]).unwrap();
        assert_eq!(events(&dir), 1);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn create_keeps_earlier_rows() {
        let dir = std::env::temp_dir().join(format!("racer-metrics-resume-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        {
            let mut m = MetricsLogger::create(&dir).unwrap();
            m.log(1, &[("a".into(), 1.0)]).unwrap();
            m.log(2, &[("a".into(), 2.0)]).unwrap();
        }
        let mut m = MetricsLogger::create(&dir).unwrap();
        m.log(3, &[("a".into(), 3.0)]).unwrap();
        // A new column rewrites the file from memory: the rows of the first logger survive.
        m.log(4, &[("a".into(), 4.0), ("b".into(), 5.0)]).unwrap();
        let csv = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
        assert_eq!(csv, "a,b\n1,\n2,\n3,\n4,5\n");
        let _ = std::fs::remove_dir_all(dir);
    }
}
