//! Errors of loading a config file.

/// Why a config could not be loaded. Every variant names the file; parse and value errors name
/// the key too.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {file}: {source}")]
    Read {
        /// The file that was asked for.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The TOML is malformed, a key is unknown or a value has the wrong type. The message from
    /// the TOML parser names the key and the line.
    #[error("invalid config file {file}: {message}")]
    Parse {
        /// The file being parsed.
        file: String,
        /// The parser's message (names the key, its line and column).
        message: String,
    },
    /// A value parses but is impossible (a negative learning rate, H = 0, ...).
    #[error("invalid config file {file}: key `{key}`: {reason}")]
    Invalid {
        /// The file being validated.
        file: String,
        /// The dotted key, e.g. `td3.actor_lr`.
        key: String,
        /// What is wrong with the value.
        reason: String,
    },
    /// A `--set section.key=value` override that is not of that form.
    #[error("invalid --set {assignment}: {reason}")]
    Override {
        /// The override as given.
        assignment: String,
        /// What is wrong with it.
        reason: String,
    },
}
