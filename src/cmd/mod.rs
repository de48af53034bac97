//! One module per subcommand, each with its `Args` and its `run`.

pub mod bench;
pub mod episode;
pub mod eval;
pub mod hcc;
pub mod inspect;
pub mod mavlink;
pub mod policy;
pub mod record;
pub mod replay;
pub mod run;
pub mod sweep;
pub mod train;
