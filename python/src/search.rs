//! `SearchCore` and `SearchVec`: the search task one decision at a time
//! ([`hhma_train::search::SearchGame`]) for `hhma.SearchEnv`, and N of them
//! answered per call for `hhma.SearchVecEnv`.

use hhma_agents::mission::EpisodeResult;
use hhma_agents::policy::{Backend, Policy, PolicyFiles, Role};
use hhma_links::LinkConfig;
use hhma_sim::config::{parse_value, Scenario};
use hhma_train::moving::Preset;
use hhma_train::search::{SearchGame, SearchTrainConfig, Turn, CRITIC_DIM};
use numpy::PyUntypedArrayMethods;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::{Path, PathBuf};

/// A waiting decision as Python sees it: role name, formation, then the
/// observation and the critic state (rows of `A`).
type Decision<'py, A> = (&'static str, usize, Bound<'py, A>, Bound<'py, A>);

/// One game's waiting decision.
type TurnOut<'py> = Decision<'py, PyArray1<f32>>;

/// What answering returns: each formation's (r^E, r^P) if a tick completed,
/// the episode's outcome if it ended, else the next decision.
type AnswerOut<'py> = (
    Option<Vec<(f64, f64)>>,
    Option<Bound<'py, PyDict>>,
    Option<TurnOut<'py>>,
);

/// The decision every game of a [`SearchVec`] waits for, one row per game.
type BatchOut<'py> = Decision<'py, PyArray2<f32>>;

/// What a batched answer returns: the tick's rewards (games × formations ×
/// [r^E, r^P]) if one completed, (game, outcome) of each episode that ended
/// (that game has started its next one), then the next decision.
type BatchAnswerOut<'py> = (
    Option<Vec<Vec<(f64, f64)>>>,
    Vec<(usize, Bound<'py, PyDict>)>,
    BatchOut<'py>,
);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn runtime_error(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

/// What every episode of an environment shares: the scenario, the UUVs'
/// driver and the reward preset.
#[pyclass(module = "hhma._hhma", frozen)]
#[derive(Clone)]
pub struct Setup {
    sc: Scenario,
    files: PolicyFiles,
    preset: Preset,
}

#[pymethods]
impl Setup {
    /// The scenario file `config` with the link preset `links` (a name in
    /// configs/links/ or a `.toml` path) and then each `set` key applied,
    /// as `hhma episode --config --links --set` do; the UUVs run the moving
    /// policy file `moving_policy` (None: the geometric controller). Errors
    /// are the one line the CLI prints.
    #[new]
    fn load(
        config: PathBuf,
        links: Option<&str>,
        set: Vec<(String, String)>,
        moving_policy: Option<PathBuf>,
        preset: &str,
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
        Ok(Setup { sc, files, preset })
    }

    /// Formations in the scenario (each has its π^E and π^P decisions).
    #[getter]
    fn formations(&self) -> usize {
        self.sc.formations.len()
    }
}

impl Setup {
    /// Episode `seed`, waiting for its first decision.
    fn start(&self, seed: u64) -> PyResult<SearchGame> {
        let rewards = SearchTrainConfig::preset(self.preset).rewards;
        let game =
            SearchGame::start(&self.sc, &self.files, &rewards, seed).map_err(runtime_error)?;
        if game.turn().is_none() {
            return Err(runtime_error("the episode ended before its first decision"));
        }
        Ok(game)
    }
}

fn turn_out<'py>(py: Python<'py>, t: &Turn) -> TurnOut<'py> {
    (
        t.role.name(),
        t.formation,
        PyArray1::from_slice(py, &t.obs),
        PyArray1::from_slice(py, &t.state),
    )
}

fn end_out<'py>(py: Python<'py>, r: EpisodeResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("success", r.success)?;
    d.set_item("time", r.time)?;
    d.set_item("ticks", r.ticks)?;
    d.set_item("found_by", r.found_by)?;
    d.set_item("digest", r.digest)?;
    d.set_item("fallbacks", r.policy_fallbacks)?;
    Ok(d)
}

/// Whether `shape` is that of one action of `role` (or of `batch` of them);
/// if not, a ValueError naming the shape expected.
fn check_width(role: Role, shape: &[usize], batch: Option<usize>) -> PyResult<()> {
    let width = role.act_dim();
    let (fits, want) = match batch {
        None => (shape == [width], format!("({width},)")),
        Some(n) => (shape == [n, width], format!("({n}, {width})")),
    };
    if fits {
        return Ok(());
    }
    Err(PyValueError::new_err(format!(
        "a {role} action must have shape {want} (fields {}), got {shape:?}",
        role.action_layout(),
    )))
}

/// One search environment and its episode in progress. Episode k after
/// `reset(seed=s)` is the world of `hhma episode --planner rl --seed s+k`.
#[pyclass(module = "hhma._hhma", unsendable)]
pub struct SearchCore {
    setup: Setup,
    seed: u64,
    game: Option<SearchGame>,
}

#[pymethods]
impl SearchCore {
    /// Episodes of `setup`, the first `reset()` playing `seed`.
    #[new]
    fn new(setup: &Setup, seed: u64) -> Self {
        SearchCore {
            setup: setup.clone(),
            seed,
            game: None,
        }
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
        let game = self.game.insert(self.setup.start(self.seed)?);
        let turn = game.turn().expect("start returns a waiting game");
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
        let Some(game) = self.game.as_mut().filter(|g| g.turn().is_some()) else {
            return Err(PyRuntimeError::new_err(
                "no decision is waiting: call reset() first, or after the episode ended",
            ));
        };
        let role = game.turn().expect("filtered on a waiting turn").role;
        check_width(role, action.shape(), None)?;
        let out = game
            .answer(action.as_array().to_vec())
            .map_err(runtime_error)?;
        let end = out.end.map(|r| end_out(py, r)).transpose()?;
        let next = game.turn().map(|t| turn_out(py, t));
        Ok((out.rewards, end, next))
    }
}

/// `num_envs` search environments answered together. Every tick asks the
/// same decisions in the same order and an episode can only end between
/// ticks, so all games always wait for the same (role, formation): one
/// batch of observations per call. Game i's k-th episode after
/// `reset(seed=s)` is episode s + i + k·num_envs; a finished game starts its
/// next episode at once. The games' mission threads run while the others
/// are answered.
#[pyclass(module = "hhma._hhma", unsendable)]
pub struct SearchVec {
    setup: Setup,
    seed: u64,
    /// The seed of each game's episode in progress.
    seeds: Vec<u64>,
    games: Vec<SearchGame>,
}

impl SearchVec {
    /// The decision every game waits for, or an error if they disagree (a
    /// bug: the phase argument above says they cannot).
    fn batch<'py>(&self, py: Python<'py>) -> PyResult<BatchOut<'py>> {
        let turns: Vec<&Turn> = self
            .games
            .iter()
            .map(|g| {
                g.turn()
                    .ok_or_else(|| runtime_error("a game has no decision waiting"))
            })
            .collect::<PyResult<_>>()?;
        let (role, formation) = (turns[0].role, turns[0].formation);
        if let Some(t) = turns
            .iter()
            .find(|t| (t.role, t.formation) != (role, formation))
        {
            return Err(runtime_error(format!(
                "the games fell out of step: {role} of formation {formation} against {} of formation {}",
                t.role, t.formation
            )));
        }
        let n = turns.len();
        let obs: Vec<f32> = turns.iter().flat_map(|t| t.obs.iter().copied()).collect();
        let state: Vec<f32> = turns.iter().flat_map(|t| t.state.iter().copied()).collect();
        Ok((
            role.name(),
            formation,
            PyArray1::from_vec(py, obs).reshape([n, role.obs_dim()])?,
            PyArray1::from_vec(py, state).reshape([n, CRITIC_DIM])?,
        ))
    }
}

#[pymethods]
impl SearchVec {
    /// `num_envs` games of `setup`, the first `reset()` from `seed`.
    #[new]
    fn new(num_envs: usize, setup: &Setup, seed: u64) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        Ok(SearchVec {
            setup: setup.clone(),
            seed,
            seeds: vec![0; num_envs],
            games: Vec::new(),
        })
    }

    /// Starts every game (game i on episode seed + i; without `seed`, the
    /// seed given last) and returns their first decision.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<BatchOut<'py>> {
        if let Some(s) = seed {
            self.seed = s;
        }
        self.games.clear();
        let n = self.seeds.len() as u64;
        self.seeds = (0..n).map(|i| self.seed.wrapping_add(i)).collect();
        self.games = self
            .seeds
            .iter()
            .map(|&s| self.setup.start(s))
            .collect::<PyResult<_>>()?;
        self.batch(py)
    }

    /// Answers every game's waiting decision with its row of `actions`
    /// (float32, games × the role's action width).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<BatchAnswerOut<'py>> {
        let Some(role) = self
            .games
            .first()
            .and_then(SearchGame::turn)
            .map(|t| t.role)
        else {
            return Err(PyRuntimeError::new_err(
                "no decision is waiting: call reset() first",
            ));
        };
        let n = self.games.len();
        check_width(role, actions.shape(), Some(n))?;
        let actions = actions.as_array();
        for (game, row) in self.games.iter_mut().zip(actions.rows()) {
            game.send(row.to_vec()).map_err(runtime_error)?;
        }
        let mut rewards = Vec::with_capacity(n);
        let mut ended = Vec::new();
        for i in 0..n {
            let out = self.games[i].receive().map_err(runtime_error)?;
            rewards.extend(out.rewards);
            if let Some(r) = out.end {
                ended.push((i, end_out(py, r)?));
                self.seeds[i] = self.seeds[i].wrapping_add(n as u64);
                self.games[i] = self.setup.start(self.seeds[i])?;
            }
        }
        let rewards = match rewards.len() {
            0 => None,
            k if k == n => Some(rewards),
            k => {
                return Err(runtime_error(format!(
                    "the games fell out of step: {k} of {n} completed a tick"
                )))
            }
        };
        Ok((rewards, ended, self.batch(py)?))
    }

    /// The episode seed each game is playing.
    #[getter]
    fn seeds(&self) -> Vec<u64> {
        self.seeds.clone()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.seeds.len()
    }
}
