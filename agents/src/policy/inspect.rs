//! `hhma inspect`: what a policy file declares and whether it keeps its contract.
//!
//! The CLI prints the report and maps an error to exit code 1. Besides the
//! declared signature it runs one batch, on the process's backend and on tract
//! directly, so a user sees before deployment that the file loads, runs and
//! gives the same actions on both engines.

use std::fmt;
use std::path::Path;

use super::contract::Role;
use super::model::{self, ModelInfo};
use super::runtime::{Backend, Policy};
use super::PolicyError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Rows in the inspection batch.
pub const INSPECT_ROWS: usize = 64;
/// Observations of the inspection batch are uniform in ±this, which spans the
/// 200 m search cube in every coordinate (and saturates nothing the graph's
/// own normalisation does not).
const INSPECT_OBS_SPAN: f32 = 200.0;

/// Result of running the inspection batch on a second engine.
#[derive(Debug, Clone, PartialEq)]
pub enum CrossCheck {
    /// Both engines ran; the largest absolute difference between their actions.
    Compared { against: Backend, max_abs_diff: f32 },
    /// Only one engine could run in this process, and why.
    Unavailable(String),
}

/// Everything `hhma inspect` shows about one policy file.
#[derive(Debug, Clone, PartialEq)]
pub struct InspectReport {
    /// What the file declares.
    pub model: ModelInfo,
    /// Backend that ran the batch through [`Policy`].
    pub backend: Backend,
    /// Rows in the batch.
    pub rows: usize,
    /// Rows with an action outside the role's bounds (see [`Role::check_action`]).
    pub rows_out_of_bounds: usize,
    /// The first of those rows' violations (component, value, bounds), for
    /// a message that shows how far out the actions are.
    pub first_violation: Option<String>,
    /// Agreement with the second engine.
    pub cross_check: CrossCheck,
}

/// Validates the policy at `path` against the contract of the role it
/// declares, runs one batch and cross-checks it; a file that violates its
/// contract is an error.
pub fn inspect(path: impl AsRef<Path>) -> Result<InspectReport, PolicyError> {
    let path = path.as_ref();
    let (_, proto) = model::read(path)?;
    let role = model::validate(path, &proto, None)?.role;
    let mut policy = Policy::load(path, role, Backend::Auto)?;
    let obs = inspection_batch(role);
    let actions = policy.run(&obs, INSPECT_ROWS)?;
    let violations: Vec<PolicyError> = actions
        .chunks_exact(role.act_dim())
        .filter_map(|a| role.check_action(a).err())
        .collect();
    let cross_check = match policy.backend() {
        Backend::OnnxRuntime => second_opinion(path, role, &obs, &actions)?,
        other => CrossCheck::Unavailable(format!(
            "this process runs policies on {other}; ONNX Runtime is not loaded (see scripts/setup-python.sh or ORT_DYLIB_PATH)"
        )),
    };
    Ok(InspectReport {
        model: policy.info().clone(),
        backend: policy.backend(),
        rows: INSPECT_ROWS,
        rows_out_of_bounds: violations.len(),
        first_violation: violations.first().map(ToString::to_string),
        cross_check,
    })
}

fn inspection_batch(role: Role) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    (0..INSPECT_ROWS * role.obs_dim())
        .map(|_| rng.random_range(-INSPECT_OBS_SPAN..INSPECT_OBS_SPAN))
        .collect()
}

/// The batch on tract without `ort` in between: the process's `ort` API is
/// ONNX Runtime here, and tract's own API gives the independent second opinion.
#[cfg(feature = "tract")]
fn second_opinion(
    path: &Path,
    role: Role,
    obs: &[f32],
    actions: &[f32],
) -> Result<CrossCheck, PolicyError> {
    use tract_onnx::prelude::{
        tract_ndarray, tvec, Framework, InferenceModelExt, IntoRunnable, Tensor,
    };
    let failed = |e: tract_onnx::prelude::TractError| PolicyError::Inference {
        path: path.to_path_buf(),
        backend: Backend::Tract,
        message: format!("{e:#}"),
    };
    let plan = tract_onnx::onnx()
        .model_for_path(path)
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(failed)?;
    let rows = obs.len() / role.obs_dim();
    let input: Tensor = tract_ndarray::Array2::from_shape_vec((rows, role.obs_dim()), obs.to_vec())
        .expect("the batch is whole rows")
        .into();
    let outputs = plan.run(tvec!(input.into())).map_err(failed)?;
    let view = outputs[0].try_as_plain_ram().map_err(failed)?;
    let reference = view.as_slice::<f32>().map_err(failed)?;
    let max_abs_diff = actions
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    Ok(CrossCheck::Compared {
        against: Backend::Tract,
        max_abs_diff,
    })
}

/// Without the `tract` feature there is no second engine to ask.
#[cfg(not(feature = "tract"))]
fn second_opinion(_: &Path, _: Role, _: &[f32], _: &[f32]) -> Result<CrossCheck, PolicyError> {
    Ok(CrossCheck::Unavailable(
        super::runtime::TRACT_NOT_BUILT.into(),
    ))
}

impl fmt::Display for InspectReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.model;
        let opsets: Vec<String> = m.opsets.iter().map(|(d, v)| format!("{d} {v}")).collect();
        writeln!(f, "policy      {}", m.path.display())?;
        writeln!(
            f,
            "role        {} (contract {})",
            m.role, m.contract_version
        )?;
        writeln!(
            f,
            "producer    {}",
            if m.producer.is_empty() {
                "unknown"
            } else {
                &m.producer
            }
        )?;
        writeln!(
            f,
            "format      ONNX IR {}, opset {}",
            m.ir_version,
            opsets.join(", ")
        )?;
        for input in &m.inputs {
            writeln!(f, "input       {input}  ({})", m.role.obs_layout())?;
        }
        for output in &m.outputs {
            writeln!(f, "output      {output}  ({})", m.role.action_layout())?;
        }
        writeln!(f, "parameters  {}", m.parameters)?;
        for (i, (key, value)) in m.metadata.iter().enumerate() {
            writeln!(
                f,
                "{:<12}{key} = {value}",
                if i == 0 { "metadata" } else { "" }
            )?;
        }
        write!(
            f,
            "batch       {} rows on {}: {} outside the action bounds; ",
            self.rows, self.backend, self.rows_out_of_bounds
        )?;
        match &self.cross_check {
            CrossCheck::Compared {
                against,
                max_abs_diff,
            } => {
                write!(f, "max |{} − {against}| = {max_abs_diff:.3e}", self.backend)
            }
            CrossCheck::Unavailable(why) => write!(f, "no cross-check: {why}"),
        }
    }
}
