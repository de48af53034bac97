//! `hhma-usv`: the USV computer as a Zenoh agent (see `hhma_node::agent`).

fn main() -> std::process::ExitCode {
    hhma_node::agent::main(hhma_node::agent::Role::Usv)
}
