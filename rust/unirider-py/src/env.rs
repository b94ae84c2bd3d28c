//! `unirider._core.Batch`: N riders stepped in parallel with the GIL released, writing into
//! numpy arrays that the batch allocates once (`obs`, `rewards`, … are the same objects after
//! every call: copy what you keep).

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use unirider::env::rider::RiderSnapshot;
use unirider::env::task::CONFIG_FIELDS;
use unirider::env::{Autoreset, Batch, EnvConfig, Outputs, Seeds, Task, EPISODE_FIELDS, INFO_FIELDS, INFO_SIZE};
use unirider::schema::Dtype;
use unirider::Model;

use crate::convert::{arg, boolean, describe, integer, value_error};
use crate::guard::native;
use crate::params::{params_from_dict, params_to_dict, PyModel};
use crate::schema::names;

/// A Python value (None, bool, int, float, str, list, dict) as JSON, for serde-checked options.
fn to_json(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<serde_json::Value> {
    use serde_json::Value;
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Some(b) = boolean(obj)? {
        return Ok(Value::Bool(b));
    }
    // Python and numpy ints (numpy's are no `int`, but have `__index__`), up to 2**64 - 1: the
    // range of the u64 fields (`mpc_seed` takes what `MPC(seed=…)` takes).
    let index = if obj.is_instance_of::<PyInt>() {
        Some(obj.clone())
    } else if obj.is_instance_of::<PyFloat>() {
        None
    } else {
        obj.call_method0("__index__").ok()
    };
    if let Some(index) = index {
        if let Ok(i) = index.extract::<i64>() {
            return Ok(Value::from(i));
        }
        if let Ok(u) = index.extract::<u64>() {
            return Ok(Value::from(u));
        }
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_str()?.to_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| PyValueError::new_err(format!("{name}: keys must be strings, got {k}")))?;
            let value = to_json(&v, &format!("{name}[{key:?}]"))?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let items = obj
            .try_iter()?
            .map(|v| to_json(&v?, name))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(Value::Array(items));
    }
    if obj.is_instance_of::<PyFloat>() || obj.extract::<f64>().is_ok() {
        let x: f64 = obj.extract()?;
        return serde_json::Number::from_f64(x)
            .map(Value::Number)
            .ok_or_else(|| PyValueError::new_err(format!("{name} = {x} is not finite")));
    }
    Err(PyValueError::new_err(format!(
        "{name}: unsupported value {obj} (use numbers, strings, booleans)"
    )))
}

/// The `config` mapping as JSON, each field's value checked against its declaration where
/// JSON cannot carry it (NaN, inf), so that every field refuses those the same way.
fn config_json(config: &Bound<'_, PyDict>) -> PyResult<serde_json::Value> {
    for (key, value) in config.iter() {
        let Ok(key) = key.extract::<String>() else { continue };
        let Some(setting) = CONFIG_FIELDS.iter().find(|f| f.name == key) else {
            continue;
        };
        if boolean(&value)?.is_none() && !value.is_instance_of::<PyInt>() {
            if let Ok(x) = value.extract::<f64>() {
                if !x.is_finite() {
                    return Err(value_error(setting.refusal(&x.to_string())));
                }
            }
        }
    }
    to_json(config.as_any(), "config")
}

fn autoreset_from(name: &str) -> PyResult<Autoreset> {
    match name {
        "next_step" => Ok(Autoreset::NextStep),
        "same_step" => Ok(Autoreset::SameStep),
        "disabled" => Ok(Autoreset::Disabled),
        _ => Err(PyValueError::new_err(format!(
            "autoreset must be \"next_step\", \"same_step\" or \"disabled\", got {name:?}"
        ))),
    }
}

fn autoreset_name(a: Autoreset) -> &'static str {
    match a {
        Autoreset::NextStep => "next_step",
        Autoreset::SameStep => "same_step",
        Autoreset::Disabled => "disabled",
    }
}

/// A seed from the operating system's randomness (for `seed=None`).
fn fresh_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
    );
    h.finish()
}

/// An integer seed in [0, 2**64), the range of `MPC(seed=…)` and of `mpc_seed` too.
fn seed_from(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    integer(obj, name)
}

/// N riders of the Iwase-Åström environment, stepped in parallel in Rust.
///
/// `Batch(num_envs, task="ride", seed=None, first_rider=0, num_threads=0,
/// autoreset="next_step", params=None, config=None)`: `params` overrides model parameters
/// (spec §7, e.g. `m_b`), `config` overrides fields of the task preset (reward weights,
/// limits, `pedal_mode`, `controller`, …). `num_threads=0` uses every core. Rider i draws its random
/// numbers from (seed, first_rider + i) only, so results do not depend on threads or splits.
#[pyclass(name = "Batch", module = "unirider._core")]
pub struct PyBatch {
    batch: Batch,
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    info: Py<PyArray2<f64>>,
    terminal_obs: Py<PyArray2<f32>>,
}

/// Runs `f` on the batch with the numpy buffers as output slices, GIL released.
fn with_outputs<T: Send>(
    py: Python<'_>,
    slf: &mut PyBatch,
    f: impl FnOnce(&mut Batch, &mut Outputs) -> unirider::Result<T> + Send,
) -> PyResult<T> {
    let (obs, rewards, terminated) = (slf.obs.bind(py), slf.rewards.bind(py), slf.terminated.bind(py));
    let (truncated, info, terminal_obs) = (slf.truncated.bind(py), slf.info.bind(py), slf.terminal_obs.bind(py));
    let busy = |_| PyValueError::new_err("the batch's output arrays are borrowed elsewhere");
    let mut obs = obs.try_readwrite().map_err(busy)?;
    let mut rewards = rewards.try_readwrite().map_err(busy)?;
    let mut terminated = terminated.try_readwrite().map_err(busy)?;
    let mut truncated = truncated.try_readwrite().map_err(busy)?;
    let mut info = info.try_readwrite().map_err(busy)?;
    let mut terminal_obs = terminal_obs.try_readwrite().map_err(busy)?;
    let not_contiguous = |_| PyValueError::new_err("the batch's output arrays must stay contiguous");
    let mut out = Outputs {
        obs: obs.as_slice_mut().map_err(not_contiguous)?,
        reward: rewards.as_slice_mut().map_err(not_contiguous)?,
        terminated: terminated.as_slice_mut().map_err(not_contiguous)?,
        truncated: truncated.as_slice_mut().map_err(not_contiguous)?,
        info: info.as_slice_mut().map_err(not_contiguous)?,
        terminal_obs: terminal_obs.as_slice_mut().map_err(not_contiguous)?,
    };
    let batch = &mut slf.batch;
    native(py, || f(batch, &mut out))
}

#[pymethods]
impl PyBatch {
    #[new]
    #[pyo3(signature = (num_envs, task="ride", seed=None, first_rider=0, num_threads=0, autoreset="next_step", params=None, config=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = arg::num_envs)] num_envs: usize,
        task: &str,
        seed: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = arg::first_rider)] first_rider: u64,
        #[pyo3(from_py_with = arg::num_threads)] num_threads: usize,
        autoreset: &str,
        params: Option<&Bound<'_, PyDict>>,
        config: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let task = Task::from_name(task).map_err(value_error)?;
        let autoreset = autoreset_from(autoreset)?;
        let seed = match seed {
            Some(s) if !s.is_none() => seed_from(s, "seed")?,
            _ => fresh_seed(),
        };
        let params = params_from_dict(params)?;
        let overrides = match config {
            Some(c) => config_json(c)?,
            None => serde_json::Value::Null,
        };
        let cfg = EnvConfig::with_overrides(task, &params, &overrides).map_err(value_error)?;
        let model = Model::new(params).map_err(value_error)?;
        let batch = native(py, || {
            Batch::new(model, cfg, num_envs, seed, first_rider, num_threads, autoreset)
        })?;
        let (n, w) = (num_envs, batch.obs_size());
        Ok(PyBatch {
            batch,
            obs: PyArray2::zeros(py, [n, w], false).unbind(),
            rewards: PyArray1::zeros(py, n, false).unbind(),
            terminated: PyArray1::zeros(py, n, false).unbind(),
            truncated: PyArray1::zeros(py, n, false).unbind(),
            info: PyArray2::zeros(py, [n, INFO_SIZE], false).unbind(),
            terminal_obs: PyArray2::zeros(py, [n, w], false).unbind(),
        })
    }

    /// Steps every rider one control period. `actions`: (num_envs, 3) finite numbers, each
    /// clipped into [−1, 1]. Results land in `obs`, `rewards`, `terminated`, `truncated`,
    /// `info` (and `terminal_obs` for same-step autoreset).
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.batch.num_envs();
        let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = actions.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "actions must be an array of numbers of shape ({n}, 3), got {}",
                actions.get_type()
            ))
        })?;
        if arr.shape() != [n, 3] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, 3), got {:?}",
                arr.shape()
            )));
        }
        let values: Vec<f64> = arr.as_array().iter().copied().collect();
        with_outputs(py, self, |b, out| b.step(&values, out))
    }

    /// Resets the riders of `mask` (bool array; all when None). `seed`: None (each rider
    /// continues its stream), an int (rider i from (seed, first_rider + i)) or one int per rider.
    #[pyo3(signature = (seed=None, mask=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: Option<&Bound<'_, PyAny>>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let n = self.batch.num_envs();
        let mut list: Vec<u64> = Vec::new();
        let mut one = None;
        // A list, even an empty one, is one seed per rider (the core refuses a wrong count).
        let mut listed = false;
        if let Some(s) = seed.filter(|s| !s.is_none()) {
            if s.call_method0("__index__").is_ok() {
                one = Some(seed_from(s, "seed")?);
            } else {
                listed = true;
                for (i, item) in s
                    .try_iter()
                    .map_err(|_| {
                        PyValueError::new_err(format!(
                            "seed must be an int or a list of {n} ints, got {} {s}",
                            describe(s)
                        ))
                    })?
                    .enumerate()
                {
                    list.push(seed_from(&item?, &format!("seed[{i}]"))?);
                }
            }
        }
        let mask: Option<Vec<bool>> = match mask.filter(|m| !m.is_none()) {
            None => None,
            Some(m) => {
                let v: Vec<bool> = m
                    .call_method0("__iter__")
                    .and_then(|it| {
                        it.try_iter()?
                            .map(|x| x?.extract::<bool>())
                            .collect::<PyResult<Vec<bool>>>()
                    })
                    .map_err(|_| {
                        PyValueError::new_err(format!("mask (reset_mask) must be a sequence of {n} booleans"))
                    })?;
                Some(v)
            }
        };
        with_outputs(py, self, |b, out| {
            let seeds = match one {
                Some(s) => Seeds::One(s),
                None if listed => Seeds::PerRider(&list),
                None => Seeds::Keep,
            };
            b.reset(seeds, mask.as_deref(), out)
        })
    }

    #[getter]
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.obs.bind(py).clone()
    }
    #[getter]
    fn rewards<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.rewards.bind(py).clone()
    }
    #[getter]
    fn terminated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.terminated.bind(py).clone()
    }
    #[getter]
    fn truncated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.truncated.bind(py).clone()
    }
    /// (num_envs, len(info_names)) float64; booleans are 0/1, `termination` a reason code.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        self.info.bind(py).clone()
    }
    #[getter]
    fn terminal_obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.terminal_obs.bind(py).clone()
    }
    /// The columns of `info` (the module's `INFO_FIELDS` has their dtypes, units and docs).
    #[classattr]
    fn info_names() -> Vec<&'static str> {
        names(INFO_FIELDS)
    }
    /// Termination reason codes of `info["termination"]`, by code.
    #[classattr]
    fn termination_names() -> Vec<&'static str> {
        unirider::env::TERMINATION_NAMES.to_vec()
    }
    /// The entries of one of this batch's observations: the base entries, then the blocks its
    /// configuration asks for (the module's `OBSERVATION_FIELDS` documents them all).
    #[getter]
    fn observation_names(&self) -> Vec<&'static str> {
        names(&self.batch.shared().obs_box.layout.fields())
    }
    /// Entries of one observation.
    #[getter]
    fn observation_size(&self) -> usize {
        self.batch.obs_size()
    }
    /// The columns of `episode_stats()` (the module's `EPISODE_FIELDS` documents them).
    #[classattr]
    fn episode_stat_names() -> Vec<&'static str> {
        names(EPISODE_FIELDS)
    }
    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.num_envs()
    }
    #[getter]
    fn num_threads(&self) -> usize {
        self.batch.num_threads()
    }
    #[getter]
    fn first_rider(&self) -> u64 {
        self.batch.first_rider()
    }
    #[getter]
    fn autoreset(&self) -> &'static str {
        autoreset_name(self.batch.autoreset())
    }
    #[getter]
    fn task(&self) -> &'static str {
        self.batch.config().task.name()
    }
    /// The effective configuration (task preset with the overrides applied).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = py.import("json")?;
        json.call_method1("loads", (self.batch.config().to_json().to_string(),))
    }
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_to_dict(py, &self.batch.model().params)
    }
    /// The rider model (for drawing and analysis).
    #[getter]
    fn model(&self) -> PyModel {
        PyModel {
            inner: self.batch.model().clone(),
        }
    }
    /// Whether steps take the riders four at a time through SIMD lanes (the default where the
    /// CPU has AVX2) or one at a time. Both give the same results bit for bit; setting it True
    /// on a CPU without AVX2 leaves it False.
    #[getter]
    fn lanes(&self) -> bool {
        self.batch.lanes()
    }
    #[setter]
    fn set_lanes(&mut self, on: bool) {
        self.batch.set_lanes(on);
    }
    /// Physics sub-steps per control step.
    #[getter]
    fn substeps(&self) -> usize {
        self.batch.config().substeps()
    }
    /// Control steps of an episode before it is truncated (time_limit / control_period).
    #[getter]
    fn max_steps(&self) -> u64 {
        self.batch.config().max_steps()
    }
    /// Total weight of rider and unicycle W (N) of the batch's parameter set: pedal and saddle
    /// forces are observed / W (with `bodies`, each rider's own: `rider_weights()`).
    #[getter]
    fn weight(&self) -> f64 {
        unirider::env::shared::weight(&self.batch.model().params)
    }
    /// (num_envs,) each rider's W (N) in its current episode.
    fn rider_weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let sh = self.batch.shared();
        PyArray1::from_vec(py, self.batch.riders().iter().map(|r| r.cell(sh).weight).collect())
    }
    /// Rider i's parameters in its current episode (with `bodies`, its body's; else `params`).
    fn rider_params<'py>(
        &self,
        py: Python<'py>,
        #[pyo3(from_py_with = arg::i)] i: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let riders = self.batch.riders();
        let rider = riders
            .get(i)
            .ok_or_else(|| PyValueError::new_err(format!("rider {i} does not exist (num_envs = {})", riders.len())))?;
        params_to_dict(py, &rider.cell(self.batch.shared()).model.params)
    }
    /// (low, high) float32 bounds of one observation.
    fn observation_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let bounds = &self.batch.shared().obs_box;
        (
            PyArray1::from_slice(py, &bounds.low),
            PyArray1::from_slice(py, &bounds.high),
        )
    }
    /// (num_envs, 8) float64: q = (θw, θs, θh, θb), then q̇.
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let rows: Vec<Vec<f64>> = self
            .batch
            .riders()
            .iter()
            .map(|r| r.state.q.iter().chain(&r.state.qd).copied().collect())
            .collect();
        PyArray2::from_vec2(py, &rows).expect("rectangular")
    }
    /// (num_envs,) reference wheel speed of each rider's episode (rad/s).
    fn omega_refs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.batch.riders().iter().map(|r| r.omega_ref).collect())
    }
    /// (num_envs, len(episode_stat_names)) float64: each rider's episode statistics, gathered
    /// natively beside the step (work, trim error, peaks, violations, crossings); a rider's row
    /// holds the episode just ended until that rider is reset.
    fn episode_stats<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let mut flat = vec![0.0; self.batch.num_envs() * EPISODE_FIELDS.len()];
        for (row, stats) in flat.chunks_mut(EPISODE_FIELDS.len()).zip(self.batch.episode_stats()) {
            stats.write(row);
        }
        PyArray1::from_vec(py, flat)
            .reshape([self.batch.num_envs(), EPISODE_FIELDS.len()])
            .expect("the row count times the field count")
    }
    /// (num_envs,) control steps since each rider's reset.
    fn episode_steps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_vec(py, self.batch.riders().iter().map(|r| r.steps).collect())
    }

    /// Every rider's info row as a dict, each entry of its schema dtype (bool, int or float):
    /// SB3's list of infos.
    fn info_dicts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let keys: Vec<Bound<'py, PyString>> = INFO_FIELDS.iter().map(|f| PyString::intern(py, f.name)).collect();
        let info = self
            .info
            .bind(py)
            .try_readonly()
            .map_err(|_| PyValueError::new_err("info is borrowed"))?;
        let values = info
            .as_slice()
            .map_err(|_| PyValueError::new_err("info is not contiguous"))?;
        let list = PyList::empty(py);
        for row in values.chunks(INFO_SIZE) {
            let d = PyDict::new(py);
            for ((key, &v), field) in keys.iter().zip(row).zip(INFO_FIELDS) {
                match field.dtype {
                    Dtype::Bool => d.set_item(key, v != 0.0)?,
                    Dtype::Int64 => d.set_item(key, v as i64)?,
                    Dtype::Float32 | Dtype::Float64 => d.set_item(key, v)?,
                }
            }
            list.append(d)?;
        }
        Ok(list)
    }

    /// A push of `impulse` N·s (+ forward) on rider i's upper body from its next step on, held
    /// over `push_duration`, in place of any push under way or due (a user's push, live).
    fn push(&mut self, #[pyo3(from_py_with = arg::i)] i: usize, impulse: f64) -> PyResult<()> {
        self.batch.push(i, impulse).map_err(value_error)
    }
    /// Moves rider i's reference to the grid ground speed `speed` (m/s) now, its in-batch
    /// controller becoming that speed's; the observation shows it from the next step on.
    fn set_speed(&mut self, #[pyo3(from_py_with = arg::i)] i: usize, speed: f64) -> PyResult<()> {
        self.batch.set_speed(i, speed).map_err(value_error)
    }

    /// Every rider's evolving state as a JSON string (see `restore`).
    fn snapshot(&self) -> String {
        serde_json::to_string(&self.batch.snapshot()).expect("snapshots serialise")
    }
    /// Restores `snapshot()` output (same configuration and num_envs); the observation
    /// buffer gets each rider's last observation.
    fn restore(&mut self, py: Python<'_>, snapshot: &str) -> PyResult<()> {
        let snaps: Vec<RiderSnapshot> =
            serde_json::from_str(snapshot).map_err(|e| PyValueError::new_err(format!("not a batch snapshot: {e}")))?;
        self.batch.restore(&snaps).map_err(value_error)?;
        let obs = self.obs.bind(py);
        let mut rw = obs
            .try_readwrite()
            .map_err(|_| PyValueError::new_err("obs is borrowed"))?;
        let slice = rw
            .as_slice_mut()
            .map_err(|_| PyValueError::new_err("obs is not contiguous"))?;
        let sh = self.batch.shared();
        for (row, r) in slice.chunks_mut(self.batch.obs_size()).zip(self.batch.riders()) {
            row.copy_from_slice(r.observation(sh));
        }
        Ok(())
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>, String)> {
        let py = slf.py();
        let this = slf.borrow();
        let b = &this.batch;
        let config = this.config(py)?;
        config.del_item("task")?;
        let args = PyTuple::new(
            py,
            [
                b.num_envs().into_pyobject(py)?.into_any(),
                b.config().task.name().into_pyobject(py)?.into_any(),
                0u64.into_pyobject(py)?.into_any(),
                b.first_rider().into_pyobject(py)?.into_any(),
                b.num_threads().into_pyobject(py)?.into_any(),
                autoreset_name(b.autoreset()).into_pyobject(py)?.into_any(),
                this.params(py)?.into_any(),
                config,
            ],
        )?;
        Ok((slf.get_type().into_any(), args, this.snapshot()))
    }

    fn __setstate__(&mut self, py: Python<'_>, state: &str) -> PyResult<()> {
        self.restore(py, state)
    }

    fn __repr__(&self) -> String {
        format!(
            "unirider._core.Batch(num_envs={}, task={:?}, num_threads={}, autoreset={:?})",
            self.batch.num_envs(),
            self.batch.config().task.name(),
            self.batch.num_threads(),
            autoreset_name(self.batch.autoreset())
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBatch>()
}
