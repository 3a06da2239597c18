//! Markov games across the language line: a PettingZoo parallel environment played by a
//! maces trial (`env.id = "pettingzoo:<module>"`), and maces's native games driven from
//! Python (`maces.parallel_env`, a PettingZoo `ParallelEnv`).
//!
//! Invariant: a Python error inside a game's step never panics: it is kept in the run's
//! error slot, the episode ends, and `maces.run` raises it once the run stops.

use super::{space_dict, space_from, value_err};
use maces::env::game::{Game, GameId};
use maces::env::{Action, Space, Step};
use maces::experiment::{GameFactory, RunError};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::{Arc, Mutex};

/// Where the first Python error of a run is kept.
pub(crate) type ErrorSlot = Arc<Mutex<Option<String>>>;

/// A PettingZoo parallel environment as a maces [`Game`].
struct PyGame {
    env: Py<PyAny>,
    names: Vec<String>,
    spaces: Vec<(Space, Space)>,
    obs: Vec<Vec<f32>>,
    rewards: Vec<f64>,
    ended: Vec<(bool, bool)>,
    error: ErrorSlot,
}

impl PyGame {
    fn fail(&mut self, e: PyErr) {
        let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert_with(|| e.to_string());
        // The episode ends for everyone; the run stops with the error after it.
        self.ended.iter_mut().for_each(|e| *e = (true, false));
    }

    /// Reads each agent's observation from `obs` (a dict by agent name); an agent missing
    /// from it keeps its last one.
    fn read_obs(&mut self, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        let np = obs.py().import("numpy")?;
        for (i, name) in self.names.iter().enumerate() {
            let Ok(o) = obs.get_item(name) else {
                continue;
            };
            let space = &self.spaces[i].0;
            let v: Vec<f32> = match space {
                Space::Discrete(_) => vec![o.extract::<i64>()? as f32],
                Space::Box { .. } => np
                    .call_method1("asarray", (o, "float32"))?
                    .call_method0("ravel")?
                    .call_method0("tolist")?
                    .extract()?,
            };
            if v.len() != space.flat_dim() {
                return Err(value_err(format!(
                    "agent {name} was given {} values for a space of {}",
                    v.len(),
                    space.flat_dim()
                )));
            }
            self.obs[i] = v;
        }
        Ok(())
    }
}

impl Game for PyGame {
    fn agents(&self) -> usize {
        self.names.len()
    }
    fn observation_space(&self, agent: usize) -> Space {
        self.spaces[agent].0.clone()
    }
    fn action_space(&self, agent: usize) -> Space {
        self.spaces[agent].1.clone()
    }
    fn reset(&mut self, seed: Option<u64>) {
        let r = Python::attach(|py| -> PyResult<()> {
            let kw = PyDict::new(py);
            kw.set_item("seed", seed)?;
            let out = self.env.bind(py).call_method("reset", (), Some(&kw))?;
            self.read_obs(&out.get_item(0)?)
        });
        self.rewards.iter_mut().for_each(|r| *r = 0.0);
        self.ended.iter_mut().for_each(|e| *e = (false, false));
        if let Err(e) = r {
            self.fail(e);
        }
    }
    fn step(&mut self, actions: &[Action<'_>]) {
        let r = Python::attach(|py| -> PyResult<()> {
            let acts = PyDict::new(py);
            for (name, a) in self.names.iter().zip(actions) {
                match a {
                    Action::Discrete(i) => acts.set_item(name, *i)?,
                    Action::Continuous(v) => acts.set_item(name, PyArray1::from_slice(py, v))?,
                }
            }
            let out = self.env.bind(py).call_method1("step", (acts,))?;
            self.read_obs(&out.get_item(0)?)?;
            let (rewards, terms, truncs) = (out.get_item(1)?, out.get_item(2)?, out.get_item(3)?);
            for (i, name) in self.names.iter().enumerate() {
                self.rewards[i] = match rewards.get_item(name) {
                    Ok(r) => r.extract()?,
                    Err(_) => 0.0,
                };
                // An agent the env no longer lists has ended.
                let flag =
                    |d: &Bound<'_, PyAny>| d.get_item(name).map_or(Ok(true), |f| f.is_truthy());
                self.ended[i] = (flag(&terms)?, flag(&truncs)? && !flag(&terms)?);
            }
            Ok(())
        });
        if let Err(e) = r {
            self.fail(e);
        }
    }
    fn last(&self, agent: usize) -> Step<'_> {
        Step {
            obs: &self.obs[agent],
            reward: self.rewards[agent],
            terminated: self.ended[agent].0,
            truncated: self.ended[agent].1,
        }
    }
}

/// The games of `maces.run`: maces's own, and PettingZoo's through `make` (the package's
/// `_pettingzoo_make(module)`: the env, its agent names and their spaces as dicts).
pub(crate) fn games(make: Py<PyAny>, error: ErrorSlot) -> GameFactory {
    let builtin = maces::experiment::builtin_games();
    Arc::new(move |v, seed| {
        let Some(GameId::PettingZoo(module)) = &v.env.game else {
            return builtin(v, seed);
        };
        let unfit = |e: PyErr| RunError::Unfit {
            variant: v.name.clone(),
            message: format!("PettingZoo game {module:?}: {e}"),
        };
        Python::attach(|py| -> PyResult<Box<dyn Game>> {
            let made = make.bind(py).call1((module.as_str(),))?;
            let names: Vec<String> = made.get_item(1)?.extract()?;
            let (obs, acts) = (made.get_item(2)?, made.get_item(3)?);
            let spaces = (0..names.len())
                .map(|i| {
                    Ok((
                        space_from(&obs.get_item(i)?)?,
                        space_from(&acts.get_item(i)?)?,
                    ))
                })
                .collect::<PyResult<Vec<_>>>()?;
            let n = names.len();
            Ok(Box::new(PyGame {
                env: made.get_item(0)?.unbind(),
                obs: spaces.iter().map(|s| vec![0.0; s.0.flat_dim()]).collect(),
                names,
                spaces,
                rewards: vec![0.0; n],
                ended: vec![(false, false); n],
                error: error.clone(),
            }))
        })
        .map_err(unfit)
    })
}

/// One of maces's Markov games driven from Python (`maces.parallel_env` wraps it).
/// (Send: a trial running it through the PettingZoo bridge may drop it on any thread.)
#[pyclass(module = "maces._maces")]
pub(crate) struct RawGame {
    game: Box<dyn Game>,
}

#[pymethods]
impl RawGame {
    #[new]
    fn new(id: &str, seed: u64) -> PyResult<Self> {
        let game = GameId::parse(id)
            .map_err(value_err)?
            .make(None, seed)
            .ok_or_else(|| value_err(format!("{id} is not one of maces's own games")))?;
        Ok(RawGame { game })
    }
    /// How many agents play.
    fn agents(&self) -> usize {
        self.game.agents()
    }
    /// Agent `i`'s observation space as a dict.
    fn observation_space<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.game.observation_space(self.agent(i)?))
    }
    /// Agent `i`'s action space as a dict.
    fn action_space<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.game.action_space(self.agent(i)?))
    }
    /// Starts an episode; returns every agent's observation (float32 arrays).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyList>> {
        self.game.reset(seed);
        self.observations(py)
    }
    /// One step with one discrete action per agent: (observations, rewards, terminated,
    /// truncated), each a list in agent order.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<i64>,
    ) -> PyResult<(Bound<'py, PyList>, Vec<f64>, Vec<bool>, Vec<bool>)> {
        let n = self.game.agents();
        if actions.len() != n {
            return Err(value_err(format!(
                "{} actions for {n} agents",
                actions.len()
            )));
        }
        let mut acts = Vec::with_capacity(n);
        for (i, &a) in actions.iter().enumerate() {
            let k = self.game.action_space(i).n().unwrap_or(0);
            if a < 0 || a as usize >= k {
                return Err(value_err(format!("agent {i}: action {a} is not in 0..{k}")));
            }
            acts.push(Action::Discrete(a as usize));
        }
        self.game.step(&acts);
        let last: Vec<Step<'_>> = (0..n).map(|i| self.game.last(i)).collect();
        let rewards = last.iter().map(|s| s.reward).collect();
        let term = last.iter().map(|s| s.terminated).collect();
        let trunc = last.iter().map(|s| s.truncated).collect();
        Ok((self.observations(py)?, rewards, term, trunc))
    }
}

impl RawGame {
    fn agent(&self, i: usize) -> PyResult<usize> {
        match i < self.game.agents() {
            true => Ok(i),
            false => Err(value_err(format!("no agent {i} of {}", self.game.agents()))),
        }
    }
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let obs: Vec<Bound<'py, PyArray1<f32>>> = (0..self.game.agents())
            .map(|i| PyArray1::from_slice(py, self.game.last(i).obs))
            .collect();
        PyList::new(py, obs)
    }
}
