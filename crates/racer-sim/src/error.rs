//! The configuration error every config table reports through (the env's own keys and
//! sub-tables such as `[randomization]`).

/// A configuration that cannot be used, naming the field and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("cannot read {file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid value for `{field}`: {message}")]
    Invalid { field: String, message: String },
}
