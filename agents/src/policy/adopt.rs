//! `hhma policy adopt`: a network exported by another tool made into a policy file.
//!
//! `torch.onnx.export` of a Stable-Baselines3 actor writes a graph that runs
//! but is not a contract file: its tensors have the exporter's names, its batch
//! is often fixed at 1, it carries no `hhma.*` metadata, its actions are
//! normalised to [−1, 1] and its weights may sit in a `FILE.onnx.data` beside it.
//! [`adopt`] checks that the network fits a role, then rewrites exactly those
//! points: the contract's names, a symbolic batch, the exporter's unscaling
//! onto the role's action bounds and metadata, all in one self-contained file.

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Component, Path, PathBuf};

use onnx_proto::{
    tensor_proto::{DataLocation, DataType},
    GraphProto, ModelProto, NodeProto, SparseTensorProto, TensorProto,
};

use super::contract::{Role, INPUT_NAME, OUTPUT_NAME};
use super::export::{
    batch_value, contract_metadata, is_contract_key, op, tensor, unscale, BATCH_DIM,
};
use super::model::{self, Dim, TensorSig};
use super::PolicyError;

/// What the network's output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionScale {
    /// Already in the contract's physical units: written as it is, or with
    /// `clip` clamped per component onto the role's bounds (what SB3's
    /// `predict()` does outside the graph for an actor trained on them).
    Physical { clip: bool },
    /// Normalised to [−1, 1], as Stable-Baselines3 trains; squashed, then
    /// mapped onto the role's `[action_low, action_high]` per component.
    Normalised(Squash),
}

/// How a normalised output is brought into [−1, 1] before the unscaling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Squash {
    /// `tanh`: for a network that outputs the pre-squash mean (SAC-style).
    Tanh,
    /// `Clip(−1, 1)`: what SB3 does to PPO's actions outside the graph, and a
    /// no-op for a network that already ends in tanh.
    Clip,
}

/// What [`adopt`] changed, shown by `hhma policy adopt` above the inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct Adoption {
    /// The file written.
    pub out: PathBuf,
    /// The role it was adopted for.
    pub role: Role,
    /// The network's input and output as the original file declared them.
    pub original: (TensorSig, TensorSig),
    /// How the actions were mapped.
    pub actions: ActionScale,
    /// The external data files whose tensors were moved into the written file.
    pub inlined: Vec<Inlined>,
}

/// One external data file read into the adopted file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Inlined {
    /// The data file, as resolved beside the original.
    pub file: PathBuf,
    /// Tensors read from it.
    pub tensors: usize,
    /// Bytes read from it.
    pub bytes: usize,
}

/// `metadata_props` key recording what a file was adopted from: the original's
/// name, producer and how its actions were mapped (for the model card's reader).
pub const META_ADOPTED_FROM: &str = "hhma.adopted_from";

/// Prefix of every tensor `adopt` adds: a namespace no exporter writes.
const PREFIX: &str = "hhma_adopt/";

/// Reads the ONNX network at `input` (with any external data beside it), checks
/// that it has one float input and one float output of `role`'s widths, and
/// writes it to `out` as a `role` policy: inputs and outputs renamed to the
/// contract's, batch dimension symbolic, `actions` mapped onto the role's
/// bounds, the contract's metadata, every weight inside the file.
///
/// Every refusal is one [`PolicyError`] naming `input`, what does not fit and
/// how to fix it. The written file is not inspected here; the CLI runs
/// [`inspect`](super::inspect()) on it.
pub fn adopt(
    input: &Path,
    role: Role,
    actions: ActionScale,
    out: &Path,
) -> Result<Adoption, PolicyError> {
    let refuse = |reason: String| PolicyError::Adopt {
        path: input.to_path_buf(),
        reason,
    };
    let (_, mut proto) = model::read(input)?;
    model::check_opset(input, &proto)?;
    let inlined = inline_external_data(input, &mut proto)?;
    let graph = proto
        .graph
        .as_mut()
        .expect("read() only returns models with a graph");

    let (inputs, outputs) = model::signature(graph);
    let obs = single(&inputs, "input", "the observation").map_err(refuse)?;
    let action = single(&outputs, "output", "the action").map_err(refuse)?;
    check_tensor(
        obs,
        "input",
        "observations",
        role,
        role.obs_dim(),
        role.obs_layout(),
    )
    .map_err(refuse)?;
    check_tensor(
        action,
        "output",
        "actions",
        role,
        role.act_dim(),
        role.action_layout(),
    )
    .map_err(refuse)?;

    // The network's output keeps a name of ours when the tail follows it.
    let net_output = match actions {
        ActionScale::Physical { clip: false } => OUTPUT_NAME.to_string(),
        ActionScale::Physical { clip: true } => format!("{PREFIX}physical"),
        ActionScale::Normalised(_) => format!("{PREFIX}normalised"),
    };
    let mut renames = vec![
        (obs.name.as_str(), INPUT_NAME),
        (action.name.as_str(), net_output.as_str()),
    ];
    if net_output != OUTPUT_NAME {
        // The tail writes `action`: the network may not have its own.
        renames.push((action.name.as_str(), OUTPUT_NAME));
    }
    let taken = names(graph);
    if let Some((_, name)) = renames
        .iter()
        .find(|(old, new)| old != new && taken.contains(*new))
    {
        return Err(refuse(format!(
            "the graph has a tensor `{name}` of its own, a name the contract gives its input or output; \
             rename that tensor in the network and export again"
        )));
    }
    if actions == ActionScale::Normalised(Squash::Tanh)
        && produced_by(graph, &action.name) == Some("Tanh")
    {
        return Err(refuse(format!(
            "output `{}` is already a Tanh; squashing it again would shrink every action (squash with clip instead)",
            action.name
        )));
    }

    rename(graph, &obs.name, INPUT_NAME);
    rename(graph, &action.name, &net_output);
    // Shape annotations of intermediates are optional and would pin a batch of 1.
    graph.value_info.clear();
    let input_at = graph
        .input
        .iter()
        .position(|v| v.name == INPUT_NAME)
        .expect("renamed above");
    graph.input[input_at] = batch_value(INPUT_NAME, role.obs_dim());
    graph.output = vec![batch_value(OUTPUT_NAME, role.act_dim())];
    if actions == (ActionScale::Physical { clip: true }) {
        // ONNX's Clip takes scalar bounds; Max then Min broadcast per component.
        let (low, high) = (
            format!("{PREFIX}action_low"),
            format!("{PREFIX}action_high"),
        );
        let raised = format!("{PREFIX}raised");
        graph
            .initializer
            .push(tensor(&low, &[role.act_dim()], role.action_low()));
        graph
            .initializer
            .push(tensor(&high, &[role.act_dim()], role.action_high()));
        graph
            .node
            .push(op("Max", &[&net_output, &low], &raised, vec![]));
        graph
            .node
            .push(op("Min", &[&raised, &high], OUTPUT_NAME, vec![]));
    }
    if let ActionScale::Normalised(squash) = actions {
        let squashed = format!("{PREFIX}squashed");
        graph.node.push(match squash {
            Squash::Tanh => op("Tanh", &[&net_output], &squashed, vec![]),
            Squash::Clip => {
                let (min, max) = (format!("{PREFIX}minus_one"), format!("{PREFIX}plus_one"));
                graph.initializer.push(tensor(&min, &[], &[-1.0]));
                graph.initializer.push(tensor(&max, &[], &[1.0]));
                op("Clip", &[&net_output, &min, &max], &squashed, vec![])
            }
        });
        let (initializer, node) = unscale(&squashed, PREFIX, role.action_low(), role.action_high());
        graph.initializer.extend(initializer);
        graph.node.extend(node);
    }

    let mut extra: Vec<(String, String)> = proto
        .metadata_props
        .drain(..)
        .filter(|e| !is_contract_key(&e.key) && e.key != META_ADOPTED_FROM)
        .map(|e| (e.key, e.value))
        .collect();
    extra.push((
        META_ADOPTED_FROM.into(),
        format!(
            "{} (from {}; {actions})",
            input
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
            match format!("{} {}", proto.producer_name, proto.producer_version).trim() {
                "" => "an unknown producer".to_string(),
                producer => producer.to_string(),
            },
        ),
    ));
    proto.metadata_props = contract_metadata(role, &extra)?;

    let bytes = prost::Message::encode_to_vec(&proto);
    std::fs::write(out, bytes).map_err(|source| PolicyError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    Ok(Adoption {
        out: out.to_path_buf(),
        role,
        original: (obs.clone(), action.clone()),
        actions,
        inlined,
    })
}

/// The one tensor of `sigs`, or why there is not exactly one.
fn single<'a>(sigs: &'a [TensorSig], kind: &str, meaning: &str) -> Result<&'a TensorSig, String> {
    match sigs {
        [only] => Ok(only),
        _ => Err(format!(
            "{} {kind}s ({}); adopt needs exactly one ({meaning})",
            sigs.len(),
            sigs.iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
}

/// A float32 `[batch, width]` tensor whose batch is 1 or dynamic.
fn check_tensor(
    sig: &TensorSig,
    kind: &str,
    carries: &str,
    role: Role,
    width: usize,
    layout: &str,
) -> Result<(), String> {
    if sig.dtype != DataType::Float.as_str_name() {
        return Err(format!(
            "{kind} `{}` is {}; a policy's {carries} are float32 (export the network in float32, casting inside it if it needs to)",
            sig.name, sig.dtype
        ));
    }
    let fields = layout.replace(',', ", ");
    let (what, verb) = if kind == "input" {
        ("features", "takes")
    } else {
        ("components", "returns")
    };
    match sig.shape.as_deref() {
        Some([batch, Dim::Fixed(w)]) if *w == width as i64 => match batch {
            Dim::Fixed(b) if *b != 1 => Err(format!(
                "{kind} `{}` has a fixed batch of {b}; export it with batch 1 or a dynamic batch (dynamic_axes={{'{}': {{0: 'N'}}}})",
                sig.name, sig.name
            )),
            _ => Ok(()),
        },
        Some([_, Dim::Fixed(w)]) => Err(format!(
            "{kind} has {w} {what}, {} {role} policy {verb} {width} ({fields})",
            role.article()
        )),
        _ => Err(format!(
            "{kind} `{}` has shape {}; {} {role} policy {verb} [batch, {width}] ({fields})",
            sig.name,
            sig.shape_string(),
            role.article()
        )),
    }
}

/// Every tensor name the graph and its subgraphs use.
fn names(graph: &GraphProto) -> HashSet<String> {
    fn collect(g: &GraphProto, all: &mut HashSet<String>) {
        all.extend(g.input.iter().chain(&g.output).map(|v| v.name.clone()));
        all.extend(g.initializer.iter().map(|t| t.name.clone()));
        for node in &g.node {
            all.extend(node.input.iter().chain(&node.output).cloned());
            for attr in &node.attribute {
                for sub in attr.g.iter().chain(&attr.graphs) {
                    collect(sub, all);
                }
            }
        }
    }
    let mut all = HashSet::new();
    collect(graph, &mut all);
    all
}

/// The op type of the node that produces `name`, if a node does.
fn produced_by<'a>(graph: &'a GraphProto, name: &str) -> Option<&'a str> {
    graph
        .node
        .iter()
        .find(|n| n.output.iter().any(|o| o == name))
        .map(|n| n.op_type.as_str())
}

/// Renames tensor `from` to `to` wherever the graph or a subgraph names it.
fn rename(graph: &mut GraphProto, from: &str, to: &str) {
    if from == to {
        return;
    }
    for v in graph
        .input
        .iter_mut()
        .chain(&mut graph.output)
        .chain(&mut graph.value_info)
    {
        if v.name == from {
            v.name = to.to_string();
        }
    }
    for node in &mut graph.node {
        for name in node.input.iter_mut().chain(&mut node.output) {
            if name == from {
                *name = to.to_string();
            }
        }
        for attr in &mut node.attribute {
            for sub in attr.g.iter_mut().chain(&mut attr.graphs) {
                rename(sub, from, to);
            }
        }
    }
}

/// Moves every tensor stored outside the file (ONNX external data: `location`,
/// `offset`, `length` relative to the model's directory) into its `raw_data`,
/// so the written file stands alone.
fn inline_external_data(input: &Path, proto: &mut ModelProto) -> Result<Vec<Inlined>, PolicyError> {
    let dir = input.parent().unwrap_or(Path::new(""));
    let mut files: HashMap<String, Vec<u8>> = HashMap::new();
    let mut inlined: Vec<Inlined> = Vec::new();
    let mut resolve = |t: &mut TensorProto| -> Result<(), PolicyError> {
        if t.data_location != Some(DataLocation::External as i32) {
            return Ok(());
        }
        let refuse = |reason: String| PolicyError::Adopt {
            path: input.to_path_buf(),
            reason: format!("tensor `{}` {reason}", t.name),
        };
        let entry = |key: &str| {
            t.external_data
                .iter()
                .find(|e| e.key == key)
                .map(|e| e.value.as_str())
        };
        let number = |key: &str| -> Result<Option<usize>, PolicyError> {
            entry(key)
                .map(|v| {
                    v.parse().map_err(|_| {
                        refuse(format!("has external data {key} {v:?}, not a byte count"))
                    })
                })
                .transpose()
        };
        let location = entry("location")
            .ok_or_else(|| refuse("is stored externally but names no location".into()))?;
        if !Path::new(location)
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
        {
            return Err(refuse(format!(
                "is stored in {location:?}, not a relative path inside the model's directory"
            )));
        }
        let (offset, length) = (number("offset")?.unwrap_or(0), number("length")?);
        let path = dir.join(location);
        if !files.contains_key(location) {
            let bytes = std::fs::read(&path).map_err(|e| {
                refuse(format!(
                    "is stored in {}, which {}; copy that file beside {} (the exporter writes it next to the model)",
                    path.display(),
                    match e.kind() {
                        std::io::ErrorKind::NotFound => "does not exist".to_string(),
                        _ => format!("cannot be read ({e})"),
                    },
                    input.display()
                ))
            })?;
            files.insert(location.to_string(), bytes);
        }
        let bytes = &files[location];
        let end = length.map_or(Some(bytes.len()), |l| offset.checked_add(l));
        let data = end.and_then(|end| bytes.get(offset..end)).ok_or_else(|| {
            refuse(format!(
                "is stored at bytes {offset}..{} of {}, which has {} bytes; the data file belongs to another export",
                end.map_or("overflow".to_string(), |e| e.to_string()),
                path.display(),
                bytes.len()
            ))
        })?;
        t.raw_data = data.to_vec();
        t.external_data.clear();
        t.data_location = None;
        match inlined.iter_mut().find(|i| i.file == path) {
            Some(i) => {
                i.tensors += 1;
                i.bytes += data.len();
            }
            None => inlined.push(Inlined {
                file: path,
                tensors: 1,
                bytes: data.len(),
            }),
        }
        Ok(())
    };
    let graph = proto
        .graph
        .as_mut()
        .expect("read() only returns models with a graph");
    graph_tensors(graph, &mut resolve)?;
    for function in &mut proto.functions {
        for node in &mut function.node {
            node_tensors(node, &mut resolve)?;
        }
    }
    Ok(inlined)
}

type TensorFn<'a> = dyn FnMut(&mut TensorProto) -> Result<(), PolicyError> + 'a;

/// Calls `f` on every tensor a graph holds: initializers and node attributes,
/// subgraphs included.
fn graph_tensors(graph: &mut GraphProto, f: &mut TensorFn<'_>) -> Result<(), PolicyError> {
    for t in &mut graph.initializer {
        f(t)?;
    }
    for s in &mut graph.sparse_initializer {
        sparse_tensors(s, f)?;
    }
    for node in &mut graph.node {
        node_tensors(node, f)?;
    }
    Ok(())
}

fn node_tensors(node: &mut NodeProto, f: &mut TensorFn<'_>) -> Result<(), PolicyError> {
    for attr in &mut node.attribute {
        for t in attr.t.iter_mut().chain(&mut attr.tensors) {
            f(t)?;
        }
        for s in attr
            .sparse_tensor
            .iter_mut()
            .chain(&mut attr.sparse_tensors)
        {
            sparse_tensors(s, f)?;
        }
        for g in attr.g.iter_mut().chain(&mut attr.graphs) {
            graph_tensors(g, f)?;
        }
    }
    Ok(())
}

fn sparse_tensors(s: &mut SparseTensorProto, f: &mut TensorFn<'_>) -> Result<(), PolicyError> {
    for t in s.values.iter_mut().chain(&mut s.indices) {
        f(t)?;
    }
    Ok(())
}

impl fmt::Display for ActionScale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ActionScale::Physical { clip: false } => f.write_str("physical actions"),
            ActionScale::Physical { clip: true } => f.write_str("physical actions, clip"),
            ActionScale::Normalised(Squash::Tanh) => f.write_str("normalised actions, tanh"),
            ActionScale::Normalised(Squash::Clip) => f.write_str("normalised actions, clip"),
        }
    }
}

impl fmt::Display for Adoption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (obs, action) = &self.original;
        let role = self.role;
        writeln!(
            f,
            "adopted     {} as {} {role} policy",
            self.out.display(),
            role.article()
        )?;
        writeln!(
            f,
            "input       {obs} → `{INPUT_NAME}` float32 [{BATCH_DIM}, {}]",
            role.obs_dim()
        )?;
        writeln!(
            f,
            "output      {action} → `{OUTPUT_NAME}` float32 [{BATCH_DIM}, {}]",
            role.act_dim()
        )?;
        let bounds = role
            .action_layout()
            .split(',')
            .zip(role.action_low().iter().zip(role.action_high()))
            .map(|(field, (l, h))| format!("{field} [{l}, {h}]"))
            .collect::<Vec<_>>()
            .join(", ");
        match self.actions {
            ActionScale::Physical { clip: false } => {
                writeln!(f, "actions     physical, written unchanged")?
            }
            ActionScale::Physical { clip: true } => {
                writeln!(f, "actions     physical, clipped onto {bounds}")?
            }
            ActionScale::Normalised(squash) => writeln!(
                f,
                "actions     normalised: {}, then low + (a + 1)·(high − low)/2 onto {bounds}",
                match squash {
                    Squash::Tanh => "Tanh",
                    Squash::Clip => "Clip(−1, 1)",
                }
            )?,
        }
        if self.inlined.is_empty() {
            write!(f, "weights     inside the file already")
        } else {
            let files = self
                .inlined
                .iter()
                .map(|i| {
                    format!(
                        "{} tensors ({} bytes) from {}",
                        i.tensors,
                        i.bytes,
                        i.file.display()
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            write!(f, "weights     moved into the file: {files}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{export_onnx, MlpPolicy};
    use onnx_proto::StringStringEntryProto;
    use prost::Message;

    /// An exported policy whose first weight is stored in `location` outside the file.
    fn with_external_weight(dir: &Path, location: &str) -> PathBuf {
        let path = dir.join("p.onnx");
        export_onnx(&MlpPolicy::random(Role::Moving, &[4], 1), &path, &[]).unwrap();
        let mut proto = ModelProto::decode(std::fs::read(&path).unwrap().as_slice()).unwrap();
        let t = &mut proto.graph.as_mut().unwrap().initializer[0];
        t.data_location = Some(DataLocation::External as i32);
        t.external_data = vec![StringStringEntryProto {
            key: "location".into(),
            value: location.into(),
        }];
        std::fs::write(&path, proto.encode_to_vec()).unwrap();
        path
    }

    #[test]
    fn external_data_outside_the_models_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        for location in ["../weights.data", "/etc/passwd"] {
            let path = with_external_weight(dir.path(), location);
            let err = adopt(
                &path,
                Role::Moving,
                ActionScale::Physical { clip: false },
                &dir.path().join("out.onnx"),
            )
            .unwrap_err();
            assert!(
                matches!(&err, PolicyError::Adopt { reason, .. } if reason.contains("not a relative path inside the model's directory")),
                "{err}"
            );
        }
    }
}
