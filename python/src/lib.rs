//! `maces._maces`: the native half of the Python package — environments (single and
//! vectorised, stepped with the GIL released), experiments, the K-S test and reports.
//!
//! Invariant: every error crosses into Python as an exception with maces's message; no
//! input from Python can panic (actions are range-checked before they reach an env).

mod agent;
mod game;

use maces::env::{Action, Env, EnvId, Space, StateEnv, Step, Unwrapped};
use maces::experiment::{Event, Experiment, Observer, ObserverError, RunOptions, Runner};
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::atomic::{AtomicUsize, Ordering};

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

use maces::experiment::error_chain as chain;

fn parse_id(id: &str) -> PyResult<EnvId> {
    maces::env::registry::find(id)
        .filter(|i| *i != EnvId::Custom)
        .ok_or_else(|| {
            value_err(format!(
                "unknown environment {id:?}: one of {}",
                maces::env::registry::names()
            ))
        })
}

/// An environment as built for Python (`EnvId::unwrapped`): classic control exposes its
/// state (its resets follow Gymnasium's seeding), Find the Goal its frames; no time limit
/// (Gymnasium's `TimeLimit` wraps it, or the vector env counts steps).
fn build(id: EnvId, seed: u64) -> PyResult<Unwrapped> {
    id.unwrapped(seed)
        .ok_or_else(|| value_err(format!("{id} cannot be built")))?
        .map_err(value_err)
}

/// One environment as Python sees it.
struct Seeded {
    inner: Unwrapped,
}

impl Seeded {
    fn new(id: EnvId, seed: u64) -> PyResult<Self> {
        Ok(Seeded {
            inner: build(id, seed)?,
        })
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.inner.env_mut().reset(seed)
    }
}

/// A space as a dict: `{"kind": "discrete", "n": n}` or `{"kind": "box", "low", "high", "shape"}`.
fn space_dict<'py>(py: Python<'py>, s: &Space) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match s {
        Space::Discrete(n) => {
            d.set_item("kind", "discrete")?;
            d.set_item("n", *n)?;
        }
        Space::Box { low, high, shape } => {
            d.set_item("kind", "box")?;
            d.set_item("low", low.clone())?;
            d.set_item("high", high.clone())?;
            d.set_item("shape", shape.clone())?;
        }
    }
    Ok(d)
}

/// The action `a` checked against `space` into `buf` (continuous) or an index.
fn read_action(space: &Space, a: &Bound<'_, PyAny>, buf: &mut Vec<f32>) -> PyResult<Option<usize>> {
    match space {
        Space::Discrete(n) => {
            let i: i64 = a
                .extract()
                .or_else(|_| a.call_method0("item").and_then(|x| x.extract()))
                .map_err(|_| value_err(format!("action {a} is not an integer")))?;
            if i < 0 || i as u64 >= *n as u64 {
                return Err(value_err(format!("action {i} is outside Discrete({n})")));
            }
            Ok(Some(i as usize))
        }
        Space::Box { low, .. } => {
            let v: Vec<f32> = a
                .extract()
                .or_else(|_| a.call_method0("tolist").and_then(|x| x.extract()))
                .or_else(|_| a.extract::<f32>().map(|x| vec![x]))
                .map_err(|_| value_err(format!("action {a} is not a vector of floats")))?;
            // As Gymnasium's envs: out-of-range values, ±inf included, are clipped to the
            // bounds by the env; NaN, which Gymnasium lets into the state, is refused.
            if v.len() != low.len() || v.iter().any(|x| x.is_nan()) {
                return Err(value_err(format!(
                    "action {v:?} must have {} values, none NaN (values out of range, ±inf \
                     included, are clipped to the bounds as Gymnasium does)",
                    low.len()
                )));
            }
            *buf = v;
            Ok(None)
        }
    }
}

/// A maces environment driven from Python (no time limit of its own).
#[pyclass(unsendable, module = "maces._maces")]
struct RawEnv {
    env: Seeded,
    actions: Space,
    buf: Vec<f32>,
}

#[pymethods]
impl RawEnv {
    #[new]
    fn new(id: &str, seed: u64) -> PyResult<Self> {
        let env = Seeded::new(parse_id(id)?, seed)?;
        let actions = env.inner.env().action_space();
        Ok(RawEnv {
            env,
            actions,
            buf: Vec::new(),
        })
    }
    /// The observation space as a dict.
    fn observation_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.env.inner.env().observation_space())
    }
    /// The action space as a dict.
    fn action_space<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        space_dict(py, &self.actions)
    }
    /// Starts an episode; returns the observation (float32).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.env.reset(seed))
    }
    /// One step: (observation, reward, terminated, truncated).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        let a = match read_action(&self.actions, action, &mut self.buf)? {
            Some(i) => Action::Discrete(i),
            None => Action::Continuous(&self.buf),
        };
        let s = self.env.inner.env_mut().step(a);
        Ok((
            PyArray1::from_slice(py, s.obs),
            s.reward,
            s.terminated,
            s.truncated,
        ))
    }
    /// Gymnasium's `info` dict after the last reset or step: toy text's `prob` and Taxi's
    /// `action_mask` (int8), empty for the other environments.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let info = self.env.inner.env().info();
        let d = PyDict::new(py);
        if let Some(p) = info.prob {
            d.set_item("prob", p)?;
        }
        if let Some(mask) = info.action_mask {
            let mask: Vec<i8> = mask.into_iter().map(|m| m as i8).collect();
            d.set_item("action_mask", PyArray1::from_vec(py, mask))?;
        }
        Ok(d)
    }
    /// The internal f64 state of a classic-control env (`env.unwrapped.state`).
    fn state(&self) -> PyResult<Vec<f64>> {
        match &self.env.inner {
            Unwrapped::State(e) => Ok(e.state().to_vec()),
            _ => Err(value_err("this environment has no classic-control state")),
        }
    }
    /// Sets the internal state of a classic-control env.
    fn set_state(&mut self, state: Vec<f64>) -> PyResult<()> {
        match &mut self.env.inner {
            Unwrapped::State(e) if e.state().len() == state.len() => {
                e.set_state(&state);
                Ok(())
            }
            _ => Err(value_err("a state of the environment's length is needed")),
        }
    }
    /// The current picture as an (h, w, 3) uint8 RGB array: Find the Goal's (84, 84) view,
    /// the classic-control envs as Gymnasium draws them, toy-text worlds as grids.
    fn render_rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let Unwrapped::Frames(room) = &self.env.inner else {
            let img = self
                .env
                .inner
                .env()
                .picture()
                .ok_or_else(|| value_err("this environment has no picture"))?;
            let rgb: Vec<u8> = img.px.iter().flatten().copied().collect();
            return numpy::ndarray::Array3::from_shape_vec((img.h, img.w, 3), rgb)
                .map(|a| PyArray3::from_owned_array(py, a))
                .map_err(value_err);
        };
        let (frame, side) = (room.frame(), room.side());
        let rgb: Vec<u8> = frame
            .iter()
            .flat_map(|v| [(v.clamp(0.0, 1.0) * 255.0).round() as u8; 3])
            .collect();
        numpy::ndarray::Array3::from_shape_vec((side, side, 3), rgb)
            .map(|a| PyArray3::from_owned_array(py, a))
            .map_err(value_err)
    }
}

/// This process's resident memory (`VmRSS` of `/proc/self/status`; 0 where unknown).
fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("VmRSS:"))?
                .split_whitespace()
                .nth(1)?
                .parse::<u64>()
                .ok()
        })
        .map_or(0, |kib| kib * 1024)
}

/// Most environments one vector env holds.
const MAX_VEC_ENVS: usize = 1 << 20;

/// N environments of one id stepped in one call with the GIL released; Gymnasium's
/// next-step autoreset (the step after an episode's end resets that env).
#[pyclass(unsendable, module = "maces._maces")]
struct VecEnv {
    envs: Vec<Seeded>,
    elapsed: Vec<usize>,
    needs_reset: Vec<bool>,
    max_steps: Option<usize>,
    actions: Space,
    dim: usize,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (id, num_envs, seed, max_episode_steps=None))]
    fn new(
        id: &str,
        num_envs: usize,
        seed: u64,
        max_episode_steps: Option<usize>,
    ) -> PyResult<Self> {
        let id = parse_id(id)?;
        if num_envs == 0 || num_envs > MAX_VEC_ENVS {
            return Err(value_err(format!(
                "num_envs = {num_envs} is not allowed: 1 to {MAX_VEC_ENVS}"
            )));
        }
        // A few envs built and measured (resident memory), then the memory the rest would
        // take checked against the bound before building them.
        let sample = num_envs.min(64);
        let before = resident_bytes();
        let mut envs = (0..sample as u64)
            .map(|i| Seeded::new(id, seed.wrapping_add(i)))
            .collect::<PyResult<Vec<_>>>()?;
        let grown = resident_bytes().saturating_sub(before) / sample as u64;
        let dim = envs[0].inner.env().observation_space().flat_dim();
        let per_env = grown.max(1024 + 64 * dim as u64);
        let need = per_env.saturating_mul((num_envs - sample) as u64);
        if let Some((bound, source)) = maces::experiment::memory::memory_bound()
            && need > bound
        {
            return Err(value_err(format!(
                "num_envs = {num_envs} needs about {:.1} GB ({per_env} bytes each), more than \
                 the {:.1} GB of {source}",
                need as f64 / 1e9,
                bound as f64 / 1e9
            )));
        }
        for i in sample as u64..num_envs as u64 {
            envs.push(Seeded::new(id, seed.wrapping_add(i))?);
        }
        let actions = envs[0].inner.env().action_space();
        Ok(VecEnv {
            elapsed: vec![0; num_envs],
            needs_reset: vec![false; num_envs],
            envs,
            max_steps: max_episode_steps,
            actions,
            dim,
        })
    }
    /// Resets every env (env i with `seed + i` when a seed is given); returns (N, dim) obs.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (n, d) = (self.envs.len(), self.dim);
        let mut out = vec![0.0f32; n * d];
        for (i, e) in self.envs.iter_mut().enumerate() {
            out[i * d..(i + 1) * d]
                .copy_from_slice(e.reset(seed.map(|s| s.wrapping_add(i as u64))));
        }
        self.elapsed.fill(0);
        self.needs_reset.fill(false);
        numpy::ndarray::Array2::from_shape_vec((n, d), out)
            .map(|a| PyArray2::from_owned_array(py, a))
            .map_err(value_err)
    }
    /// Steps every env: (obs (N, dim), rewards, terminated, truncated).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let n = self.envs.len();
        let acts = VecActions::read(&self.actions, actions, n)?;
        let d = self.dim;
        let (mut obs, mut rew, mut term, mut trunc) = (
            vec![0.0f32; n * d],
            vec![0.0f64; n],
            vec![false; n],
            vec![false; n],
        );
        let max = self.max_steps;
        let (envs, elapsed, needs) = (&mut self.envs, &mut self.elapsed, &mut self.needs_reset);
        py.detach(|| {
            for i in 0..n {
                let e = &mut envs[i];
                let o = if needs[i] {
                    needs[i] = false;
                    elapsed[i] = 0;
                    e.reset(None)
                } else {
                    let s = e.inner.env_mut().step(acts.get(i));
                    elapsed[i] += 1;
                    rew[i] = s.reward;
                    term[i] = s.terminated;
                    trunc[i] = s.truncated || max.is_some_and(|m| elapsed[i] >= m);
                    needs[i] = term[i] || trunc[i];
                    s.obs
                };
                obs[i * d..(i + 1) * d].copy_from_slice(o);
            }
        });
        let obs = numpy::ndarray::Array2::from_shape_vec((n, d), obs).map_err(value_err)?;
        Ok((
            PyArray2::from_owned_array(py, obs),
            PyArray1::from_vec(py, rew),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
        ))
    }
    /// Number of environments.
    fn __len__(&self) -> usize {
        self.envs.len()
    }
}

/// The actions of a vector step, read and checked under the GIL.
enum VecActions {
    Discrete(Vec<usize>),
    Continuous(Vec<f32>, usize),
}

impl VecActions {
    fn read(space: &Space, a: &Bound<'_, PyAny>, n: usize) -> PyResult<Self> {
        match space {
            Space::Discrete(k) => {
                let v: Vec<i64> = match a.extract::<PyReadonlyArray1<i64>>() {
                    Ok(arr) => arr.as_slice().map_err(value_err)?.to_vec(),
                    Err(_) => a
                        .extract()
                        .map_err(|_| value_err("actions must be N integers"))?,
                };
                if v.len() != n || v.iter().any(|x| *x < 0 || *x as u64 >= *k as u64) {
                    return Err(value_err(format!("actions must be {n} integers in 0..{k}")));
                }
                Ok(VecActions::Discrete(
                    v.into_iter().map(|x| x as usize).collect(),
                ))
            }
            Space::Box { low, .. } => {
                let d = low.len();
                let v: Vec<f32> = match a.extract::<PyReadonlyArray2<f32>>() {
                    Ok(arr) => arr.as_array().iter().copied().collect(),
                    Err(_) => a
                        .call_method1("astype", ("float32",))
                        .and_then(|x| x.call_method0("ravel"))
                        .and_then(|x| x.call_method0("tolist"))
                        .and_then(|x| x.extract())
                        .map_err(|_| value_err("actions must be an (N, dim) float array"))?,
                };
                if v.len() != n * d || v.iter().any(|x| x.is_nan()) {
                    return Err(value_err(format!("actions must be {n}×{d} finite floats")));
                }
                Ok(VecActions::Continuous(v, d))
            }
        }
    }
    fn get(&self, i: usize) -> Action<'_> {
        match self {
            VecActions::Discrete(v) => Action::Discrete(v[i]),
            VecActions::Continuous(v, d) => Action::Continuous(&v[i * d..(i + 1) * d]),
        }
    }
}

/// A Gymnasium environment living in Python, stepped from maces's trial loop (the GIL is
/// taken for every call). A Python exception ends the episode and is kept in `error`, so
/// that `run` raises it when the run is over.
struct PyGymEnv {
    env: Py<PyAny>,
    obs_space: Space,
    act_space: Space,
    obs: Vec<f32>,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
}

/// A space dict (as `maces._space_dict` makes them) as a maces space.
fn space_from(d: &Bound<'_, PyAny>) -> PyResult<Space> {
    let kind: String = d.get_item("kind")?.extract()?;
    Ok(match kind.as_str() {
        "discrete" => Space::Discrete(d.get_item("n")?.extract()?),
        _ => Space::Box {
            low: d.get_item("low")?.extract()?,
            high: d.get_item("high")?.extract()?,
            shape: d.get_item("shape")?.extract()?,
        },
    })
}

impl PyGymEnv {
    fn fail(&mut self, e: PyErr) {
        let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert_with(|| e.to_string());
    }
    /// Reads an observation (an int for Discrete spaces, an array otherwise) into `obs`.
    fn read_obs(&mut self, o: &Bound<'_, PyAny>) -> PyResult<()> {
        self.obs = match self.obs_space {
            Space::Discrete(_) => vec![o.extract::<i64>()? as f32],
            _ => o
                .py()
                .import("numpy")?
                .call_method1("asarray", (o, "float32"))?
                .call_method0("ravel")?
                .call_method0("tolist")?
                .extract()?,
        };
        if self.obs.len() != self.obs_space.flat_dim() {
            return Err(value_err(format!(
                "the environment returned {} values for a space of {}",
                self.obs.len(),
                self.obs_space.flat_dim()
            )));
        }
        Ok(())
    }
}

impl Env for PyGymEnv {
    fn observation_space(&self) -> Space {
        self.obs_space.clone()
    }
    fn action_space(&self) -> Space {
        self.act_space.clone()
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        let r = Python::attach(|py| -> PyResult<()> {
            let kw = PyDict::new(py);
            kw.set_item("seed", seed)?;
            let out = self.env.bind(py).call_method("reset", (), Some(&kw))?;
            let obs = out.get_item(0)?;
            self.read_obs(&obs)
        });
        if let Err(e) = r {
            self.fail(e);
            self.obs = vec![0.0; self.obs_space.flat_dim()];
        }
        &self.obs
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let r = Python::attach(|py| -> PyResult<(f64, bool, bool)> {
            let a = match action {
                Action::Discrete(i) => i.into_pyobject(py)?.into_any(),
                Action::Continuous(v) => PyArray1::from_slice(py, v).into_any(),
            };
            let out = self.env.bind(py).call_method1("step", (a,))?;
            self.read_obs(&out.get_item(0)?)?;
            Ok((
                out.get_item(1)?.extract()?,
                out.get_item(2)?.extract()?,
                out.get_item(3)?.extract()?,
            ))
        });
        let (reward, terminated, truncated) = match r {
            Ok(x) => x,
            Err(e) => {
                self.fail(e);
                (0.0, true, false)
            }
        };
        Step {
            obs: &self.obs,
            reward,
            terminated,
            truncated,
        }
    }
    fn obs(&self) -> &[f32] {
        &self.obs
    }
}

/// Prints "trial k/N done" lines on stderr as trials finish.
struct Progress {
    done: AtomicUsize,
    total: AtomicUsize,
    quiet: bool,
}

impl Observer for Progress {
    fn on_event(&self, event: &Event<'_>) -> Result<(), ObserverError> {
        match event {
            Event::Started { total, done } => {
                self.total.store(*total, Ordering::Relaxed);
                self.done.store(*done, Ordering::Relaxed);
            }
            Event::TrialDone { variant, trial, .. } if !self.quiet => {
                let d = self.done.fetch_add(1, Ordering::Relaxed) + 1;
                let t = self.total.load(Ordering::Relaxed);
                eprintln!(
                    "maces: {}/{} trials ({} trial {})",
                    d, t, variant.name, trial
                );
            }
            _ => {}
        }
        Ok(())
    }
}

/// Runs an experiment (a file path, TOML text, or JSON text of a dict); returns the result
/// lines as JSON strings.
/// With `out`, results are written to `<out>/<name>/` as `maces run` does (resumable).
#[pyfunction]
#[pyo3(signature = (config, trials=None, variants=None, threads=0, out=None, resume=false, quiet=false, gymnasium_make=None, save=None, checkpoint_every=None, pettingzoo_make=None))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    config: &str,
    trials: Option<u64>,
    variants: Option<Vec<String>>,
    threads: usize,
    out: Option<std::path::PathBuf>,
    resume: bool,
    quiet: bool,
    gymnasium_make: Option<Py<PyAny>>,
    save: Option<String>,
    checkpoint_every: Option<usize>,
    pettingzoo_make: Option<Py<PyAny>>,
) -> PyResult<Vec<String>> {
    if checkpoint_every.is_some() && out.is_none() {
        return Err(value_err(
            "checkpoint_every needs out: checkpoints are written under <out>/<experiment>/checkpoints/",
        ));
    }
    let save = save
        .map(|s| maces::experiment::SaveSpec::parse(&s))
        .transpose()
        .map_err(value_err)?;
    let path = std::path::Path::new(config);
    let one_line = !config.contains('\n');
    let named_file = one_line
        && [".toml", ".json"]
            .iter()
            .any(|e| config.to_ascii_lowercase().ends_with(e));
    if named_file && !path.exists() {
        return Err(value_err(format!(
            "{config}: no such experiment file (give a path to a .toml or .json file, or the \
             config's TOML text)"
        )));
    }
    // TOML cannot start with '{' (no inline table at the top), so such text is JSON: a
    // dict from Python.
    let mut exp = if config.trim_start().starts_with('{') {
        Experiment::parse_json(config)
    } else if one_line && path.exists() {
        Experiment::load(path)
    } else {
        Experiment::parse(config)
    }
    .map_err(value_err)?;
    if let Some(t) = trials {
        exp.set_trials(t).map_err(value_err)?;
    }
    if (save.is_some() || !exp.save.is_none()) && out.is_none() {
        return Err(value_err(
            "save needs out: the agents are written under <out>/<experiment>/agents/",
        ));
    }
    let variants = variants.unwrap_or_default();
    // An unknown variant is bad input: ValueError, before anything runs.
    Runner::new(&exp)
        .variants(&variants)
        .selected()
        .map_err(value_err)?;
    let progress = Progress {
        done: AtomicUsize::new(0),
        total: AtomicUsize::new(0),
        quiet,
    };
    let error = std::sync::Arc::new(std::sync::Mutex::new(None::<String>));
    let runner = match gymnasium_make {
        Some(make) => {
            let builtin = maces::experiment::builtin_envs();
            let slot = error.clone();
            Runner::new(&exp).variant_env_factory(move |v, seed| match &v.env.gymnasium {
                None => builtin(v, seed),
                Some(id) => Python::attach(|py| -> PyResult<Box<dyn Env>> {
                    let made = make.bind(py).call1((id.as_str(),))?;
                    Ok(Box::new(PyGymEnv {
                        env: made.get_item(0)?.unbind(),
                        obs_space: space_from(&made.get_item(1)?)?,
                        act_space: space_from(&made.get_item(2)?)?,
                        obs: Vec::new(),
                        error: slot.clone(),
                    }))
                })
                .map_err(|e| maces::experiment::RunError::Unfit {
                    variant: v.name.clone(),
                    message: format!("gymnasium.make({id:?}): {e}"),
                }),
            })
        }
        None => Runner::new(&exp),
    };
    let runner = match pettingzoo_make {
        Some(make) => runner.game_factory(game::games(make, error.clone())),
        None => runner,
    };
    let results = py.detach(|| match &out {
        Some(dir) => {
            let opts = RunOptions {
                threads,
                out: dir.clone(),
                resume,
                variants: variants.clone(),
                save,
                checkpoint_every,
                ..RunOptions::default()
            };
            maces::experiment::run_into_dir_with(runner, &exp, &opts, &[&progress])
        }
        None => runner
            .threads(threads)
            .variants(&variants)
            .observer(&progress)
            .run(),
    });
    let results = results.map_err(|e| match e {
        // The run would not fit in memory: bad input, refused before anything was allocated.
        maces::experiment::RunError::Memory { .. } => value_err(chain(&e)),
        _ => PyRuntimeError::new_err(chain(&e)),
    })?;
    if let Some(e) = error.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return Err(PyRuntimeError::new_err(format!(
            "a Python environment failed: {e}"
        )));
    }
    results
        .iter()
        .map(|r| serde_json::to_string(r).map_err(value_err))
        .collect()
}

/// Two-sample Kolmogorov–Smirnov test, as `scipy.stats.ks_2samp`: (statistic, p-value).
#[pyfunction]
#[pyo3(signature = (x, y, alternative="two-sided", method="auto"))]
fn ks_2samp(x: Vec<f64>, y: Vec<f64>, alternative: &str, method: &str) -> PyResult<(f64, f64)> {
    use maces::stats::{Alternative, Method};
    let alt = match alternative {
        "two-sided" => Alternative::TwoSided,
        "less" => Alternative::Less,
        "greater" => Alternative::Greater,
        a => {
            return Err(value_err(format!(
                "alternative {a:?}: two-sided, less or greater"
            )));
        }
    };
    let m = match method {
        "auto" => Method::Auto,
        "exact" => Method::Exact,
        "asymp" => Method::Asymp,
        m => return Err(value_err(format!("method {m:?}: auto, exact or asymp"))),
    };
    let r = maces::stats::ks_2samp(&x, &y, alt, m).map_err(value_err)?;
    Ok((r.statistic, r.pvalue))
}

/// Writes a results folder's report (report.md, report.html, plots/); returns the HTML path.
#[pyfunction]
fn report(dir: std::path::PathBuf) -> PyResult<String> {
    let loaded = maces::report::load_dir(&dir).map_err(value_err)?;
    let rows = maces::report::rows(&loaded.experiment, &loaded.results);
    let files = maces::report::write_report(&dir, &loaded, &rows).map_err(value_err)?;
    Ok(files.html.display().to_string())
}

/// The environment ids maces knows, in the registry's order.
#[pyfunction]
fn env_ids() -> Vec<String> {
    maces::env::registry::all()
        .iter()
        .map(|id| id.name().to_string())
        .collect()
}

/// Each environment's episode limit for Gymnasium's `TimeLimit` (`None`: none, or the env
/// cuts its own episodes), by id.
#[pyfunction]
fn env_limits() -> Vec<(String, Option<usize>)> {
    maces::env::registry::all()
        .iter()
        .filter_map(|id| id.spec())
        .map(|s| (s.id.to_string(), s.max_steps.filter(|_| !s.own_limit)))
        .collect()
}

#[pymodule]
fn _maces(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawEnv>()?;
    m.add_class::<game::RawGame>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<agent::Agent>()?;
    m.add_function(wrap_pyfunction!(agent::load_agent, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(ks_2samp, m)?)?;
    m.add_function(wrap_pyfunction!(report, m)?)?;
    m.add_function(wrap_pyfunction!(env_ids, m)?)?;
    m.add_function(wrap_pyfunction!(env_limits, m)?)?;
    Ok(())
}
