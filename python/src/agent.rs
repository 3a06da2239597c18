//! `maces._maces.Agent`: a saved agent loaded from its file, asked for actions and values.
//!
//! Invariant: an observation is checked against the agent's observation space before it
//! reaches the learner, so no input from Python can panic.

use super::{space_dict, value_err};
use maces::env::{Action, Space};
use maces::experiment::agent_file::AgentFile;
use maces::experiment::evaluate::LoadedAgent;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A trained agent read from a `.safetensors` file `maces run --save` wrote.
#[pyclass(unsendable, module = "maces._maces")]
pub(crate) struct Agent {
    inner: LoadedAgent,
    file: AgentFile,
}

/// Reads a saved agent (ValueError naming the file when it cannot be used).
#[pyfunction]
pub(crate) fn load_agent(path: std::path::PathBuf) -> PyResult<Agent> {
    let file = AgentFile::read(&path).map_err(value_err)?;
    let inner = LoadedAgent::new(&file, &path, None).map_err(value_err)?;
    Ok(Agent { inner, file })
}

impl Agent {
    /// `obs` checked against the observation space: its length, and for a discrete space
    /// a state index in range.
    fn checked(&self, obs: &[f32]) -> PyResult<()> {
        let space = &self.inner.observation;
        match space {
            Space::Discrete(n) => match obs {
                [s] if s.fract() == 0.0 && *s >= 0.0 && (*s as usize) < *n => Ok(()),
                _ => Err(value_err(format!(
                    "observation {obs:?} is not a state of Discrete({n})"
                ))),
            },
            Space::Box { shape, .. } => {
                let want: usize = shape.iter().product();
                if obs.len() != want {
                    return Err(value_err(format!(
                        "an observation of {} values does not fit the agent's Box{shape:?} ({want} values)",
                        obs.len()
                    )));
                }
                if obs.iter().any(|x| !x.is_finite()) {
                    return Err(value_err("the observation holds NaN or infinite values"));
                }
                Ok(())
            }
        }
    }
}

fn action_object(py: Python<'_>, a: Action<'_>) -> PyResult<Py<PyAny>> {
    Ok(match a {
        Action::Discrete(k) => k.into_pyobject(py)?.into_any().unbind(),
        Action::Continuous(x) => x.to_vec().into_pyobject(py)?.into_any().unbind(),
    })
}

#[pymethods]
impl Agent {
    /// The trained policy's action for one flat observation: an int or a list of floats.
    fn greedy(&mut self, py: Python<'_>, obs: Vec<f32>) -> PyResult<Py<PyAny>> {
        self.checked(&obs)?;
        action_object(py, self.inner.learner.greedy(&obs))
    }
    /// The learner's own exploring action (its ε or its policy's sample).
    fn explore(&mut self, py: Python<'_>, obs: Vec<f32>) -> PyResult<Py<PyAny>> {
        self.checked(&obs)?;
        action_object(py, self.inner.learner.act(&obs))
    }
    /// The learner's value of each action (Q-values), or None where it keeps none.
    fn action_values(&mut self, obs: Vec<f32>) -> PyResult<Option<Vec<f64>>> {
        self.checked(&obs)?;
        Ok(self.inner.learner.action_values(&obs))
    }
    /// The observation space as a dict.
    #[getter]
    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.inner.observation)
    }
    /// The action space as a dict.
    #[getter]
    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.inner.actions)
    }
    /// What the file says about the agent.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.file.meta;
        let d = PyDict::new(py);
        d.set_item("env", m.variant.env.id.name())?;
        d.set_item("family", m.variant.agent.settings().family())?;
        d.set_item("experiment", &m.experiment)?;
        d.set_item("variant", &m.variant.name)?;
        d.set_item("trial", m.trial)?;
        d.set_item("agent", m.agent)?;
        d.set_item("tag", &m.tag)?;
        d.set_item("episodes", m.episodes)?;
        d.set_item("steps", m.steps)?;
        d.set_item("updates", m.updates)?;
        d.set_item("window_mean", m.window_mean)?;
        d.set_item("goal_bound", m.variant.goal.bound)?;
        d.set_item("maces_version", &m.maces_version)?;
        Ok(d)
    }
}
