//! `hhma hcc`: the human command centre of `hhma_node::hcc`, on the node runtime.

pub use hhma_node::hcc::HccArgs as Args;

pub fn run(a: Args) -> anyhow::Result<()> {
    hhma_node::block_on(hhma_node::hcc::run(a))
}
