//! Every way a policy file, an export or an inference call can fail.
//!
//! Each load failure is its own variant naming the file and the expectation,
//! so a vehicle engineer who swaps a policy file learns from one line what is
//! wrong with it, and tests can assert the exact cause.

use std::path::PathBuf;

use super::contract::{
    Role, COMPATIBLE_CONTRACTS, INPUT_NAME, META_CONTRACT, META_OBS_LAYOUT, META_ROLE, OPSETS,
    OUTPUT_NAME, RETRAIN_HINT,
};
use super::runtime::Backend;

/// Error of the policy runtime, the exporter and the inspector.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The policy path does not exist.
    #[error("{}: no such policy file{}", path.display(), hhma_sim::config::relative_hint(path))]
    NotFound { path: PathBuf },

    /// Reading or writing the file failed for another reason.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The bytes are not an ONNX model at all (wrong kind of file).
    #[error("{}: not an ONNX model ({reason}); expected an ONNX ModelProto file", path.display())]
    NotOnnx { path: PathBuf, reason: String },

    /// The file starts like an ONNX model but ends early or is corrupt.
    #[error("{}: truncated or corrupt ONNX file ({reason}); copy the policy file again", path.display())]
    Truncated { path: PathBuf, reason: String },

    /// No `hhma.role` metadata entry: the file does not say what it is for.
    #[error("{}: missing metadata `{META_ROLE}`; expected one of moving, estimating, planning", path.display())]
    MissingRole { path: PathBuf },

    /// `hhma.role` names a role this runtime does not know.
    #[error("{}: unknown `{META_ROLE}` value {found:?}; expected one of moving, estimating, planning", path.display())]
    UnknownRole { path: PathBuf, found: String },

    /// The file declares a different role than the slot it was loaded into.
    #[error("{}: declares `{META_ROLE}`={found} but was loaded as the {expected} policy; {}", path.display(), expected.contract())]
    RoleMismatch {
        path: PathBuf,
        expected: Role,
        found: Role,
    },

    /// `hhma.contract` is missing or names a version this runtime does not implement.
    #[error("{}: `{META_CONTRACT}` is {}, this runtime reads contract {}; {RETRAIN_HINT}", path.display(), found.as_deref().map_or("missing".to_string(), |v| format!("{v:?}")), COMPATIBLE_CONTRACTS.join(" or "))]
    ContractVersion {
        path: PathBuf,
        found: Option<String>,
    },

    /// `hhma.obs_layout` names other fields (or another order) than the contract.
    #[error("{}: `{META_OBS_LAYOUT}` is {found:?}, but {}", path.display(), role.contract())]
    ObsLayout {
        path: PathBuf,
        role: Role,
        found: String,
    },

    /// The file imports a default-domain opset outside [`OPSETS`] (or none).
    #[error("{}: imports {}; policy files use ai.onnx opset {}–{}, which both ONNX Runtime and tract run; export with an opset in that range (torch.onnx.export(..., opset_version=18))", path.display(), found.map_or("no ai.onnx opset".to_string(), |v| format!("ai.onnx opset {v}")), OPSETS.start(), OPSETS.end())]
    Opset { path: PathBuf, found: Option<i64> },

    /// The graph's inputs or outputs are not exactly one `obs` and one `action`.
    #[error("{}: {reason}; {}", path.display(), role.contract())]
    Signature {
        path: PathBuf,
        role: Role,
        reason: String,
    },

    /// `obs` has the wrong shape (usually the wrong observation width).
    #[error("{}: input `{INPUT_NAME}` has shape {found}, expected [N, {}]; {}", path.display(), role.obs_dim(), role.contract())]
    InputShape {
        path: PathBuf,
        role: Role,
        found: String,
    },

    /// `action` has the wrong shape (usually the wrong action width).
    #[error("{}: output `{OUTPUT_NAME}` has shape {found}, expected [N, {}]; {}", path.display(), role.act_dim(), role.contract())]
    OutputShape {
        path: PathBuf,
        role: Role,
        found: String,
    },

    /// A contract tensor is not float32.
    #[error("{}: `{tensor}` has element type {found}, expected float32; {}", path.display(), role.contract())]
    Dtype {
        path: PathBuf,
        role: Role,
        tensor: &'static str,
        found: String,
    },

    /// A network given to [`adopt`](super::adopt()) that cannot become a policy
    /// file: what does not fit and how to fix it.
    #[error("{}: {reason}", path.display())]
    Adopt { path: PathBuf, reason: String },

    /// An [`MlpPolicy`](super::MlpPolicy) whose shapes or values cannot make a valid file.
    #[error("invalid {role} MLP policy: {reason}")]
    InvalidMlp { role: Role, reason: String },

    /// Extra export metadata tried to override a key the contract owns.
    #[error(
        "metadata key `{key}` is set by the exporter from the policy's role; pass another key"
    )]
    ReservedMetadata { key: String },

    /// A policy was asked for a slot the run left empty.
    #[error("no {role} policy file given; {}", role.contract())]
    EmptySlot { role: Role },

    /// The requested backend cannot be brought up in this process.
    #[error("policy backend {requested} unavailable: {reason}")]
    BackendUnavailable { requested: Backend, reason: String },

    /// The backend creating a session from a validated file refused it.
    #[error("{}: {backend} could not load the model: {message}", path.display())]
    Session {
        path: PathBuf,
        backend: Backend,
        message: String,
    },

    /// `run` was given a buffer that is not `n` rows of the role's width.
    #[error("{}: run got {got} floats for {rows} rows, expected {rows} × {} = {} ({} policy)", path.display(), role.obs_dim(), rows * role.obs_dim(), role)]
    BatchShape {
        path: PathBuf,
        role: Role,
        rows: usize,
        got: usize,
    },

    /// Inference itself failed or returned something outside the signature.
    #[error("{}: inference on {backend} failed: {message}", path.display())]
    Inference {
        path: PathBuf,
        backend: Backend,
        message: String,
    },

    /// An action row has the wrong number of components.
    #[error("{role} action has {found} components, expected {}", role.act_dim())]
    ActionWidth { role: Role, found: usize },

    /// An action component is NaN or outside its physical bounds.
    #[error("{role} action component {index} ({field}) = {value} is outside [{low}, {high}]")]
    ActionOutOfContract {
        role: Role,
        index: usize,
        field: &'static str,
        value: f32,
        low: f32,
        high: f32,
    },
}
