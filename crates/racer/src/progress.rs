//! Reading `progress.csv` (one row per PPO iteration, SB3 column names, empty cells where an
//! iteration did not log a column): for the report's curves and a stage's best-checkpoint
//! choice.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

/// The env-step column every training curve is drawn against.
pub const STEPS: &str = "time/total_timesteps";
/// The iteration counter (the x axis when [`STEPS`] is missing).
pub const ITERATIONS: &str = "time/iterations";

/// One stage's `progress.csv`: named columns of optional numbers (empty cell or NaN = none).
#[derive(Debug, Clone)]
pub struct Progress {
    /// The file it was read from.
    pub path: PathBuf,
    columns: Vec<String>,
    rows: Vec<Vec<Option<f64>>>,
}

impl Progress {
    /// Reads and parses a `progress.csv`. A row with the wrong number of cells or a cell that
    /// is not a number is an error naming the file, line and column.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, path)
    }

    /// Parses CSV text; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> anyhow::Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(false)
            .from_reader(text.as_bytes());
        let columns: Vec<String> = reader
            .headers()
            .with_context(|| format!("{}: reading the header line", path.display()))?
            .iter()
            .map(|s| s.trim().to_string())
            .collect();
        if columns.iter().all(|c| c.is_empty()) {
            bail!("{}: line 1: empty header", path.display());
        }
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                anyhow::anyhow!("{}: line {line}: malformed CSV row: {e}", path.display())
            })?;
            let line = record.position().map_or(0, |p| p.line());
            let mut row = Vec::with_capacity(columns.len());
            for (cell, name) in record.iter().zip(&columns) {
                let cell = cell.trim();
                if cell.is_empty() {
                    row.push(None);
                    continue;
                }
                let v: f64 = cell.parse().map_err(|_| {
                    anyhow::anyhow!(
                        "{}: line {line}: column `{name}`: {cell:?} is not a number",
                        path.display()
                    )
                })?;
                row.push(v.is_finite().then_some(v));
            }
            rows.push(row);
        }
        Ok(Progress {
            path: path.to_path_buf(),
            columns,
            rows,
        })
    }

    /// Rows (iterations) in the file.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True when the file has a header only.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// True when the header names `column` and at least one row has a value in it.
    pub fn has(&self, column: &str) -> bool {
        !self.values(column).is_empty()
    }

    fn index(&self, column: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == column)
    }

    /// Every row's cell of `column` (None when the column is missing).
    pub fn column(&self, column: &str) -> Vec<Option<f64>> {
        match self.index(column) {
            Some(i) => self.rows.iter().map(|r| r[i]).collect(),
            None => vec![None; self.rows.len()],
        }
    }

    /// The non-empty values of `column`, in row order.
    pub fn values(&self, column: &str) -> Vec<f64> {
        self.column(column).into_iter().flatten().collect()
    }

    /// The last non-empty value of `column`.
    pub fn last(&self, column: &str) -> Option<f64> {
        self.column(column).into_iter().flatten().last()
    }

    /// The x axis of the curves: env steps, else iterations, else the row number (1-based).
    pub fn x(&self) -> Vec<Option<f64>> {
        if self.has(STEPS) {
            self.column(STEPS)
        } else if self.has(ITERATIONS) {
            self.column(ITERATIONS)
        } else {
            (1..=self.rows.len()).map(|i| Some(i as f64)).collect()
        }
    }

    /// The name of the x axis [`Progress::x`] returns.
    pub fn x_name(&self) -> &'static str {
        if self.has(STEPS) {
            STEPS
        } else if self.has(ITERATIONS) {
            ITERATIONS
        } else {
            "row"
        }
    }

    /// `(x, column)` points of the rows where both are present.
    pub fn series(&self, column: &str) -> Vec<(f64, f64)> {
        self.x()
            .into_iter()
            .zip(self.column(column))
            .filter_map(|(x, y)| Some((x?, y?)))
            .collect()
    }

    /// `column` in the row of PPO iteration `iteration` (`time/iterations`), if both exist.
    pub fn at_iteration(&self, column: &str, iteration: u64) -> Option<f64> {
        let it = self.index(ITERATIONS)?;
        let c = self.index(column)?;
        self.rows
            .iter()
            .find(|r| r[it] == Some(iteration as f64))
            .and_then(|r| r[c])
    }

    /// The largest x (the stage's final env step).
    pub fn final_x(&self) -> Option<f64> {
        self.x().into_iter().flatten().reduce(f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_cells_missing_columns_and_nan() {
        let p = Progress::parse(
            "time/total_timesteps,race/progress_mean,eval/mean_reward\n2048,10,\n4096,,5\n6144,NaN,\n",
            Path::new("x.csv"),
        )
        .unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(p.series("race/progress_mean"), vec![(2048.0, 10.0)]);
        assert_eq!(p.series("eval/mean_reward"), vec![(4096.0, 5.0)]);
        assert!(p.series("nope").is_empty());
        assert!(!p.has("nope"));
        assert_eq!(p.last("time/total_timesteps"), Some(6144.0));
        assert_eq!(p.final_x(), Some(6144.0));
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = Progress::parse("a,b\n1,2\n3,zz\n", Path::new("run/s/progress.csv")).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("run/s/progress.csv") && msg.contains("line 3") && msg.contains("`b`"),
            "{msg}"
        );
        let e = Progress::parse("a,b\n1,2\n3\n", Path::new("p.csv")).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("p.csv") && msg.contains("line 3"), "{msg}");
    }

    #[test]
    fn x_falls_back_to_iterations() {
        let p = Progress::parse("time/iterations,y\n1,5\n2,6\n", Path::new("x.csv")).unwrap();
        assert_eq!(p.x_name(), ITERATIONS);
        assert_eq!(p.series("y"), vec![(1.0, 5.0), (2.0, 6.0)]);
    }
}
