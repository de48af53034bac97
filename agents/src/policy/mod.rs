//! ONNX policy runtime, contracts and export ("Policies as files").
//!
//! A vehicle computer loads each of its policies from a file, validates it
//! against the [`Role`]'s [contract](contract) before first use, and runs it
//! in batches on ONNX Runtime or, built with the `tract` feature, on tract
//! ([`Policy`]). The trainer writes such
//! files with [`export_onnx`]; `hhma inspect` reports on one with [`inspect`];
//! `hhma policy adopt` makes one of another exporter's network with [`adopt()`].

pub mod adopt;
pub mod contract;
mod error;
pub mod export;
mod files;
pub mod inspect;
pub mod model;
pub mod runtime;

pub use adopt::{adopt, ActionScale, Adoption, Inlined, Squash};
pub use contract::{frame_origin, Role};
pub use error::PolicyError;
pub use export::{export_onnx, Dense, MlpPolicy};
pub use files::{PolicyFiles, MODELS_DIR};
pub use inspect::{inspect, CrossCheck, InspectReport};
pub use model::{Dim, ModelInfo, TensorSig};
/// The ONNX protobuf messages policy files are made of, for code that edits one.
pub use onnx_proto as pb;
pub use runtime::{active_backend, Backend, Policy};
