//! Which policy files a run uses and which backend runs them.

use super::{Backend, Policy, PolicyError, Role};
use std::path::{Path, PathBuf};

/// Where the shipped policies live, relative to the repository root.
pub const MODELS_DIR: &str = "models";

/// The policy files of a run (CLI flags `--moving-policy`,
/// `--estimating-policy`, `--planning-policy`, `--backend`).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyFiles {
    /// π^M for every UUV; `None` drives with the geometric controller.
    pub moving: Option<PathBuf>,
    /// π^E, used by the `rl` planner.
    pub estimating: PathBuf,
    /// π^P, used by the `rl` planner.
    pub planning: PathBuf,
    pub backend: Backend,
}

impl PolicyFiles {
    /// `DIR/moving.onnx`, `DIR/estimating.onnx`, `DIR/planning.onnx`.
    pub fn in_dir(dir: impl AsRef<Path>) -> Self {
        let dir = dir.as_ref();
        PolicyFiles {
            moving: Some(dir.join("moving.onnx")),
            estimating: dir.join("estimating.onnx"),
            planning: dir.join("planning.onnx"),
            backend: Backend::Auto,
        }
    }

    /// No moving policy (the geometric controller drives) and the shipped
    /// estimating and planning files: the baselines' setting.
    pub fn geometric() -> Self {
        PolicyFiles {
            moving: None,
            ..PolicyFiles::default()
        }
    }

    /// The file for `role` (`None`: the moving slot is empty).
    pub fn path(&self, role: Role) -> Option<&Path> {
        match role {
            Role::Moving => self.moving.as_deref(),
            Role::Estimating => Some(&self.estimating),
            Role::Planning => Some(&self.planning),
        }
    }

    /// Loads the policy for `role`, checked against its contract.
    ///
    /// # Errors
    /// The slot is empty, or the file is missing or violates the contract.
    pub fn load(&self, role: Role) -> Result<Policy, PolicyError> {
        let path = self.path(role).ok_or(PolicyError::EmptySlot { role })?;
        Policy::load(path, role, self.backend)
    }
}

/// The shipped policies on the default backend.
impl Default for PolicyFiles {
    fn default() -> Self {
        PolicyFiles::in_dir(MODELS_DIR)
    }
}
