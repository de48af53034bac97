//! `SearchCore`: the search task one decision at a time
//! ([`hhma_train::search::SearchGame`]) for `hhma.SearchEnv`.

use hhma_agents::policy::{Backend, Policy, PolicyFiles, Role};
use hhma_links::LinkConfig;
use hhma_sim::config::{parse_value, Scenario};
use hhma_train::moving::Preset;
use hhma_train::search::{SearchGame, SearchTrainConfig, Turn};
use numpy::{PyArray1, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// The waiting decision as Python sees it: role name, formation,
/// observation, critic state.
type TurnOut<'py> = (
    &'static str,
    usize,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
);

/// What answering returns: each formation's (r^E, r^P) if a tick completed,
/// the episode's outcome if it ended, else the next decision.
type AnswerOut<'py> = (
    Option<Vec<(f64, f64)>>,
    Option<Bound<'py, PyDict>>,
    Option<TurnOut<'py>>,
);

/// One search environment: a scenario, its UUVs' driver and reward preset,
/// and the episode in progress. Episode k after `reset(seed=s)` is the
/// world of `hhma episode --planner rl --seed s+k`.
#[pyclass(module = "hhma._hhma", unsendable)]
pub struct SearchCore {
    sc: Scenario,
    files: PolicyFiles,
    preset: Preset,
    seed: u64,
    game: Option<SearchGame>,
}

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn turn_out<'py>(py: Python<'py>, t: &Turn) -> TurnOut<'py> {
    (
        t.role.name(),
        t.formation,
        PyArray1::from_slice(py, &t.obs),
        PyArray1::from_slice(py, &t.state),
    )
}

impl SearchCore {
    fn waiting(&self) -> Option<&Turn> {
        self.game.as_ref().and_then(SearchGame::turn)
    }
}

#[pymethods]
impl SearchCore {
    /// The scenario file `config` with the link preset `links` (a name in
    /// configs/links/ or a `.toml` path) and then each `set` key applied,
    /// as `hhma episode --config --links --set` do; the UUVs run the moving
    /// policy file `moving_policy` (None: the geometric controller). Errors
    /// are the one line the CLI prints.
    #[new]
    #[pyo3(signature = (config, links, set, moving_policy, preset, seed))]
    fn new(
        config: PathBuf,
        links: Option<&str>,
        set: Vec<(String, String)>,
        moving_policy: Option<PathBuf>,
        preset: &str,
        seed: u64,
    ) -> PyResult<Self> {
        let mut sc = Scenario::from_file(&config).map_err(value_error)?;
        if let Some(name) = links {
            sc.links = LinkConfig::preset(name).map_err(value_error)?;
        }
        for (key, value) in &set {
            sc = sc
                .with_value(key, parse_value(value), Path::new("set"))
                .map_err(value_error)?;
        }
        let preset = match preset {
            "default" => Preset::Default,
            "paper" => Preset::Paper,
            other => {
                return Err(PyValueError::new_err(format!(
                    "preset {other:?}: expected \"default\" or \"paper\""
                )))
            }
        };
        let files = PolicyFiles {
            moving: moving_policy,
            ..PolicyFiles::geometric()
        };
        if let Some(path) = &files.moving {
            Policy::load(path, Role::Moving, Backend::Auto).map_err(value_error)?;
        }
        Ok(SearchCore {
            sc,
            files,
            preset,
            seed,
            game: None,
        })
    }

    /// Starts episode `seed` (else the next seed) and returns its first
    /// decision.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<TurnOut<'py>> {
        self.seed = match (seed, &self.game) {
            (Some(s), _) => s,
            (None, Some(_)) => self.seed.wrapping_add(1),
            (None, None) => self.seed,
        };
        self.game = None;
        let rewards = SearchTrainConfig::preset(self.preset).rewards;
        let game = SearchGame::start(&self.sc, &self.files, &rewards, self.seed)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let game = self.game.insert(game);
        let turn = game.turn().ok_or_else(|| {
            PyRuntimeError::new_err("the episode ended before its first decision")
        })?;
        Ok(turn_out(py, turn))
    }

    /// Answers the waiting decision with `action` (float32, the role's
    /// action width; NaN or out-of-bounds values are replaced by the
    /// planner's safe default and counted, as on the vehicles).
    fn answer<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<AnswerOut<'py>> {
        let Some(turn) = self.waiting() else {
            return Err(PyRuntimeError::new_err(
                "no decision is waiting: call reset() first, or after the episode ended",
            ));
        };
        let width = turn.role.act_dim();
        if action.shape() != [width] {
            return Err(PyValueError::new_err(format!(
                "a {} action must have shape ({width},) (fields {}), got {:?}",
                turn.role,
                turn.role.action_layout(),
                action.shape()
            )));
        }
        let action = action.as_array().to_vec();
        let game = self
            .game
            .as_mut()
            .expect("a decision waits, so a game runs");
        let out = game
            .answer(action)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let end = match out.end {
            Some(r) => {
                let d = PyDict::new(py);
                d.set_item("success", r.success)?;
                d.set_item("time", r.time)?;
                d.set_item("ticks", r.ticks)?;
                d.set_item("found_by", r.found_by)?;
                d.set_item("digest", r.digest)?;
                d.set_item("fallbacks", r.policy_fallbacks)?;
                Some(d)
            }
            None => None,
        };
        let next = game.turn().map(|t| turn_out(py, t));
        Ok((out.rewards, end, next))
    }

    /// Formations in the scenario (each has its π^E and π^P decisions).
    #[getter]
    fn formations(&self) -> usize {
        self.sc.formations.len()
    }

    /// The episode seed in progress.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }
}
