//! Writing a trained MLP policy as an ONNX file that meets the contract.
//!
//! The trainer produces plain weight matrices; this module turns them into a
//! self-contained ONNX graph with the observation normalisation and the
//! action squashing inside it (docs/architecture.md#policy-contract: the file
//! maps physical observations to physical actions, so any runtime can run it
//! unchanged).
//! The protobuf messages are the prost types that `tract-onnx` ships, so no
//! encoding is written by hand.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tract_onnx::pb::{
    attribute_proto::AttributeType,
    tensor_proto::DataType,
    tensor_shape_proto::{dimension::Value as DimValue, Dimension},
    type_proto, AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto,
    StringStringEntryProto, TensorProto, TensorShapeProto, TypeProto, ValueInfoProto,
};

use super::contract::{
    Role, CONTRACT_VERSION, INPUT_NAME, META_CONTRACT, META_OBS_LAYOUT, META_ROLE, OUTPUT_NAME,
};
use super::PolicyError;

/// ONNX IR version written; 8 is read by every ONNX Runtime since 1.10 and by tract.
pub const IR_VERSION: i64 = 8;
/// Default-domain opset written; 17 has every operator the graph uses.
pub const OPSET: i64 = 17;
/// Symbolic name of the batch dimension, so one file serves any batch size.
pub const BATCH_DIM: &str = "N";

/// One fully connected layer: `y = W x + b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    /// Width of the layer's input.
    pub inputs: usize,
    /// Width of the layer's output.
    pub outputs: usize,
    /// Row-major `[outputs][inputs]`, as PyTorch's `nn.Linear.weight`.
    pub weight: Vec<f32>,
    /// `[outputs]`.
    pub bias: Vec<f32>,
}

/// A deterministic MLP policy in physical units, as the trainer exports it.
///
/// Graph (and [`MlpPolicy::forward`]): `x = (obs − obs_mean) / obs_std`; each
/// hidden layer `x = tanh(W x + b)`; the last layer `z = W x + b`, then
/// `action = action_low + (tanh(z) + 1) / 2 · (action_high − action_low)`,
/// so every action lies inside the bounds it was trained for.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpPolicy {
    /// Slot the policy is for; fixes the observation and action widths.
    pub role: Role,
    /// Per-field observation mean, `[obs_dim]`.
    pub obs_mean: Vec<f32>,
    /// Per-field observation standard deviation, `[obs_dim]`, all > 0.
    pub obs_std: Vec<f32>,
    /// Hidden layers then the output layer; at least one.
    pub layers: Vec<Dense>,
    /// Lower action bound, `[act_dim]` (usually `role.action_low()`).
    pub action_low: Vec<f32>,
    /// Upper action bound, `[act_dim]` (usually `role.action_high()`).
    pub action_high: Vec<f32>,
}

impl MlpPolicy {
    /// Reference forward pass in pure Rust with the same operations, in the
    /// same order, as the exported graph: the trainer uses it for rollouts and
    /// the tests use it to check both ONNX backends.
    ///
    /// `obs` is `N` rows of `role.obs_dim()` floats; returns `N` rows of
    /// `role.act_dim()` floats.
    ///
    /// # Panics
    /// If `obs.len()` is not a multiple of the observation width, or the policy
    /// is malformed (see [`MlpPolicy::validate`]).
    pub fn forward(&self, obs: &[f32]) -> Vec<f32> {
        let obs_dim = self.role.obs_dim();
        assert!(
            obs.len().is_multiple_of(obs_dim),
            "{} floats are not whole rows of {obs_dim}",
            obs.len()
        );
        let scale = self.action_scale();
        let mut out = Vec::with_capacity(obs.len() / obs_dim * self.role.act_dim());
        for row in obs.chunks_exact(obs_dim) {
            out.extend(
                self.pre_squash(row)
                    .iter()
                    .zip(self.action_low.iter().zip(&scale))
                    .map(|(&z, (&low, &scale))| low + (z.tanh() + 1.0) * scale),
            );
        }
        out
    }

    /// The network output z of one observation row, before the squash into
    /// the action bounds: what a trainer's Gaussian is centred on.
    pub fn pre_squash(&self, row: &[f32]) -> Vec<f32> {
        let mut x: Vec<f32> = row
            .iter()
            .zip(self.obs_mean.iter().zip(&self.obs_std))
            .map(|(&o, (&m, &s))| (o - m) / s)
            .collect();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.apply(&x);
            if i < last {
                x.iter_mut().for_each(|v| *v = v.tanh());
            }
        }
        x
    }

    /// A policy with random weights and normalisation, for test fixtures and
    /// benchmarks only: it has never seen the ocean and must never be shipped.
    ///
    /// Weights are Glorot-uniform, biases small, `obs_mean` in ±50 and
    /// `obs_std` in [0.5, 20], actions bounded by the role's contract; the same
    /// seed always gives the same policy.
    pub fn random(role: Role, hidden: &[usize], seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let obs_dim = role.obs_dim();
        let obs_mean = (0..obs_dim)
            .map(|_| rng.random_range(-50.0..50.0))
            .collect();
        let obs_std = (0..obs_dim).map(|_| rng.random_range(0.5..20.0)).collect();
        let widths: Vec<usize> = std::iter::once(obs_dim)
            .chain(hidden.iter().copied())
            .chain(std::iter::once(role.act_dim()))
            .collect();
        let layers = widths
            .windows(2)
            .map(|w| {
                let (inputs, outputs) = (w[0], w[1]);
                let limit = (6.0 / (inputs + outputs) as f32).sqrt();
                Dense {
                    inputs,
                    outputs,
                    weight: (0..inputs * outputs)
                        .map(|_| rng.random_range(-limit..limit))
                        .collect(),
                    bias: (0..outputs).map(|_| rng.random_range(-0.1..0.1)).collect(),
                }
            })
            .collect();
        MlpPolicy {
            role,
            obs_mean,
            obs_std,
            layers,
            action_low: role.action_low().to_vec(),
            action_high: role.action_high().to_vec(),
        }
    }

    /// `rows` observations spread over ±3 standard deviations around the
    /// policy's own normalisation mean: inputs that exercise the whole graph
    /// (neither all-zero nor saturating), for tests and benchmarks.
    pub fn sample_observations(&self, rows: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..rows)
            .flat_map(|_| self.obs_mean.iter().zip(&self.obs_std))
            .map(|(&m, &s)| m + s * rng.random_range(-3.0..3.0))
            .collect()
    }

    /// Checks that the layers chain from `obs_dim` to `act_dim`, every vector
    /// has its declared length, `obs_std` is positive and the bounds are
    /// finite and ordered, so a malformed trainer output fails at export and
    /// not on a vehicle.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let role = self.role;
        let invalid = |reason: String| Err(PolicyError::InvalidMlp { role, reason });
        let (obs_dim, act_dim) = (role.obs_dim(), role.act_dim());
        if self.obs_mean.len() != obs_dim || self.obs_std.len() != obs_dim {
            return invalid(format!(
                "obs_mean has {} and obs_std {} entries, expected {obs_dim}",
                self.obs_mean.len(),
                self.obs_std.len()
            ));
        }
        if let Some(i) = self
            .obs_std
            .iter()
            .position(|s| !(s.is_finite() && *s > 0.0))
        {
            return invalid(format!(
                "obs_std[{i}] = {} must be finite and > 0",
                self.obs_std[i]
            ));
        }
        if self.action_low.len() != act_dim || self.action_high.len() != act_dim {
            return invalid(format!(
                "action_low has {} and action_high {} entries, expected {act_dim}",
                self.action_low.len(),
                self.action_high.len()
            ));
        }
        if let Some(i) = (0..act_dim).find(|&i| {
            let (l, h) = (self.action_low[i], self.action_high[i]);
            !(l.is_finite() && h.is_finite() && l < h)
        }) {
            return invalid(format!(
                "action bound {i} is [{}, {}], expected finite low < high",
                self.action_low[i], self.action_high[i]
            ));
        }
        if self.layers.is_empty() {
            return invalid("no layers".into());
        }
        let mut width = obs_dim;
        for (i, layer) in self.layers.iter().enumerate() {
            if layer.inputs != width {
                return invalid(format!(
                    "layer {i} takes {} inputs, the previous width is {width}",
                    layer.inputs
                ));
            }
            if layer.weight.len() != layer.inputs * layer.outputs
                || layer.bias.len() != layer.outputs
            {
                return invalid(format!(
                    "layer {i} has {} weights and {} biases, expected {} × {} and {}",
                    layer.weight.len(),
                    layer.bias.len(),
                    layer.outputs,
                    layer.inputs,
                    layer.outputs
                ));
            }
            width = layer.outputs;
        }
        if width != act_dim {
            return invalid(format!(
                "the last layer has {width} outputs, expected {act_dim}"
            ));
        }
        Ok(())
    }

    /// Half the action range; the graph stores exactly these values so the
    /// reference and the file compute the same floats.
    fn action_scale(&self) -> Vec<f32> {
        self.action_high
            .iter()
            .zip(&self.action_low)
            .map(|(&h, &l)| 0.5 * (h - l))
            .collect()
    }

    /// Builds the ONNX model proto (see the type's doc for the graph).
    fn to_model(&self, extra_metadata: &[(String, String)]) -> Result<ModelProto, PolicyError> {
        self.validate()?;
        let reserved = [META_ROLE, META_CONTRACT, META_OBS_LAYOUT];
        if let Some((key, _)) = extra_metadata
            .iter()
            .find(|(k, _)| reserved.contains(&k.as_str()))
        {
            return Err(PolicyError::ReservedMetadata { key: key.clone() });
        }
        let role = self.role;
        let mut initializer = vec![
            tensor("obs_mean", &[role.obs_dim()], &self.obs_mean),
            tensor("obs_std", &[role.obs_dim()], &self.obs_std),
            tensor("one", &[1], &[1.0]),
            tensor("action_low", &[role.act_dim()], &self.action_low),
            tensor("action_scale", &[role.act_dim()], &self.action_scale()),
        ];
        let mut node = vec![
            op("Sub", &[INPUT_NAME, "obs_mean"], "centred", vec![]),
            op("Div", &["centred", "obs_std"], "x0", vec![]),
        ];
        let mut x = "x0".to_string();
        for (i, layer) in self.layers.iter().enumerate() {
            let (w, b, z) = (
                format!("dense{i}.weight"),
                format!("dense{i}.bias"),
                format!("z{i}"),
            );
            initializer.push(tensor(&w, &[layer.outputs, layer.inputs], &layer.weight));
            initializer.push(tensor(&b, &[layer.outputs], &layer.bias));
            node.push(op("Gemm", &[&x, &w, &b], &z, vec![int_attr("transB", 1)]));
            x = format!("t{i}");
            node.push(op("Tanh", &[&z], &x, vec![]));
        }
        node.extend([
            op("Add", &[&x, "one"], "unit", vec![]),
            op("Mul", &["unit", "action_scale"], "offset", vec![]),
            op("Add", &["action_low", "offset"], OUTPUT_NAME, vec![]),
        ]);
        let metadata_props = [
            (META_ROLE, role.name()),
            (META_CONTRACT, CONTRACT_VERSION),
            (META_OBS_LAYOUT, role.obs_layout()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .chain(extra_metadata.iter().cloned())
        .map(|(key, value)| StringStringEntryProto { key, value })
        .collect();
        Ok(ModelProto {
            ir_version: IR_VERSION,
            opset_import: vec![OperatorSetIdProto {
                domain: String::new(),
                version: OPSET,
            }],
            producer_name: "hhma".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            doc_string: format!("hhma {role} policy: {}", role.contract()),
            graph: Some(GraphProto {
                name: format!("hhma_{role}_policy"),
                node,
                initializer,
                input: vec![batch_value(INPUT_NAME, role.obs_dim())],
                output: vec![batch_value(OUTPUT_NAME, role.act_dim())],
                ..Default::default()
            }),
            metadata_props,
            ..Default::default()
        })
    }
}

impl Dense {
    /// `W x + b` for one row, accumulating in the order of the row.
    fn apply(&self, x: &[f32]) -> Vec<f32> {
        self.weight
            .chunks_exact(self.inputs)
            .zip(&self.bias)
            .map(|(w, &b)| w.iter().zip(x).map(|(&w, &x)| w * x).sum::<f32>() + b)
            .collect()
    }
}

/// Writes `p` to `path` as an ONNX model meeting its role's contract, with
/// dynamic batch dimension [`BATCH_DIM`], opset [`OPSET`], the contract
/// metadata and `extra_metadata` (e.g. training seed and steps for the model
/// card; the three contract keys are reserved).
pub fn export_onnx(
    p: &MlpPolicy,
    path: &Path,
    extra_metadata: &[(String, String)],
) -> Result<(), PolicyError> {
    let bytes = prost::Message::encode_to_vec(&p.to_model(extra_metadata)?);
    std::fs::write(path, bytes).map_err(|source| PolicyError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn tensor(name: &str, dims: &[usize], values: &[f32]) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: DataType::Float as i32,
        float_data: values.to_vec(),
        ..Default::default()
    }
}

fn op(op_type: &str, inputs: &[&str], output: &str, attribute: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        name: output.into(),
        op_type: op_type.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        attribute,
        ..Default::default()
    }
}

fn int_attr(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i,
        ..Default::default()
    }
}

/// A float32 `[N, width]` graph input or output.
fn batch_value(name: &str, width: usize) -> ValueInfoProto {
    let dim = |value| Dimension {
        value: Some(value),
        denotation: String::new(),
    };
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(type_proto::Value::TensorType(type_proto::Tensor {
                elem_type: DataType::Float as i32,
                shape: Some(TensorShapeProto {
                    dim: vec![
                        dim(DimValue::DimParam(BATCH_DIM.into())),
                        dim(DimValue::DimValue(width as i64)),
                    ],
                }),
            })),
            denotation: String::new(),
        }),
        doc_string: String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_policies_are_valid_and_bounded() {
        for role in Role::ALL {
            let p = MlpPolicy::random(role, &[16, 8], 7);
            p.validate().unwrap();
            assert_eq!(
                p,
                MlpPolicy::random(role, &[16, 8], 7),
                "same seed, same policy"
            );
            let obs: Vec<f32> = (0..role.obs_dim() * 4).map(|i| i as f32 - 20.0).collect();
            let act = p.forward(&obs);
            assert_eq!(act.len(), 4 * role.act_dim());
            for row in act.chunks_exact(role.act_dim()) {
                role.check_action(row).unwrap();
            }
        }
    }

    #[test]
    fn malformed_policies_and_reserved_keys_are_refused() {
        let mut p = MlpPolicy::random(Role::Moving, &[4], 1);
        p.layers[1].outputs = 4;
        assert!(matches!(p.validate(), Err(PolicyError::InvalidMlp { .. })));
        let p = MlpPolicy::random(Role::Moving, &[4], 1);
        let extra = [(META_ROLE.to_string(), "planning".to_string())];
        assert!(matches!(
            p.to_model(&extra),
            Err(PolicyError::ReservedMetadata { .. })
        ));
    }
}
