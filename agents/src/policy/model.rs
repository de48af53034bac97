//! Reading a policy file and checking it against its role's contract.
//!
//! Validation works on the model proto itself (the prost types of
//! `onnx-proto`), not on a backend session: it gives the same verdict and the
//! same message on ONNX Runtime and tract, and it runs before any native code
//! sees the file.

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};

use onnx_proto::{
    tensor_proto::DataType, tensor_shape_proto::dimension::Value as DimValue, type_proto,
    GraphProto, ModelProto, ValueInfoProto,
};
use prost::Message;

use super::contract::{
    Role, COMPATIBLE_CONTRACTS, INPUT_NAME, META_CONTRACT, META_OBS_LAYOUT, META_ROLE, OPSETS,
    OUTPUT_NAME,
};
use super::PolicyError;

/// One dimension of a declared tensor shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    /// A fixed size.
    Fixed(i64),
    /// A named dynamic size, such as the batch dimension `N`.
    Symbol(String),
    /// Declared without size or name.
    Unknown,
}

/// A graph input or output as the file declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSig {
    /// Tensor name.
    pub name: String,
    /// ONNX element type name, e.g. `FLOAT`.
    pub dtype: String,
    /// Declared shape; `None` when the file declares no shape.
    pub shape: Option<Vec<Dim>>,
}

/// What a validated policy file declares; shown by `hhma inspect`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// The file the model was read from.
    pub path: PathBuf,
    /// Role from `hhma.role`.
    pub role: Role,
    /// Value of `hhma.contract`.
    pub contract_version: String,
    /// ONNX IR version.
    pub ir_version: i64,
    /// `producer_name producer_version`.
    pub producer: String,
    /// Imported opsets as (domain, version); the default domain is `ai.onnx`.
    pub opsets: Vec<(String, i64)>,
    /// Graph inputs that are not initializers.
    pub inputs: Vec<TensorSig>,
    /// Graph outputs.
    pub outputs: Vec<TensorSig>,
    /// All `metadata_props`, in file order.
    pub metadata: Vec<(String, String)>,
    /// Number of scalar weights in the initializers.
    pub parameters: usize,
}

/// Reads and decodes a policy file, telling a missing file, a file that is
/// not ONNX at all and a truncated or corrupt ONNX file apart.
pub(crate) fn read(path: &Path) -> Result<(Vec<u8>, ModelProto), PolicyError> {
    let bytes = std::fs::read(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => PolicyError::NotFound {
            path: path.to_path_buf(),
        },
        _ => PolicyError::Io {
            path: path.to_path_buf(),
            source,
        },
    })?;
    let not_onnx = |reason: &str| PolicyError::NotOnnx {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    };
    if bytes.is_empty() {
        return Err(not_onnx("the file is empty"));
    }
    match ModelProto::decode(bytes.as_slice()) {
        Ok(proto) if proto.ir_version > 0 && proto.graph.is_some() => Ok((bytes, proto)),
        Ok(_) => Err(not_onnx("it has no IR version or no graph")),
        Err(e) if starts_like_onnx(&bytes) => Err(PolicyError::Truncated {
            path: path.to_path_buf(),
            reason: e.to_string(),
        }),
        Err(e) => Err(not_onnx(&e.to_string())),
    }
}

/// ONNX writers (ours, PyTorch, onnx) put `ir_version` first: field 1 as a
/// varint (byte 0x08) with a small value. A file that opens like that but
/// does not decode was cut short or damaged, not of another kind.
fn starts_like_onnx(bytes: &[u8]) -> bool {
    matches!(bytes, [0x08, v, ..] if (1..=32).contains(v))
}

/// Checks a decoded model against the contract of the role it declares and,
/// when `expected` is given, that this is the slot's role.
pub(crate) fn validate(
    path: &Path,
    proto: &ModelProto,
    expected: Option<Role>,
) -> Result<ModelInfo, PolicyError> {
    let path_buf = || path.to_path_buf();
    let meta = |key: &str| {
        proto
            .metadata_props
            .iter()
            .find(|e| e.key == key)
            .map(|e| e.value.as_str())
    };

    let role_name = meta(META_ROLE).ok_or_else(|| PolicyError::MissingRole { path: path_buf() })?;
    let role = Role::from_name(role_name).ok_or_else(|| PolicyError::UnknownRole {
        path: path_buf(),
        found: role_name.to_string(),
    })?;
    if let Some(expected) = expected.filter(|&e| e != role) {
        return Err(PolicyError::RoleMismatch {
            path: path_buf(),
            expected,
            found: role,
        });
    }
    let contract_version = meta(META_CONTRACT)
        .filter(|v| COMPATIBLE_CONTRACTS.contains(v))
        .ok_or_else(|| PolicyError::ContractVersion {
            path: path_buf(),
            found: meta(META_CONTRACT).map(str::to_string),
        })?;
    match meta(META_OBS_LAYOUT) {
        Some(layout) if layout == role.obs_layout() => {}
        found => {
            return Err(PolicyError::ObsLayout {
                path: path_buf(),
                role,
                found: found.unwrap_or("missing").to_string(),
            })
        }
    }

    check_opset(path, proto)?;

    let graph = proto
        .graph
        .as_ref()
        .expect("read() only returns models with a graph");
    let (inputs, outputs) = signature(graph);
    let obs = single(&inputs, INPUT_NAME, "input").map_err(|reason| PolicyError::Signature {
        path: path_buf(),
        role,
        reason,
    })?;
    let action =
        single(&outputs, OUTPUT_NAME, "output").map_err(|reason| PolicyError::Signature {
            path: path_buf(),
            role,
            reason,
        })?;
    for (sig, tensor) in [(obs, INPUT_NAME), (action, OUTPUT_NAME)] {
        if sig.dtype != DataType::Float.as_str_name() {
            return Err(PolicyError::Dtype {
                path: path_buf(),
                role,
                tensor,
                found: sig.dtype.clone(),
            });
        }
    }
    if !obs.is_batch_of(role.obs_dim()) {
        return Err(PolicyError::InputShape {
            path: path_buf(),
            role,
            found: obs.shape_string(),
        });
    }
    if !action.is_batch_of(role.act_dim()) {
        return Err(PolicyError::OutputShape {
            path: path_buf(),
            role,
            found: action.shape_string(),
        });
    }

    Ok(ModelInfo {
        path: path_buf(),
        role,
        contract_version: contract_version.to_string(),
        ir_version: proto.ir_version,
        producer: format!("{} {}", proto.producer_name, proto.producer_version)
            .trim()
            .to_string(),
        opsets: proto
            .opset_import
            .iter()
            .map(|o| {
                (
                    if o.domain.is_empty() {
                        "ai.onnx".to_string()
                    } else {
                        o.domain.clone()
                    },
                    o.version,
                )
            })
            .collect(),
        inputs,
        outputs,
        metadata: proto
            .metadata_props
            .iter()
            .map(|e| (e.key.clone(), e.value.clone()))
            .collect(),
        parameters: graph
            .initializer
            .iter()
            .map(|t| t.dims.iter().map(|&d| d.max(0) as usize).product::<usize>())
            .sum(),
    })
}

/// Checks that the model imports a default-domain opset within [`OPSETS`];
/// other domains are left to the engines (PyTorch imports its own, unused).
pub(crate) fn check_opset(path: &Path, proto: &ModelProto) -> Result<(), PolicyError> {
    let found = proto
        .opset_import
        .iter()
        .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map(|o| o.version);
    match found {
        Some(v) if OPSETS.contains(&v) => Ok(()),
        found => Err(PolicyError::Opset {
            path: path.to_path_buf(),
            found,
        }),
    }
}

/// The one tensor of `sigs`, which must be called `name`.
fn single<'a>(sigs: &'a [TensorSig], name: &str, kind: &str) -> Result<&'a TensorSig, String> {
    match sigs {
        [only] if only.name == name => Ok(only),
        _ => Err(format!(
            "the graph has {kind}s [{}], expected exactly one {kind} `{name}`",
            sigs.iter()
                .map(|s| format!("`{}`", s.name))
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

/// A graph's fed inputs (initializers listed as inputs, as older exporters
/// write them, are weights, not inputs) and its outputs.
pub(crate) fn signature(graph: &GraphProto) -> (Vec<TensorSig>, Vec<TensorSig>) {
    let initializers: HashSet<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs = graph
        .input
        .iter()
        .filter(|v| !initializers.contains(v.name.as_str()))
        .map(TensorSig::from_proto)
        .collect();
    let outputs = graph.output.iter().map(TensorSig::from_proto).collect();
    (inputs, outputs)
}

impl TensorSig {
    /// The signature a graph input or output declares.
    pub(crate) fn from_proto(v: &ValueInfoProto) -> TensorSig {
        let tensor = v.r#type.as_ref().and_then(|t| match &t.value {
            Some(type_proto::Value::TensorType(tensor)) => Some(tensor),
            _ => None,
        });
        let dtype = tensor.map_or("not a tensor".to_string(), |t| {
            DataType::try_from(t.elem_type).map_or(format!("type {}", t.elem_type), |d| {
                d.as_str_name().to_string()
            })
        });
        let shape = tensor.and_then(|t| t.shape.as_ref()).map(|s| {
            s.dim
                .iter()
                .map(|d| match &d.value {
                    Some(DimValue::DimValue(v)) => Dim::Fixed(*v),
                    Some(DimValue::DimParam(p)) if !p.is_empty() => Dim::Symbol(p.clone()),
                    _ => Dim::Unknown,
                })
                .collect()
        });
        TensorSig {
            name: v.name.clone(),
            dtype,
            shape,
        }
    }

    /// `[N, width]` with a dynamic first dimension: the contract's batch shape.
    fn is_batch_of(&self, width: usize) -> bool {
        matches!(self.shape.as_deref(), Some([Dim::Symbol(_) | Dim::Unknown, Dim::Fixed(w)]) if *w == width as i64)
    }

    /// The declared shape, e.g. `[N, 9]`, or `unknown`.
    pub fn shape_string(&self) -> String {
        match &self.shape {
            None => "unknown".to_string(),
            Some(dims) => format!(
                "[{}]",
                dims.iter()
                    .map(Dim::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Fixed(v) => write!(f, "{v}"),
            Dim::Symbol(s) => f.write_str(s),
            Dim::Unknown => f.write_str("?"),
        }
    }
}

impl fmt::Display for TensorSig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dtype = if self.dtype == DataType::Float.as_str_name() {
            "float32"
        } else {
            &self.dtype
        };
        write!(f, "`{}` {dtype} {}", self.name, self.shape_string())
    }
}
