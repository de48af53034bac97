//! Process-wide inference backend and the loaded [`Policy`].

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Mutex;

use ort::environment::Environment;
use ort::session::Session;
use ort::value::TensorRef;

use super::contract::{Role, OUTPUT_NAME};
use super::model::{self, ModelInfo};
use super::PolicyError;

/// Which inference engine runs policies in this process.
///
/// ONNX Runtime is the engine deployments use; tract (pure Rust, via
/// `ort-tract`, in builds with the `tract` feature) needs no native library
/// and is the fallback. `ort` keeps one
/// API and one environment per process, so the choice is made once, by the
/// first policy loaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Backend {
    /// ONNX Runtime when its library is found, else tract (with a log line).
    Auto,
    /// ONNX Runtime's shared library, loaded at start; an error if not found.
    OnnxRuntime,
    /// tract through `ort-tract`.
    Tract,
}

impl Backend {
    /// The engines this build can run (tract needs the `tract` feature).
    pub const BUILT: &'static [Backend] = if cfg!(feature = "tract") {
        &[Backend::OnnxRuntime, Backend::Tract]
    } else {
        &[Backend::OnnxRuntime]
    };

    /// The name used on command lines and in logs.
    pub const fn name(self) -> &'static str {
        match self {
            Backend::Auto => "auto",
            Backend::OnnxRuntime => "onnxruntime",
            Backend::Tract => "tract",
        }
    }
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Parses `auto`, `onnxruntime` or `tract`, for `--backend` options.
impl FromStr for Backend {
    type Err = String;

    fn from_str(s: &str) -> Result<Backend, String> {
        [Backend::Auto, Backend::OnnxRuntime, Backend::Tract]
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| {
                format!("unknown policy backend {s:?}; expected auto, onnxruntime or tract")
            })
    }
}

/// The process's inference engine, brought up by the first [`Policy::load`].
#[derive(Clone)]
struct Runtime {
    backend: Backend,
    env: Environment,
}

static RUNTIME: Mutex<Option<Runtime>> = Mutex::new(None);

/// The backend actually running policies in this process (`OnnxRuntime` or
/// `Tract`), or `None` before the first policy is loaded.
pub fn active_backend() -> Option<Backend> {
    RUNTIME
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .as_ref()
        .map(|r| r.backend)
}

/// Brings the process-wide runtime up once, honouring the first request;
/// a later request for a different concrete backend is refused, since `ort`
/// cannot switch its API inside a process.
fn runtime(requested: Backend) -> Result<Runtime, PolicyError> {
    let mut slot = RUNTIME.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(rt) = slot.as_ref() {
        if requested != Backend::Auto && requested != rt.backend {
            return Err(PolicyError::BackendUnavailable {
                requested,
                reason: format!("this process already runs policies on {}; the backend is chosen once per process", rt.backend),
            });
        }
        return Ok(rt.clone());
    }
    let init = match requested {
        Backend::OnnxRuntime => init_onnxruntime(),
        Backend::Tract => init_tract(),
        // Without tract the first cause is the one to fix: report both.
        Backend::Auto => init_onnxruntime().or_else(|ort| match init_tract() {
            Ok(tract) => {
                tracing::warn!("policy backend onnxruntime unavailable: {ort}; running on tract");
                Ok(tract)
            }
            Err(tract) => Err(format!("{ort}; and {tract}")),
        }),
    };
    let (rt, library) = init.map_err(|reason| PolicyError::BackendUnavailable {
        requested,
        reason: format!("{reason}; {BACKEND_FIX}"),
    })?;
    tracing::info!(backend = %rt.backend, %library, build = ort::info(), "policy runtime loaded");
    *slot = Some(rt.clone());
    Ok(rt)
}

/// What a user does when no engine comes up: every backend error ends with it.
const BACKEND_FIX: &str = "fix: run `bash scripts/setup-python.sh` in the checkout \
     (a .venv with the onnxruntime wheel), or set ORT_DYLIB_PATH to a libonnxruntime.so, \
     or use a build with `--features hhma-agents/tract` (pure Rust, `--backend tract`)";

/// Each engine's bring-up: `Err` is why it cannot run here.
fn init_onnxruntime() -> Result<(Runtime, String), String> {
    let path = find_onnxruntime()?;
    let env = ort::init_from(&path)
        .map_err(|e| e.to_string())?
        .with_name("hhma")
        .build()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((
        Runtime {
            backend: Backend::OnnxRuntime,
            env,
        },
        path.display().to_string(),
    ))
}

#[cfg(not(feature = "tract"))]
fn init_tract() -> Result<(Runtime, String), String> {
    Err("this build has no tract engine".into())
}

/// Why `hhma inspect` cannot cross-check on tract without the `tract` feature.
#[cfg(not(feature = "tract"))]
pub(super) const TRACT_NOT_BUILT: &str =
    "this build has no tract engine (rebuild with `--features hhma-agents/tract`)";

#[cfg(feature = "tract")]
fn init_tract() -> Result<(Runtime, String), String> {
    if !ort::set_api(ort_tract::api()) {
        return Err("another ONNX Runtime API is already installed in this process".into());
    }
    let env = ort::init()
        .with_name("hhma")
        .build()
        .map_err(|e| e.to_string())?;
    Ok((
        Runtime {
            backend: Backend::Tract,
            env,
        },
        "ort-tract (built in)".to_string(),
    ))
}

/// Locates ONNX Runtime's shared library: `ORT_DYLIB_PATH`, else the
/// `libonnxruntime.so.*` of the PyPI `onnxruntime` package in the project's
/// `.venv` (made by `scripts/setup-python.sh`), looked for in `HHMA_HOME` and
/// in every directory above the current directory and above the executable.
fn find_onnxruntime() -> Result<PathBuf, String> {
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        let path = PathBuf::from(path);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(format!("ORT_DYLIB_PATH={} is not a file", path.display()))
        };
    }
    let mut roots: Vec<PathBuf> = std::env::var_os("HHMA_HOME")
        .map(PathBuf::from)
        .into_iter()
        .collect();
    let starts = [
        std::env::current_dir().ok(),
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(Path::to_path_buf)),
    ];
    roots.extend(
        starts
            .iter()
            .flatten()
            .flat_map(|start| start.ancestors().map(Path::to_path_buf)),
    );
    roots
        .iter()
        .find_map(|root| venv_onnxruntime(&root.join(".venv")))
        .ok_or_else(|| {
            format!(
                "no ONNX Runtime library: ORT_DYLIB_PATH is unset and no .venv with the onnxruntime package was found \
                 in HHMA_HOME or above {}",
                starts.iter().flatten().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" or ")
            )
        })
}

/// `<venv>/lib/python3.*/site-packages/onnxruntime/capi/libonnxruntime.so.*`.
fn venv_onnxruntime(venv: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(venv.join("lib"))
        .ok()?
        .flatten()
        .map(|python| python.path().join("site-packages/onnxruntime/capi"))
        .filter_map(|capi| std::fs::read_dir(capi).ok())
        .flat_map(|entries| entries.flatten().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so."))
        })
        .collect();
    found.sort();
    found.pop()
}

/// A validated policy file, ready for batch inference.
///
/// Load it once when the vehicle computer starts: [`Policy::load`] refuses a
/// file that does not meet the slot's contract with an error that names the
/// file and states the contract, so the problem surfaces before the mission.
pub struct Policy {
    info: ModelInfo,
    backend: Backend,
    session: Session,
}

impl Policy {
    /// Reads, validates and loads the policy at `path` for the `expected_role`
    /// slot on `backend` (the first load in a process picks the backend).
    pub fn load(
        path: impl AsRef<Path>,
        expected_role: Role,
        backend: Backend,
    ) -> Result<Policy, PolicyError> {
        let path = path.as_ref();
        let (bytes, proto) = model::read(path)?;
        let info = model::validate(path, &proto, Some(expected_role))?;
        let rt = runtime(backend)?;
        // One thread per session: the policies are small MLPs run one row at
        // a time, and the parallelism is across episodes and vehicles; a pool
        // per session would oversubscribe the cores. A backend that does not
        // take the option (tract) keeps its own behaviour.
        let session = Session::builder(&rt.env)
            .map(|b| b.with_intra_threads(1).unwrap_or_else(|e| e.recover()))
            .and_then(|mut b| b.commit_from_memory(&bytes))
            .map_err(|e| PolicyError::Session {
                path: path.to_path_buf(),
                backend: rt.backend,
                message: e.to_string(),
            })?;
        Ok(Policy {
            info,
            backend: rt.backend,
            session,
        })
    }

    /// Runs `n` observation rows (row-major, `n × obs_dim` floats in physical
    /// units) and returns `n` action rows (`n × act_dim`, physical units).
    /// Actions are not range-checked here; see [`Role::check_action`].
    pub fn run(&mut self, obs: &[f32], n: usize) -> Result<Vec<f32>, PolicyError> {
        let role = self.info.role;
        if obs.len() != n * role.obs_dim() {
            return Err(PolicyError::BatchShape {
                path: self.info.path.clone(),
                role,
                rows: n,
                got: obs.len(),
            });
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let failed = |message: String| PolicyError::Inference {
            path: self.info.path.clone(),
            backend: self.backend,
            message,
        };
        let input = TensorRef::from_array_view(([n, role.obs_dim()], obs))
            .map_err(|e| failed(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![input])
            .map_err(|e| failed(e.to_string()))?;
        let action = outputs
            .get(OUTPUT_NAME)
            .ok_or_else(|| failed(format!("no output `{OUTPUT_NAME}`")))?;
        let (shape, data) = action
            .try_extract_tensor::<f32>()
            .map_err(|e| failed(e.to_string()))?;
        if **shape != [n as i64, role.act_dim() as i64] {
            return Err(failed(format!(
                "output `{OUTPUT_NAME}` has shape {shape:?}, expected [{n}, {}]",
                role.act_dim()
            )));
        }
        Ok(data.to_vec())
    }

    /// The slot's role (equal to the file's declared role).
    pub fn role(&self) -> Role {
        self.info.role
    }

    /// The backend running this policy: `OnnxRuntime` or `Tract`.
    pub fn backend(&self) -> Backend {
        self.backend
    }

    /// What the file declares (path, metadata, signature, parameter count).
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }
}
