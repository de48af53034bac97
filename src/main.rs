//! `hhma`: the launcher CLI — evaluate planners, run and plot single episodes,
//! rehearse over Zenoh, train. Each subcommand lives in its own [`cmd`] module.

mod args;
mod children;
mod cmd;
mod launch;
mod paper;
mod plot;
mod recording;
mod replay;
mod stats;

use clap::Subcommand;
use std::process::ExitCode;

#[derive(clap::Parser)]
#[command(
    name = "hhma",
    version,
    about = "Heterogeneous marine search: simulate, evaluate, rehearse"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run many seeded episodes per planner; print the paper's Table II beside ours.
    Eval(cmd::eval::Args),
    /// Run one episode, print its summary and plot its trajectories.
    Episode(cmd::episode::Args),
    /// Sweep one or two scenario keys (e.g. links.acoustic.loss) over values:
    /// line plots for one, a heatmap per planner for two.
    Sweep(cmd::sweep::Args),
    /// Rehearse: the sim and one process per vehicle over Zenoh on loopback
    /// (or, with --in-process, the same episodes in this process).
    Run(cmd::run::Args),
    /// Measure lockstep ticks per second over Zenoh (median per scenario) beside
    /// the in-process loop.
    Bench(cmd::bench::Args),
    /// The human command centre: print the formation summaries the UAV relays
    /// and send an operator override (--override/--estimate, --mtp, --clear).
    Hcc(cmd::hcc::Args),
    /// A MAVLink 2 ground station's view of a run over UDP: every vehicle a
    /// system, a "go to" on a UUV an operator MTP (docs/mavlink.md).
    Mavlink(cmd::mavlink::Args),
    /// Record a run from outside: every message on `hhma/<run>/**` to an MCAP
    /// file, as a second machine would (`--record` on run/episode records more).
    Record(cmd::record::Args),
    /// Replay a recording: re-publish it on Zenoh, `--check` it runs the
    /// same episode again, or `--policy ROLE=FILE` compare another policy
    /// on one vehicle's recorded inputs.
    Replay(cmd::replay::Args),
    /// Check ONNX policy files against their contract and run them on both backends.
    Inspect(cmd::inspect::Args),
    /// Policy files from elsewhere: `adopt` makes a PyTorch export a contract file.
    Policy(cmd::policy::Args),
    /// Train policies offline: `moving` (PPO) or `search` (MPRL: estimating + planning).
    Train(cmd::train::Args),
    /// One echo process of `hhma bench`'s Zenoh floor (started by the bench).
    #[command(hide = true)]
    BenchEcho(hhma_node::floor::EchoArgs),
}

/// Exit code 0, 2 for bad usage or configuration (one line), 1 for anything else:
/// the mapping every hhma binary shares.
fn main() -> ExitCode {
    hhma_node::exit_code(match hhma_node::parse_args::<Cli>().cmd {
        Cmd::Eval(a) => cmd::eval::run(a),
        Cmd::Episode(a) => cmd::episode::run(a),
        Cmd::Sweep(a) => cmd::sweep::run(a),
        Cmd::Run(a) => cmd::run::run(a),
        Cmd::Bench(a) => cmd::bench::run(a),
        Cmd::Hcc(a) => cmd::hcc::run(a),
        Cmd::Mavlink(a) => cmd::mavlink::run(a),
        Cmd::Record(a) => cmd::record::run(a),
        Cmd::Replay(a) => cmd::replay::run(a),
        Cmd::Inspect(a) => cmd::inspect::run(a),
        Cmd::Policy(a) => cmd::policy::run(a),
        Cmd::Train(a) => cmd::train::run(a),
        Cmd::BenchEcho(a) => hhma_node::floor::echo(a),
    })
}
