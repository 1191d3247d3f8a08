//! The crate's error type.

/// Everything that can go wrong, with the offending value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration or parameter value outside its domain.
    #[error("{0}")]
    Config(String),
    /// A malformed message on a connection (the connection is dropped).
    #[error("protocol: {0}")]
    Protocol(String),
    /// The peer refused (bad token, forbidden command).
    #[error("refused: {0}")]
    Refused(String),
    /// The database.
    #[cfg(feature = "server")]
    #[error("database: {0}")]
    Db(#[from] rusqlite::Error),
    /// Files and sockets.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Wraps an I/O error with what was being done.
    pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> Error {
        let context = context.into();
        move |source| Error::Io { context, source }
    }
}
