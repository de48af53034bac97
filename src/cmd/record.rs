//! `hhma record`: the stand-alone recorder of `hhma_node::recorder`, on the node runtime.

pub use hhma_node::recorder::RecordArgs as Args;

pub fn run(a: Args) -> anyhow::Result<()> {
    hhma_node::block_on(hhma_node::recorder::run(a))
}
