//! The learner's error type.

use racer_sim::EnvError;

/// Everything that can go wrong in racer-rl. User input (configs, checkpoints, specs) is
/// reported here, never by a panic.
#[derive(Debug, thiserror::Error)]
pub enum RlError {
    /// libtorch reported an error.
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    /// The environment refused a step.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// File-system error, with the path involved.
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A JSON file could not be read or written.
    #[error("{path}: {source}")]
    Json {
        path: std::path::PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// A configuration value is out of range.
    #[error("invalid config: {0}")]
    Config(String),
    /// A hyperparameter is outside the range that can train; says the valid range.
    #[error("`{field}` = {value}: expected {expected}")]
    InvalidField {
        /// The key as written in an experiment file (`ppo.learning_rate`).
        field: String,
        value: String,
        expected: String,
    },
    /// The observation layout has no encoder (e.g. an unknown image part).
    #[error("unsupported observation: {0}")]
    UnsupportedObservation(String),
    /// The action space cannot be handled (e.g. Discrete with n = 0).
    #[error("unsupported action space: {0}")]
    UnsupportedAction(String),
    /// A checkpoint does not fit the network, observation or action layout it is loaded into.
    #[error("checkpoint {path} does not fit: {what}")]
    CheckpointMismatch { path: std::path::PathBuf, what: String },
    /// A loss, gradient, reward or parameter became NaN or infinite. The update that produced
    /// it was not applied and nothing was saved; the run stops.
    #[error("iteration {iteration}: {quantity} is {value} (not finite), so the update was not applied. Likely cause: {hint}")]
    NonFinite {
        /// The iteration that was running (1-based, as in `time/iterations`).
        iteration: u64,
        /// What was checked (`loss`, `gradient norm`, `reward of env 3`, …).
        quantity: String,
        value: f64,
        hint: String,
    },
    /// A checkpoint file is not the one its JSON names (a bit flip, a truncated copy).
    #[error("checkpoint file {path} is corrupt: its SHA-256 is {actual}, the checkpoint JSON recorded {expected}")]
    Corrupt {
        path: std::path::PathBuf,
        expected: String,
        actual: String,
    },
    /// A run was resumed with settings other than those its checkpoint trained with.
    #[error(
        "{path} was trained with other settings than the config asks for now: {}. Resume with the \
         settings the run started with (its config.toml records them), or train into a new directory \
         (only `iterations` and `device` may change on a resume)",
        .differences.join("; ")
    )]
    ResumeMismatch {
        path: std::path::PathBuf,
        /// `key: checkpoint value → config value`, one per key that differs.
        differences: Vec<String>,
    },
    /// CUDA was requested but is not available.
    #[error("device 'cuda' requested but CUDA is not available to libtorch")]
    CudaUnavailable,
}

impl RlError {
    pub fn io(path: impl Into<std::path::PathBuf>, source: std::io::Error) -> Self {
        RlError::Io {
            path: path.into(),
            source,
        }
    }
}
