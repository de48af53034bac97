//! What `hhma replay` does with a recording in this process: check it and
//! compare another policy against it (docs/architecture.md#replay); the
//! Zenoh re-publishing is `hhma_node::replay`.

pub mod check;
pub mod compare;
pub mod source;
