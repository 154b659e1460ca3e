//! `pitlane._pitlane`: Pitlane's CarRacing-v3 world for Python. The Gymnasium classes in
//! `python/pitlane/` wrap these two types; this layer only converts — every rule of the env
//! lives in the world crate.
//!
//! - [`World`]: one env. `step` releases the GIL while the world steps and hands back the
//!   observation without copying it again (the numpy array takes the buffer the renderer filled).
//! - [`VecWorld`]: `num_envs` envs stepped on a thread pool of its own with the GIL released,
//!   each writing its observation straight into its slot of one new `(n, 96, 96, 3)` array, with
//!   Gymnasium 1.x's next-step autoreset.

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pitlane_world::render::raster::ExactRenderer;
use pitlane_world::sim::consts::{MAX_EPISODE_STEPS, STATE_H, STATE_W, VIDEO_H, VIDEO_W};
use pitlane_world::sim::env::{OBS_LEN, SENSOR_NAMES, StepError};
use pitlane_world::{Action, Env, EnvConfig, ObsMode, Step, new_env};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;

/// The constructor arguments of `CarRacing-v3`, checked.
fn env_config(lap_complete_percent: f64, domain_randomize: bool, continuous: bool, max_episode_steps: Option<u32>) -> PyResult<EnvConfig> {
    if !lap_complete_percent.is_finite() {
        return Err(PyValueError::new_err(format!("lap_complete_percent is {lap_complete_percent}: it must be a finite number (Gymnasium's default is 0.95)")));
    }
    if max_episode_steps == Some(0) {
        return Err(PyValueError::new_err("max_episode_steps is 0: give a positive number of steps, or None for no limit"));
    }
    Ok(EnvConfig { lap_complete_percent, domain_randomize, continuous, max_episode_steps, ..EnvConfig::default() })
}

fn obs_mode(name: &str) -> PyResult<ObsMode> {
    ObsMode::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "obs_mode {name:?} is not one of \"exact\" (Gymnasium's pixels, byte for byte), \"fast\" (drawn at 96x96, close to them) or \"off\" (black: physics only)"
        ))
    })
}

fn step_error(error: StepError) -> PyErr {
    match error {
        StepError::Action(e) => PyValueError::new_err(e.to_string()),
        StepError::NotReset(e) => PyRuntimeError::new_err(e.to_string()),
    }
}

/// `options={"randomize": …}` of Gymnasium's reset: only an env made with domain_randomize
/// draws new colours, and then it does unless told not to.
fn reset_randomize(env: &Env, randomize: Option<bool>) -> bool {
    env.config().domain_randomize && randomize.unwrap_or(true)
}

fn frame<'py>(py: Python<'py>, pixels: Vec<u8>, h: usize, w: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
    // The array owns the Vec the renderer filled: no copy.
    pixels.into_pyarray(py).reshape([h, w, 3])
}

/// `env`'s 600x400 frame of Gymnasium's `render()` in `rgb_array` mode, `(400, 600, 3)`, drawn by
/// `video` (made on the first call).
fn video_frame<'py>(py: Python<'py>, video: &mut Option<Box<ExactRenderer>>, env: &Env) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let Some(world) = env.world() else {
        return Err(PyRuntimeError::new_err("render() before the first reset(): call reset() first"));
    };
    let video = video.get_or_insert_with(Default::default);
    let pixels = py.detach(|| video.video_frame(world));
    frame(py, pixels, VIDEO_H, VIDEO_W)
}

/// One CarRacing-v3 env. Python's `pitlane.CarRacing` is the Gymnasium face of it.
#[pyclass(module = "pitlane._pitlane")]
struct World {
    env: Env,
    /// Draws `render()`'s 600x400 frames; made on the first call.
    video: Option<Box<ExactRenderer>>,
}

#[pymethods]
impl World {
    #[new]
    #[pyo3(signature = (*, lap_complete_percent = 0.95, domain_randomize = false, continuous = true, obs_mode = "exact", max_episode_steps = None))]
    fn new(lap_complete_percent: f64, domain_randomize: bool, continuous: bool, obs_mode: &str, max_episode_steps: Option<u32>) -> PyResult<World> {
        let config = env_config(lap_complete_percent, domain_randomize, continuous, max_episode_steps)?;
        Ok(World { env: new_env(config, self::obs_mode(obs_mode)?), video: None })
    }

    /// `reset(seed)`: returns `(obs, sensors, tiles_visited)`. A seed replaces the RNG; `None`
    /// continues its stream.
    #[pyo3(signature = (seed = None, randomize = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>, randomize: Option<bool>) -> PyResult<StepTuple<'py>> {
        let randomize = reset_randomize(&self.env, randomize);
        let env = &mut self.env;
        let step = py.detach(|| env.reset_with(seed, randomize));
        step_tuple(py, step)
    }

    /// One step of a continuous action: `(obs, reward, terminated, truncated, sensors,
    /// tiles_visited, lap_finished)`.
    fn step_continuous<'py>(&mut self, py: Python<'py>, steer: f64, gas: f64, brake: f64) -> PyResult<StepTuple<'py>> {
        let env = &mut self.env;
        let step = py.detach(|| env.step(Action::Continuous([steer, gas, brake]))).map_err(step_error)?;
        step_tuple(py, step)
    }

    /// One step of a discrete action (0 nothing, 1 right, 2 left, 3 gas, 4 brake).
    fn step_discrete<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<StepTuple<'py>> {
        let action = discrete(action)?;
        let env = &mut self.env;
        let step = py.detach(|| env.step(action)).map_err(step_error)?;
        step_tuple(py, step)
    }

    /// The 600x400 RGB frame of Gymnasium's `render()` in `rgb_array` mode, `(400, 600, 3)`.
    fn render_rgb<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        video_frame(py, &mut self.video, &self.env)
    }

    /// The track of the last reset as Gymnasium's `env.unwrapped.track`: `(alpha, beta, x, y)` per point.
    fn track(&self) -> PyResult<Vec<(f64, f64, f64, f64)>> {
        let Some(world) = self.env.world() else {
            return Err(PyRuntimeError::new_err("there is no track before the first reset(): call reset() first"));
        };
        Ok(world.track.points.iter().map(|p| (p.alpha, p.beta, p.x, p.y)).collect())
    }

    /// The env was reset at least once.
    #[getter]
    fn is_reset(&self) -> bool {
        self.env.world().is_some()
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(not_picklable("CarRacing"))
    }
}

fn not_picklable(what: &str) -> PyErr {
    pyo3::exceptions::PyTypeError::new_err(format!(
        "a pitlane {what} cannot be pickled or copied: its world lives in Rust. Make a new one with the same arguments and reset it with the same seed \
         (vector wrappers that start subprocesses pickle the function that makes the env, which works)"
    ))
}

fn discrete(action: i64) -> PyResult<Action> {
    match u8::try_from(action) {
        Ok(a) if a <= 4 => Ok(Action::Discrete(a)),
        _ => Err(PyValueError::new_err(format!("discrete action {action} is outside Discrete(5): use 0 (nothing), 1 (right), 2 (left), 3 (gas) or 4 (brake)"))),
    }
}

type StepTuple<'py> = (Bound<'py, PyArray3<u8>>, f64, bool, bool, Bound<'py, PyArray1<f64>>, usize, Option<bool>);

fn step_tuple(py: Python<'_>, step: Step) -> PyResult<StepTuple<'_>> {
    let sensors = PyArray1::from_slice(py, &step.sensors.to_array());
    Ok((frame(py, step.obs, STATE_H, STATE_W)?, step.reward, step.terminated, step.truncated, sensors, step.info.tiles_visited, step.info.lap_finished))
}

/// One env of a [`VecWorld`] and whether its next step is an autoreset.
struct Slot {
    env: Env,
    autoreset: bool,
}

/// What one env's step gave, beside the observation written in place.
#[derive(Clone, Copy, Default)]
struct Outcome {
    reward: f64,
    terminated: bool,
    truncated: bool,
    sensors: [f64; 7],
    tiles_visited: usize,
    /// -1: not terminated; 0: left the playfield; 1: lap complete.
    lap_finished: i8,
    /// The step was an autoreset (the action was ignored).
    reset: bool,
}

impl Outcome {
    fn of(step: Step, obs: &mut [u8], reset: bool) -> Outcome {
        obs.copy_from_slice(&step.obs);
        Outcome {
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
            sensors: step.sensors.to_array(),
            tiles_visited: step.info.tiles_visited,
            lap_finished: step.info.lap_finished.map_or(-1, i8::from),
            reset,
        }
    }
}

/// `num_envs` CarRacing-v3 envs stepped together on `num_threads` threads.
#[pyclass(module = "pitlane._pitlane")]
struct VecWorld {
    slots: Vec<Slot>,
    pool: rayon::ThreadPool,
    continuous: bool,
    video: Option<Box<ExactRenderer>>,
}

/// Everything a vector step or reset returns: `(obs, rewards, terminated, truncated, sensors,
/// tiles_visited, lap_finished, reset)`, arrays over the envs.
type VecTuple<'py> = (
    Bound<'py, PyArray4<u8>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i8>>,
    Bound<'py, PyArray1<bool>>,
);

impl VecWorld {
    fn check_reset(&self) -> PyResult<()> {
        if self.slots.iter().all(|slot| slot.env.world().is_some()) {
            Ok(())
        } else {
            Err(PyRuntimeError::new_err("the vector env was stepped before its first reset(): call reset() first"))
        }
    }

    /// Env i takes `actions[i]`, or resets if its episode ended on the previous step
    /// (next-step autoreset: the action is ignored).
    fn step_all<'py>(&mut self, py: Python<'py>, actions: &[Action]) -> PyResult<VecTuple<'py>> {
        self.check_reset()?;
        self.run(py, |i, slot, obs| {
            Ok(if slot.autoreset { Outcome::of(slot.env.reset(None), obs, true) } else { Outcome::of(slot.env.step(actions[i])?, obs, false) })
        })
    }

    /// Runs `one` on every env in parallel, each writing its observation into its slot of a new
    /// `(n, 96, 96, 3)` array, and gathers the rest into arrays.
    fn run<'py>(&mut self, py: Python<'py>, one: impl Fn(usize, &mut Slot, &mut [u8]) -> Result<Outcome, StepError> + Sync) -> PyResult<VecTuple<'py>> {
        let n = self.slots.len();
        let obs = PyArray4::<u8>::zeros(py, [n, STATE_H, STATE_W, 3], false);
        let mut outcomes = vec![Outcome::default(); n];
        {
            let mut obs_rw = obs.readwrite();
            let pixels = obs_rw.as_slice_mut()?;
            let (slots, pool) = (&mut self.slots, &self.pool);
            let each = |(i, ((slot, pixels), outcome)): (usize, ((&mut Slot, &mut [u8]), &mut Outcome))| {
                *outcome = one(i, slot, pixels)?;
                slot.autoreset = outcome.terminated || outcome.truncated;
                Ok(())
            };
            py.detach(|| {
                if pool.current_num_threads() == 1 || slots.len() == 1 {
                    // On this thread: handing the work to a pool costs a thread wake-up (tens of
                    // µs) per step, for nothing when only one thread can work.
                    slots.iter_mut().zip(pixels.chunks_mut(OBS_LEN)).zip(outcomes.iter_mut()).enumerate().try_for_each(each)
                } else {
                    pool.install(|| slots.par_iter_mut().zip(pixels.par_chunks_mut(OBS_LEN)).zip(outcomes.par_iter_mut()).enumerate().try_for_each(each))
                }
            })
            .map_err(step_error)?;
        }
        let column = |f: fn(&Outcome) -> f64| Array1::from_iter(outcomes.iter().map(f)).into_pyarray(py);
        let flags = |f: fn(&Outcome) -> bool| Array1::from_iter(outcomes.iter().map(f)).into_pyarray(py);
        let sensors = Array2::from_shape_fn((n, 7), |(i, k)| outcomes[i].sensors[k]).into_pyarray(py);
        let tiles = Array1::from_iter(outcomes.iter().map(|o| o.tiles_visited as i64)).into_pyarray(py);
        let lap = Array1::from_iter(outcomes.iter().map(|o| o.lap_finished)).into_pyarray(py);
        Ok((obs, column(|o| o.reward), flags(|o| o.terminated), flags(|o| o.truncated), sensors, tiles, lap, flags(|o| o.reset)))
    }
}

#[pymethods]
impl VecWorld {
    #[new]
    #[pyo3(signature = (num_envs, *, num_threads = None, lap_complete_percent = 0.95, domain_randomize = false, continuous = true, obs_mode = "exact", max_episode_steps = Some(MAX_EPISODE_STEPS)))]
    fn new(
        num_envs: usize,
        num_threads: Option<usize>,
        lap_complete_percent: f64,
        domain_randomize: bool,
        continuous: bool,
        obs_mode: &str,
        max_episode_steps: Option<u32>,
    ) -> PyResult<VecWorld> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs is 0: a vector env needs at least one env"));
        }
        let config = env_config(lap_complete_percent, domain_randomize, continuous, max_episode_steps)?;
        let mode = self::obs_mode(obs_mode)?;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = match num_threads {
            Some(0) => return Err(PyValueError::new_err("num_threads is 0: give at least 1, or None for one per core")),
            Some(t) => t,
            None => cores.min(num_envs),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("pitlane-vec-{i}"))
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("could not start {threads} threads for the vector env: {e}")))?;
        let slots = (0..num_envs).map(|_| Slot { env: new_env(config, mode), autoreset: false }).collect();
        Ok(VecWorld { slots, pool, continuous, video: None })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    #[getter]
    fn num_threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Resets every env: `seeds[i]` replaces env i's RNG, `None` continues its stream.
    #[pyo3(signature = (seeds, randomize = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Vec<Option<u64>>, randomize: Option<bool>) -> PyResult<VecTuple<'py>> {
        if seeds.len() != self.slots.len() {
            return Err(PyValueError::new_err(format!("{} seeds for {} envs: give one per env (or one int, or None)", seeds.len(), self.slots.len())));
        }
        self.run(py, |i, slot, obs| {
            let randomize = reset_randomize(&slot.env, randomize);
            Ok(Outcome::of(slot.env.reset_with(seeds[i], randomize), obs, true))
        })
    }

    /// Steps every env with its row of `actions` (`(n, 3)` float64); an env that ended on the
    /// previous step is reset instead, its action ignored (next-step autoreset).
    fn step_continuous<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray2<'py, f64>) -> PyResult<VecTuple<'py>> {
        let n = self.slots.len();
        if actions.shape() != [n, 3] {
            return Err(PyValueError::new_err(format!("actions have shape {:?}: a batch of continuous actions is ({n}, 3)", actions.shape())));
        }
        let actions = actions.as_array();
        // Checked before any env moves, so that a bad row leaves every env where it was.
        for (i, row) in actions.rows().into_iter().enumerate() {
            if let Some((k, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                let name = ["steer", "gas", "brake"][k];
                return Err(PyValueError::new_err(format!("env {i}'s action component {k} ({name}) is {v}: actions must be finite numbers")));
            }
        }
        let actions: Vec<Action> = actions.rows().into_iter().map(|row| Action::Continuous([row[0], row[1], row[2]])).collect();
        self.step_all(py, &actions)
    }

    /// [`VecWorld::step_continuous`] for `continuous = False`: `actions` is `(n,)` int64.
    fn step_discrete<'py>(&mut self, py: Python<'py>, actions: PyReadonlyArray1<'py, i64>) -> PyResult<VecTuple<'py>> {
        let n = self.slots.len();
        if actions.shape() != [n] {
            return Err(PyValueError::new_err(format!("actions have shape {:?}: a batch of discrete actions is ({n},)", actions.shape())));
        }
        let actions: Vec<Action> = actions.as_array().iter().map(|&a| discrete(a)).collect::<PyResult<_>>()?;
        self.step_all(py, &actions)
    }

    /// Env `index`'s 600x400 frame, as [`World::render_rgb`].
    fn render_rgb<'py>(&mut self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let n = self.slots.len();
        let Some(slot) = self.slots.get(index) else {
            return Err(PyValueError::new_err(format!("env {index} of {n}: indices run from 0 to {}", n - 1)));
        };
        video_frame(py, &mut self.video, &slot.env)
    }

    #[getter]
    fn continuous(&self) -> bool {
        self.continuous
    }

    fn __reduce__(&self) -> PyResult<()> {
        Err(not_picklable("vector env"))
    }
}

/// The loop of `benches/python_side_by_side.py`'s single-env benchmark run inside Rust: a step
/// of each of `actions` (`(n, 3)` float32, as the Python loop steps them), resetting when an
/// episode ends; returns the seconds taken. Beside the same loop from Python, with the same
/// actions and so the same episodes, it gives the cost of crossing into Python per step.
#[pyfunction]
#[pyo3(signature = (obs_mode, actions, seed = 0))]
fn _native_loop_seconds(py: Python<'_>, obs_mode: &str, actions: numpy::PyReadonlyArray2<'_, f32>, seed: u64) -> PyResult<f64> {
    if actions.shape()[1] != 3 {
        return Err(PyValueError::new_err(format!("actions have shape {:?}: the loop takes (n, 3)", actions.shape())));
    }
    let mut env = new_env(EnvConfig::default(), self::obs_mode(obs_mode)?);
    let actions = actions.as_array();
    py.detach(|| {
        let start = std::time::Instant::now();
        env.reset(Some(seed));
        for row in actions.rows() {
            let step = env.step(Action::Continuous([row[0], row[1], row[2]].map(f64::from))).map_err(step_error)?;
            if step.terminated || step.truncated {
                env.reset(None);
            }
        }
        Ok(start.elapsed().as_secs_f64())
    })
}

#[pymodule]
fn _pitlane(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<World>()?;
    m.add_class::<VecWorld>()?;
    m.add_function(wrap_pyfunction!(_native_loop_seconds, m)?)?;
    m.add("SENSOR_NAMES", SENSOR_NAMES.to_vec())?;
    m.add("MAX_EPISODE_STEPS", MAX_EPISODE_STEPS)?;
    m.add("OBS_SHAPE", (STATE_H, STATE_W, 3))?;
    m.add("VIDEO_SHAPE", (VIDEO_H, VIDEO_W, 3))?;
    Ok(())
}
