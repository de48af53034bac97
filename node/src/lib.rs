//! hhma-node: the Zenoh side of the rehearsal
//! (docs/architecture.md#the-rehearsal-over-zenoh).
//!
//! The protocol lives in `hhma-rehearsal` as sans-IO cores ([`SimCore`],
//! [`AgentCore`]); this crate is the tokio/Zenoh shell that moves their inputs
//! and outputs over Zenoh key expressions:
//!
//! * [`sim`]: the `hhma-sim` node (router by default) around a [`SimCore`],
//!   under a `lockstep` or `realtime` clock;
//! * [`agent`]: the `hhma-uuv`, `hhma-usv` and `hhma-uav` processes around an
//!   [`AgentCore`];
//! * [`session`], [`inbox`], [`acl`], [`exposure`]: the shared plumbing
//!   (session configuration, sample intake, access control, the open-mode
//!   warning).
//!
//! [`SimCore`]: hhma_rehearsal::sim::SimCore
//! [`AgentCore`]: hhma_rehearsal::agent::AgentCore
//!
//! No IO crate reaches into `hhma-sim`, `hhma-agents` or `hhma-links`: training and
//! evaluation build without Zenoh.

pub mod acl;
// The cores' drop counters and tags, where the CLI has always found them.
pub use hhma_rehearsal::{drops, tags};
pub mod agent;
pub mod checks;
pub mod exposure;
pub mod floor;
pub mod hcc;
pub mod inbox;
pub mod mavlink;
pub mod policies;
pub mod recorder;
pub mod replay;
pub mod session;
pub mod signal;
pub mod sim;

/// Bad usage or configuration: binaries exit with code 2 and one line.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Wraps a message as a [`UsageError`].
pub fn usage(e: impl std::fmt::Display) -> anyhow::Error {
    UsageError(e.to_string()).into()
}

/// Set in the environment, every hhma binary parses its flags and exits 0
/// without running: tests/docs.rs checks the docs' command lines this way.
pub const PARSE_ONLY: &str = "HHMA_PARSE_ONLY";

/// Parses a binary's flags (clap's errors exit 2), then honours [`PARSE_ONLY`].
pub fn parse_args<T: clap::Parser>() -> T {
    let args = T::parse();
    if std::env::var_os(PARSE_ONLY).is_some() {
        std::process::exit(0);
    }
    args
}

/// Maps a node's result to its exit code: 0 success, 2 bad usage, 1 anything else,
/// printing the error chain on one line.
pub fn exit_code(result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.is::<UsageError>() => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// Runs a node's main future on a fresh multi-threaded tokio runtime (Zenoh 1.x
/// needs one), then shuts the runtime down without waiting more than a moment
/// for blocking threads: a session still waiting for its router when a signal
/// came must not keep the process alive.
pub fn block_on<T>(
    main: impl std::future::Future<Output = anyhow::Result<T>>,
) -> anyhow::Result<T> {
    let rt = sim::runtime()?;
    let result = rt.block_on(main);
    rt.shutdown_timeout(std::time::Duration::from_millis(200));
    result
}

/// Logging to stderr, filtered by `RUST_LOG` (default: warnings, and info from
/// hhma itself). Zenoh logs through `tracing` too.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,hhma_node=info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
