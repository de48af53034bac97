//! `hhma mavlink`: the ground-station gateway of `hhma_node::mavlink`, on the
//! node runtime.

pub use hhma_node::mavlink::MavlinkArgs as Args;

pub fn run(a: Args) -> anyhow::Result<()> {
    // The gateway logs the ground station's bad input (at most once a second).
    hhma_node::init_logging();
    hhma_node::block_on(hhma_node::mavlink::run(a))
}
