//! The plant and sail loops, written once over a transport
//! ([`transport`]): iceoryx2 shared memory between processes ([`ipc`]),
//! crossbeam channels between threads ([`channel`]); [`pacing`] says when a
//! tick starts and how long its controls are awaited; [`report`] holds the
//! histograms and the report thread.
//!
//! Every process passes iceoryx2 an explicit configuration (the built-in
//! defaults, [`ipc_config`]): nothing is read from the working directory.
//! Every wait has a deadline after which the subscribers are polled: the
//! library can lose a wakeup (IPC-NOTES.md pitfall 1).

pub mod channel;
pub mod ipc;
#[cfg(test)]
mod mock;
pub mod pacing;
pub mod plant;
pub mod pool;
pub mod report;
pub mod sail;
pub mod testing;
pub mod timing;
pub mod transport;

/// The iceoryx2 service variant of every sailtow port: `ipc::Service` with a
/// pooled shared-state policy, so publishing allocates nothing (see [`pool`]).
pub use pool::Service as IpcService;

use iceoryx2::prelude::*;
use std::fmt::Debug;

/// Errors of the loop processes.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what}: {detail}")]
    Ipc {
        /// What was being done (with the service name).
        what: String,
        /// The library's error.
        detail: String,
    },
    /// A port this process needs is held by another process (a sail's
    /// control publisher, or every subscriber slot of the state).
    #[error("{0}")]
    SlotHeld(String),
    /// A peer did not show up in time.
    #[error("{0}")]
    Timeout(String),
    /// A peer speaks another message version.
    #[error("{0}")]
    Version(String),
    /// A peer broke the protocol (a bad run id, a sail that does not exist).
    #[error("{0}")]
    Protocol(String),
    /// The plant stopped publishing.
    #[error("no state from the plant for {0} s: the plant is gone")]
    PlantGone(f64),
    /// `[faults] crash_sails`: the injected crash at this tick.
    #[error("injected crash at tick {0} ([faults] crash_sails)")]
    InjectedCrash(u64),
    /// A file could not be written.
    #[error("{what}: {source}")]
    Io {
        /// Which file.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
}

impl LoopError {
    /// Exit status for a process that failed with this error.
    #[must_use]
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Version(_) | Self::Protocol(_) => 2,
            Self::PlantGone(_) => 3,
            Self::Timeout(_) => 4,
            Self::InjectedCrash(_) => crate::inject::CRASH_EXIT_CODE,
            Self::SlotHeld(_) => SLOT_HELD_EXIT_CODE,
            Self::Ipc { .. } | Self::Io { .. } => 1,
        }
    }
}

/// Exit status of a process that found one of its ports held by another
/// process ([`LoopError::SlotHeld`]).
pub const SLOT_HELD_EXIT_CODE: u8 = 6;

impl From<crate::runfolder::FileError> for LoopError {
    fn from(e: crate::runfolder::FileError) -> Self {
        Self::Io { what: e.what, source: e.source }
    }
}

/// Wrap an iceoryx2 result with what was being done.
///
/// # Errors
/// [`LoopError::Ipc`].
pub fn ipc<T, E: Debug>(r: Result<T, E>, what: impl FnOnce() -> String) -> Result<T, LoopError> {
    r.map_err(|e| LoopError::Ipc { what: what(), detail: format!("{e:?}") })
}

/// Wrap an IO result with the file it concerns.
///
/// # Errors
/// [`LoopError::Io`].
pub fn io<T>(r: std::io::Result<T>, what: impl FnOnce() -> String) -> Result<T, LoopError> {
    r.map_err(|source| LoopError::Io { what: what(), source })
}

/// The iceoryx2 configuration every sailtow process uses: the library's
/// built-in defaults, explicitly, so no `config/iceoryx2.toml` in the
/// working directory or the user's home changes behaviour.
///
/// It also pins the library's global configuration to the same defaults
/// (once per process). iceoryx2 falls back to that global where it has no
/// node to take a configuration from (cleaning up a dead node), and would
/// otherwise look for `config/iceoryx2.toml` in the working directory, then
/// the home directory and /etc, and warn that none was loaded. An empty
/// file is the defaults (every section is `serde(default)`), so the global
/// is loaded from /dev/null.
#[must_use]
pub fn ipc_config() -> Config {
    static PINNED: std::sync::Once = std::sync::Once::new();
    PINNED.call_once(|| {
        if let Ok(empty) = FilePath::new(b"/dev/null") {
            let _ = Config::setup_global_config_from_file(&empty);
        }
    });
    Config::default()
}

/// A node named `name` on [`ipc_config`].
///
/// # Errors
/// [`LoopError::Ipc`].
pub fn create_node(name: &str) -> Result<Node<IpcService>, LoopError> {
    create_node_of::<IpcService>(name)
}

/// A node of service variant `S` named `name` on [`ipc_config`] (the
/// cross-host bridge's thread-safe state relay: `ipc_threadsafe`).
///
/// # Errors
/// [`LoopError::Ipc`].
pub fn create_node_of<S: iceoryx2::service::Service>(name: &str) -> Result<Node<S>, LoopError> {
    let cfg = ipc_config();
    let node_name = ipc(NodeName::new(name), || format!("node name '{name}'"))?;
    ipc(NodeBuilder::new().name(&node_name).config(&cfg).create::<S>(), || format!("create node '{name}'"))
}

/// A service name.
///
/// # Errors
/// [`LoopError::Ipc`].
pub fn service_name(name: &str) -> Result<ServiceName, LoopError> {
    ipc(ServiceName::new(name), || format!("service name '{name}'"))
}

/// Remove what dead sailtow (or other) nodes left behind; returns how many
/// were cleaned.
#[must_use]
pub fn cleanup_dead_nodes(node: &Node<IpcService>) -> u64 {
    node.try_cleanup_dead_nodes().cleanups
}

static TERMINATION: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_termination(_: libc::c_int) {
    TERMINATION.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Catch SIGINT and SIGTERM from the first instruction on, so a signal
/// that arrives before iceoryx2 installs its own handler (at the first
/// WaitSet wait) still ends the process cleanly. Later signals reach
/// iceoryx2's handler and come back as `TerminationRequest`.
pub fn catch_termination() {
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_termination as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_termination as *const () as libc::sighandler_t);
    }
}

/// Whether SIGINT or SIGTERM arrived while [`catch_termination`]'s handler
/// was in place.
#[must_use]
pub fn termination_requested() -> bool {
    TERMINATION.load(std::sync::atomic::Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_global_config_is_pinned_to_the_built_in_defaults() {
        let empty = FilePath::new(b"/dev/null").unwrap();
        assert_eq!(Config::from_file(&empty).unwrap(), Config::default(), "an empty file is the defaults");
        assert_eq!(ipc_config(), Config::default());
        assert_eq!(Config::global_config(), &Config::default());
    }
}
