//! `MovingVec`: the trainer's moving environments (`hhma_train::moving`),
//! stepped together for `hhma.MovingEnv` and `hhma.MovingVecEnv`.

use hhma_agents::policy::Role;
use hhma_train::moving::{MovingEnv, MovingTrainConfig, Preset};
use hhma_train::ppo::Env;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

const OBS: usize = Role::Moving.obs_dim();
const ACT: usize = Role::Moving.act_dim();

/// `num_envs` moving environments stepped together: env i of seed s is
/// `hhma train moving --seed s`'s training environment i, episode for episode.
/// A finished environment resets at once (its last observation is returned
/// apart), so every step returns one live observation per environment.
#[pyclass(module = "hhma._hhma")]
pub struct MovingVec {
    cfg: MovingTrainConfig,
    envs: Vec<MovingEnv>,
}

/// What one batched step returns, in the order `step` hands it to Python.
type StepOut<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    usize,
    Vec<(usize, Bound<'py, PyArray1<f32>>)>,
);

impl MovingVec {
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut obs = vec![0f32; self.envs.len() * OBS];
        for (env, out) in self.envs.iter().zip(obs.chunks_mut(OBS)) {
            env.observe(out);
        }
        PyArray1::from_vec(py, obs).reshape([self.envs.len(), OBS])
    }
}

#[pymethods]
impl MovingVec {
    #[new]
    #[pyo3(signature = (num_envs, seed = 0))]
    fn new(num_envs: usize, seed: u64) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let mut cfg = MovingTrainConfig::preset(Preset::Default);
        cfg.seed = seed;
        let envs = (0..num_envs).map(|e| cfg.train_env(e)).collect();
        Ok(MovingVec { cfg, envs })
    }

    /// With a `seed`: restarts every environment from that seed's streams, at
    /// their first episode. Without: every environment starts its next episode
    /// from its own stream. Returns the observations, shape (num_envs, 9).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        match seed {
            Some(s) => {
                self.cfg.seed = s;
                self.envs = (0..self.envs.len())
                    .map(|e| self.cfg.train_env(e))
                    .collect();
            }
            None => self.envs.iter_mut().for_each(Env::reset),
        }
        self.observations(py)
    }

    /// The current observations, shape (num_envs, 9).
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.observations(py)
    }

    /// One step of every environment with `actions` (float32, shape
    /// (num_envs, 5), physical units). Returns observations, rewards,
    /// terminated, truncated, reached, which actions the contract refused
    /// (the brake replaced them) and how many, and (index, final observation)
    /// of each environment that just finished and started its next episode.
    /// (Counts come back as numbers so Python need not scan the arrays.)
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<StepOut<'py>> {
        let n = self.envs.len();
        if actions.shape() != [n, ACT] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, {ACT}), got {:?}",
                actions.shape()
            )));
        }
        let owned;
        let actions: &[f32] = match actions.as_slice() {
            Ok(a) => a,
            Err(_) => {
                owned = actions.as_array().iter().copied().collect::<Vec<f32>>();
                &owned
            }
        };
        let (mut reward, mut term, mut trunc, mut reached, mut refused) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let mut finals = Vec::new();
        let mut n_refused = 0;
        for (i, (env, a)) in self.envs.iter_mut().zip(actions.chunks(ACT)).enumerate() {
            let (t, fell_back) = env.step_checked(a);
            if t.terminal || t.truncated {
                let mut last = vec![0f32; OBS];
                env.observe(&mut last);
                finals.push((i, PyArray1::from_vec(py, last)));
                env.reset();
            }
            reward.push(t.reward);
            term.push(t.terminal);
            trunc.push(t.truncated);
            reached.push(t.success);
            refused.push(fell_back);
            n_refused += usize::from(fell_back);
        }
        Ok((
            self.observations(py)?,
            PyArray1::from_vec(py, reward),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
            PyArray1::from_vec(py, reached),
            PyArray1::from_vec(py, refused),
            n_refused,
            finals,
        ))
    }

    /// Steps every environment `steps` times with uniform random actions
    /// inside the bounds, in Rust, no Python in the loop; returns the env
    /// steps per second (the benchmark's reference rate).
    fn rust_rollout_rate(&mut self, steps: usize) -> f64 {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.cfg.seed);
        let (low, high) = (Role::Moving.action_low(), Role::Moving.action_high());
        let mut a = [0f32; ACT];
        let mut obs = [0f32; OBS];
        let start = std::time::Instant::now();
        for _ in 0..steps {
            for env in &mut self.envs {
                for k in 0..ACT {
                    a[k] = rng.random_range(low[k]..=high[k]);
                }
                let t = env.step(&a);
                if t.terminal || t.truncated {
                    env.reset();
                }
                env.observe(&mut obs);
            }
        }
        (steps * self.envs.len()) as f64 / start.elapsed().as_secs_f64()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
}
