//! The crate's error type.

/// Everything that can go wrong, with the offending value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A numeric parameter outside its domain.
    #[error("{name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter (`rules.confirm`, `poll_s`).
        name: String,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A site, gateway, user or MQTT name that breaks its rule.
    #[error("{what} name `{name}`: use {rule}")]
    InvalidName {
        /// What is named (`site`, `gateway`, `user`).
        what: &'static str,
        /// The name given.
        name: String,
        /// The rule (e.g. [`NAME_RULE`]).
        rule: &'static str,
    },
    /// A reference to something that does not exist (a node, a site, a scenario, an event,
    /// a database).
    #[error("{by}: no {what} `{name}`")]
    Unknown {
        /// What was looked for (`site`, `node`, `scenario`).
        what: &'static str,
        /// The name or number given.
        name: String,
        /// Who referred to it (`gateway `g1``, `--scenario`).
        by: String,
    },
    /// Something configured twice that must be unique.
    #[error("{what} `{name}` is configured twice{detail}")]
    Duplicate {
        /// What (`user`, `gateway`, `node`).
        what: &'static str,
        /// Which.
        name: String,
        /// More (empty, or `: provisioned to both …`).
        detail: String,
    },
    /// Settings that contradict each other or leave out a required part.
    #[error("{0}")]
    Inconsistent(&'static str),
    /// A secret that cannot be used: too short, shared, readable by others, not set, or a
    /// password hash of the wrong kind.
    #[error("{owner}: {reason}")]
    Secret {
        /// Whose (`gateway `g1``, `user `ana``, a file).
        owner: String,
        /// What is wrong.
        reason: String,
    },
    /// A file (configuration, certificate, key, journal) that does not hold what it should.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A device (serial port) or a host name that cannot be used.
    #[error("{what}: {reason}")]
    Device {
        /// The device or host.
        what: String,
        /// Why.
        reason: String,
    },
    /// Asked for something this build leaves out.
    #[error("{what}: this build has none (feature `{feature}`)")]
    Unsupported {
        /// What was asked for.
        what: String,
        /// The feature that provides it.
        feature: &'static str,
    },
    /// A parent in the network tree that cannot take another child of this kind.
    #[error("parent {parent:#06x} (depth {depth}) cannot take another {what}")]
    TreeFull {
        /// The parent's network address.
        parent: u16,
        /// Its depth.
        depth: u32,
        /// `child`, `router` or `end device`.
        what: &'static str,
    },
    /// An operator's command on an event that is not open.
    #[error("no open event {id}")]
    NoOpenEvent {
        /// The event.
        id: i64,
    },
    /// An operator's command that the event's state does not allow (a cleared event cannot
    /// be acknowledged).
    #[error("event {id} is {from:?}, cannot become {to:?}")]
    Transition {
        /// The event.
        id: i64,
        /// Its state.
        from: crate::detect::EventState,
        /// The state asked for.
        to: crate::detect::EventState,
    },
    /// A thread or task of ours that panicked (a bug: its work is lost, the rest shuts down).
    #[error("the {0} panicked")]
    Panicked(&'static str),
    /// A record or event that could not be written as JSON or read back from the store.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A malformed message on a connection (the connection is dropped), or one that could not
    /// be encoded.
    #[error("protocol: {0}")]
    Protocol(String),
    /// The peer refused (bad token, forbidden command, unknown site), with its reason.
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

/// The rule for site, gateway and MQTT names.
pub const NAME_RULE: &str = "1-64 of A-Z a-z 0-9 _ -";

impl Error {
    /// Wraps an I/O error with what was being done.
    pub fn io(context: impl Into<String>) -> impl FnOnce(std::io::Error) -> Error {
        let context = context.into();
        move |source| Error::Io { context, source }
    }
}
