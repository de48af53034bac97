//! `hhma-sim`: the simulated ocean as a Zenoh node (see `hhma_node::sim`).

fn main() -> std::process::ExitCode {
    hhma_node::sim::main()
}
