//! What the riders of a batch share, in the parts it is made of: the episode definition, the
//! observation box, and one [`BodyCell`] per body the riders can have (one when every rider is
//! the batch's parameter set; the grid of the `bodies` option otherwise, `bodies.rs`), each with
//! its model, its speed grid and trim tables, its actuation (limits and pedal rule), its weight
//! and its in-batch controllers.

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use crate::control::kind::ControllerKind;
use crate::control::muscle_lqr::MuscleLag;
use crate::control::orbit::{orbit, Orbit, OrbitOptions};
use crate::control::trim::TrimTable;
use crate::control::Controller;
use crate::env::actuator::{Actuator, MuscleDynamics};
use crate::env::bodies::MAX_TABLES;
use crate::env::task::{EnvConfig, Start};
use crate::error::{Error, Result};
use crate::interrupt;
use crate::physics::body::{Body, HEIGHT_RANGE, MASS_RANGE, SPEC_ADULT};
use crate::physics::dynamics::NU;
use crate::physics::model::Model;
use crate::physics::observation as ob;
use crate::physics::params::Params;
use crate::physics::pedal_rule::PedalRule;

/// The reference wheel speeds of the task (rad/s), the trim table of each, and with the
/// "orbit" start the periodic orbit of each.
pub struct SpeedGrid {
    pub omegas: Vec<f64>,
    pub trims: Vec<Arc<TrimTable>>,
    /// Empty unless `start = "orbit"`.
    pub orbits: Vec<Arc<Orbit>>,
}

/// How a command becomes the applied torque: the actuator limits, the muscles' activation
/// dynamics (`actuator = "muscle"`), then the pedal rule.
pub struct Actuation {
    pub tau_max: [f64; NU],
    pub muscle: Option<MuscleDynamics>,
    pub pedal_rule: PedalRule,
}

/// The observation's entries and their bounds; every observation is clipped into them.
pub struct ObservationBox {
    pub layout: ob::Layout,
    pub low: Vec<f32>,
    pub high: Vec<f32>,
}

/// Everything about one body that a rider of it reads: built once per batch, picked at reset.
pub struct BodyCell {
    /// The height and mass it was built from (`None`: parameters given directly, which no body
    /// describes).
    pub body: Option<Body>,
    pub model: Model,
    /// The task's ground speeds as wheel speeds of this body's wheel, with their trim tables.
    pub grid: SpeedGrid,
    pub actuation: Actuation,
    /// Total weight W of rider and unicycle (N): forces are observed and penalised per W.
    pub weight: f64,
    /// The in-batch controller of each grid speed ([`BodyCell::controller`]), built when a rider
    /// first needs it and never reset: a rider starts an episode with a clone.
    controllers: Vec<OnceLock<Box<dyn Controller>>>,
    kind: Option<ControllerKind>,
}

impl BodyCell {
    /// The cell of a model: trims of every grid speed (from the process-wide cache) and, with a
    /// controller kind, that controller for each.
    pub fn new(body: Option<Body>, model: Model, cfg: &EnvConfig, kind: Option<ControllerKind>) -> Result<BodyCell> {
        let p = &model.params;
        let omegas = cfg.omega_grid(p);
        let trims = omegas
            .iter()
            .map(|&w| TrimTable::shared(&model, w, cfg.trim_points))
            .collect::<Result<Vec<_>>>()?;
        let orbits = match cfg.start {
            Start::Orbit => omegas
                .iter()
                .map(|&w| start_orbit(&model, w))
                .collect::<Result<Vec<_>>>()?,
            _ => Vec::new(),
        };
        // Only the speeds are checked here: a batch of 36 bodies and 21 speeds whose episodes
        // ride a hundred of those pairs would otherwise solve 756 orbits for the orbit LQR.
        if let Some(kind) = kind {
            let mpc = cfg.mpc_settings();
            for &w in &omegas {
                kind.check_speed(w, &mpc).map_err(|e| within_controller(e, kind, w))?;
            }
        }
        let controllers = omegas.iter().map(|_| OnceLock::new()).collect();
        let muscle = (cfg.actuator == Actuator::Muscle)
            .then(|| MuscleDynamics::new(cfg.muscle_activation_time, cfg.muscle_deactivation_time, cfg.physics_dt));
        let actuation = Actuation {
            tau_max: p.tau_max(),
            muscle,
            pedal_rule: PedalRule::new(cfg.pedal_mode, p),
        };
        let weight = weight(p);
        Ok(BodyCell {
            body,
            model,
            grid: SpeedGrid { omegas, trims, orbits },
            actuation,
            weight,
            controllers,
            kind,
        })
    }

    /// The in-batch controller of grid speed `grid` (None without one), built on first use
    /// from the shared caches: the same controller whenever and on whichever thread it is
    /// built (the orbits' fixed ladder makes them independent of what was solved before), so a
    /// batch's results do not depend on which rider needed it first. Errors where it cannot be
    /// built (an orbit the margins cannot meet for this body), or when interrupted.
    pub fn controller(&self, cfg: &EnvConfig, grid: usize) -> Result<Option<&dyn Controller>> {
        let Some(kind) = self.kind else {
            return Ok(None);
        };
        let slot = &self.controllers[grid];
        if slot.get().is_none() {
            interrupt::poll()?;
            let w = self.grid.omegas[grid];
            let lag = MuscleLag {
                activation: cfg.muscle_activation_time,
                deactivation: cfg.muscle_deactivation_time,
            };
            let built = kind
                .controller(&self.model, w, &cfg.mpc_settings(), lag)
                .map_err(|e| within_controller(e, kind, w))?;
            let _ = slot.set(built); // two riders may build it at once: equal, the first is kept
        }
        Ok(slot.get().map(|c| &**c))
    }
}

fn within_controller(e: Error, kind: ControllerKind, omega: f64) -> Error {
    e.within(format_args!("controller {:?} at ω = {omega:.3} rad/s", kind.name()))
}

/// How closely a start orbit must close [rad, rad/s]. Its states are where episodes start,
/// under a start noise of θ̇w ± 0.5 rad/s by default: an orbit that meets every margin and that
/// the solver left within this of closing at its iteration cap starts an episode as well as one
/// closed to the orbit LQR's `DEFECT_TOLERANCE` (1e-9).
pub const START_DEFECT_TOLERANCE: f64 = 1e-6;

/// The orbit an episode at ω starts on: the default margins' (the ones the orbit LQR rides).
fn start_orbit(model: &Model, omega: f64) -> Result<Arc<Orbit>> {
    interrupt::poll()?;
    let o = orbit(model, omega, &OrbitOptions::default())?;
    if !(o.margins_met && o.max_defect <= START_DEFECT_TOLERANCE) {
        let why = if o.margins_met {
            format!("it does not close (max defect {:.1e})", o.max_defect)
        } else {
            "the default margins cannot be met within these limits".to_string()
        };
        return Err(Error::Input(format!(
            "start = \"orbit\": no feasible orbit at ω = {omega:.3} rad/s (ground speed {:.3} m/s): {why}; \
             lower speed_max or raise the torque limits",
            omega * model.params.r_w,
        )));
    }
    Ok(o)
}

/// `f` of every body, on `pool` when given (a body per thread at a time, the calling thread's
/// interrupt hook seen by the workers through `interrupt::install`), in order; the first error
/// stops it.
fn per_body<T: Send>(
    bodies: &[Body],
    pool: Option<&rayon::ThreadPool>,
    f: impl Fn(&Body) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let chunk = pool.map_or(1, |p| p.current_num_threads());
    let mut out = Vec::with_capacity(bodies.len());
    for part in bodies.chunks(chunk) {
        interrupt::poll()?;
        let done: Vec<Result<T>> = match pool {
            Some(pool) => interrupt::install(Some(pool), |c| part.par_iter().map(|b| c.run(|| f(b))).collect()),
            None => part.iter().map(&f).collect(),
        };
        for value in done {
            out.push(value?);
        }
    }
    Ok(out)
}

/// Total weight W of rider and unicycle (N).
pub fn weight(p: &Params) -> f64 {
    (p.m_w + p.m_s + p.m_h + p.m_b + 2.0 * (p.m_t + p.m_c + p.m_p)) * p.g
}

/// The parameters a user set (those that differ from the defaults), as given values for
/// [`Params::from_body_with`]: with `bodies`, they hold for every body.
pub fn given_parameters(params: &Params) -> serde_json::Value {
    let (mine, defaults) = (params.to_json(), Params::default().to_json());
    let given = mine
        .as_object()
        .expect("Params serialise to an object")
        .iter()
        .filter(|(k, v)| defaults.get(k.as_str()) != Some(v))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    serde_json::Value::Object(given)
}

pub struct Shared {
    /// The batch's parameter set: every rider's without `bodies`; with them, the given values
    /// every body keeps ([`given_parameters`]).
    pub model: Model,
    pub cfg: EnvConfig,
    /// The bodies riders can have: one without `bodies`, the grid's (height-major) with them.
    pub cells: Vec<BodyCell>,
    pub obs_box: ObservationBox,
}

impl Shared {
    /// Builds every body's cell, on `pool` when given (a body per thread at a time, the calling
    /// thread's interrupt hook seen by the workers through `interrupt::install`).
    pub fn new(
        model: Model,
        cfg: EnvConfig,
        kind: Option<ControllerKind>,
        pool: Option<&rayon::ThreadPool>,
    ) -> Result<Shared> {
        cfg.validate()?;
        let cells = match &cfg.bodies {
            None => {
                // The default parameter set is the spec's adult (§7).
                let body = (model.params == Params::default()).then_some(SPEC_ADULT);
                vec![BodyCell::new(body, model.clone(), &cfg, kind)?]
            }
            Some(ranges) => {
                let bodies = ranges.bodies()?;
                let tables = bodies.len() * cfg.speed_grid().len();
                if tables > MAX_TABLES {
                    return Err(Error::Input(format!(
                        "bodies × speeds = {} × {} = {tables} trim tables to prepare, at most {MAX_TABLES}: raise \
                         bodies.height_step or bodies.mass_step, or speed_step",
                        bodies.len(),
                        cfg.speed_grid().len()
                    )));
                }
                let given = given_parameters(&model.params);
                let at = |b: &Body| {
                    let (height, mass) = (b.height, b.mass);
                    move |e: Error| e.within(format_args!("body {height} m, {mass} kg"))
                };
                let body_model = |b: &Body| -> Result<Model> {
                    Model::new(Params::from_body_with(b.height, b.mass, &given).map_err(at(b))?).map_err(at(b))
                };
                if cfg.start == Start::Orbit {
                    // Every body's fastest speed first: where an orbit start fails (the small
                    // riders' fast cadences), it fails there, and the refusal names the body
                    // before the other speeds' orbits of every body are solved (they continue
                    // from the same cached rungs).
                    let top = cfg
                        .speed_grid()
                        .into_iter()
                        .fold(0.0, |a: f64, v| if v.abs() > a.abs() { v } else { a });
                    per_body(&bodies, pool, |b| {
                        let m = body_model(b)?;
                        start_orbit(&m, top / m.params.r_w).map(drop).map_err(at(b))
                    })?;
                }
                // One body per thread at a time (a body's tables take ~0.15 s of one core); the
                // trim solves poll, on the pool's threads too (`interrupt::install`).
                per_body(&bodies, pool, |b| {
                    BodyCell::new(Some(*b), body_model(b)?, &cfg, kind).map_err(at(b))
                })?
            }
        };
        let layout = ob::Layout::new(cfg.actuator == Actuator::Muscle, cfg.observe_body);
        let (low, high) = observation_bounds(&cfg, &cells, &layout);
        Ok(Shared {
            model,
            cfg,
            cells,
            obs_box: ObservationBox { layout, low, high },
        })
    }

    /// Whether each episode draws its rider's body.
    pub fn has_bodies(&self) -> bool {
        self.cfg.bodies.is_some()
    }
}

/// Clip of the rates θ̇s, φ̇, θ̇b in the observation [rad/s].
pub const RATE_CLIP: f64 = 50.0;
/// Clip of θ̇w and of the speed error in the observation [rad/s] (≈ 22 m/s).
pub const WHEEL_RATE_CLIP: f64 = 100.0;
/// Clip of mbp − cp in the observation [m] (the MBP runs away as the saddle force vanishes).
pub const MBP_CLIP: f64 = 10.0;
/// Clip of the pedal and saddle forces in the observation [W].
pub const FORCE_CLIP: f64 = 20.0;

/// The observation Box, finite everywhere: angles at twice their termination limit (the
/// terminal step may overshoot it), rates and forces at generous clips that only a failing
/// rider reaches; activations in [0, 1]; with bodies, wide enough for every body of the grid.
/// Observations are clipped into it.
pub fn observation_bounds(cfg: &EnvConfig, cells: &[BodyCell], layout: &ob::Layout) -> (Vec<f32>, Vec<f32>) {
    let mut high = vec![0.0f32; layout.size];
    high[ob::SIN_THETA_W] = 1.0;
    high[ob::COS_THETA_W] = 1.0;
    high[ob::THETA_S] = (2.0 * cfg.theta_s_limit) as f32;
    let phi = cells
        .iter()
        .map(|c| 2.0 * c.model.params.saddle_half_length / c.model.params.R)
        .fold(0.0, f64::max);
    high[ob::PHI] = phi as f32;
    high[ob::THETA_B] = (2.0 * cfg.theta_b_limit) as f32;
    high[ob::THETA_W_DOT] = WHEEL_RATE_CLIP as f32;
    high[ob::THETA_S_DOT] = RATE_CLIP as f32;
    high[ob::PHI_DOT] = RATE_CLIP as f32;
    high[ob::THETA_B_DOT] = RATE_CLIP as f32;
    high[ob::SPEED_ERROR] = WHEEL_RATE_CLIP as f32;
    high[ob::WHEEL_ERROR] = ob::WHEEL_ERROR_CLIP as f32;
    high[ob::TIME_FRACTION] = 1.0;
    high[ob::MBP_MINUS_CP] = MBP_CLIP as f32;
    high[ob::PEDAL_L] = FORCE_CLIP as f32;
    high[ob::PEDAL_R] = FORCE_CLIP as f32;
    high[ob::F_SADDLE] = FORCE_CLIP as f32;
    for k in 0..3 {
        high[ob::PREV_ACTION + k] = 1.0;
    }
    let mut low: Vec<f32> = high.iter().map(|h| -h).collect();
    low[ob::TIME_FRACTION] = 0.0;
    if let Some(start) = layout.activation {
        low[start..start + ob::activation::SIZE].fill(0.0);
        high[start..start + ob::activation::SIZE].fill(1.0);
    }
    if let Some(start) = layout.body {
        [low[start + ob::body::HEIGHT], high[start + ob::body::HEIGHT]] = HEIGHT_RANGE.map(|v| v as f32);
        [low[start + ob::body::MASS], high[start + ob::body::MASS]] = MASS_RANGE.map(|v| v as f32);
    }
    let (w_lo, w_hi) = cells
        .iter()
        .flat_map(|c| &c.grid.omegas)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &w| (a.min(w), b.max(w)));
    // ω_ref is constant per episode; the margin keeps the box non-degenerate (balance: 0).
    low[ob::OMEGA_REF] = (w_lo - 1.0) as f32;
    high[ob::OMEGA_REF] = (w_hi + 1.0) as f32;
    (low, high)
}
