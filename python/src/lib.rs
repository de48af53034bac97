//! `hhma._hhma`: the trainer's own environments for Python. Observations,
//! rewards, resets and the action guard are the Rust functions `hhma train`
//! and the vehicle computers run (`hhma_train::moving`, `hhma_train::search`),
//! never re-implemented in Python; `python/hhma/` wraps them as gymnasium and
//! PettingZoo environments.

mod moving;
mod search;

use hhma_agents::policy::Role;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A contract as Python receives it: observation width, action low and high
/// bounds, observation and action field names.
type ContractOut = (usize, Vec<f32>, Vec<f32>, String, String);

/// What a policy of `role` takes and gives, from the Rust contract.
#[pyfunction]
fn contract(role: &str) -> PyResult<ContractOut> {
    let r: Role = role.parse().map_err(PyValueError::new_err)?;
    Ok((
        r.obs_dim(),
        r.action_low().to_vec(),
        r.action_high().to_vec(),
        r.obs_layout().to_string(),
        r.action_layout().to_string(),
    ))
}

#[pymodule]
fn _hhma(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<moving::MovingVec>()?;
    m.add_class::<search::Setup>()?;
    m.add_class::<search::SearchCore>()?;
    m.add_class::<search::SearchVec>()?;
    m.add_function(wrap_pyfunction!(contract, m)?)?;
    m.add("CRITIC_DIM", hhma_train::search::CRITIC_DIM)?;
    Ok(())
}
