//! What every rider of a batch shares, in the parts it is made of: the model, the episode
//! definition, the speed grid with its trim tables, the actuation (limits and pedal rule), the
//! observation box and the in-batch controller's factory.

use std::sync::Arc;

use crate::control::pedal_rule::PedalRule;
use crate::control::trim::TrimTable;
use crate::control::Controller;
use crate::dynamics::NU;
use crate::env::actuator::{Actuator, MuscleDynamics};
use crate::env::task::EnvConfig;
use crate::error::Result;
use crate::model::Model;
use crate::observation as ob;

/// Builds the in-batch controller for a reference wheel speed (rad/s).
pub type ControllerFactory = Box<dyn Fn(&Model, f64) -> Result<Box<dyn Controller>> + Send + Sync>;

/// The reference wheel speeds of the task (rad/s) and the trim table of each.
pub struct SpeedGrid {
    pub omegas: Vec<f64>,
    pub trims: Vec<Arc<TrimTable>>,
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

pub struct Shared {
    pub model: Model,
    pub cfg: EnvConfig,
    pub grid: SpeedGrid,
    pub actuation: Actuation,
    pub obs_box: ObservationBox,
    pub make_controller: Option<ControllerFactory>,
    /// Total weight W of rider and unicycle (N): forces are observed and penalised per W.
    pub weight: f64,
}

impl Shared {
    pub fn new(model: Model, cfg: EnvConfig, make_controller: Option<ControllerFactory>) -> Result<Shared> {
        cfg.validate()?;
        let p = &model.params;
        let omegas = cfg.omega_grid(p);
        let trims = omegas
            .iter()
            .map(|&w| TrimTable::shared(&model, w, cfg.trim_points))
            .collect::<Result<Vec<_>>>()?;
        let muscle = (cfg.actuator == Actuator::Muscle)
            .then(|| MuscleDynamics::new(cfg.muscle_activation_time, cfg.muscle_deactivation_time, cfg.physics_dt));
        let actuation = Actuation {
            tau_max: p.tau_max(),
            muscle,
            pedal_rule: PedalRule::new(cfg.pedal_mode, p),
        };
        let weight = (p.m_w + p.m_s + p.m_h + p.m_b + 2.0 * (p.m_t + p.m_c + p.m_p)) * p.g;
        let layout = ob::Layout::new(muscle.is_some());
        let (low, high) = observation_bounds(&model, &cfg, &omegas, &layout);
        Ok(Shared {
            model,
            cfg,
            grid: SpeedGrid { omegas, trims },
            actuation,
            obs_box: ObservationBox { layout, low, high },
            make_controller,
            weight,
        })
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
/// rider reaches; activations in [0, 1]. Observations are clipped into it.
pub fn observation_bounds(model: &Model, cfg: &EnvConfig, omegas: &[f64], layout: &ob::Layout) -> (Vec<f32>, Vec<f32>) {
    let p = &model.params;
    let mut high = vec![0.0f32; layout.size];
    high[ob::SIN_THETA_W] = 1.0;
    high[ob::COS_THETA_W] = 1.0;
    high[ob::THETA_S] = (2.0 * cfg.theta_s_limit) as f32;
    high[ob::PHI] = (2.0 * p.saddle_half_length / p.R) as f32;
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
    let (w_lo, w_hi) = omegas
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &w| (a.min(w), b.max(w)));
    // ω_ref is constant per episode; the margin keeps the box non-degenerate (balance: 0).
    low[ob::OMEGA_REF] = (w_lo - 1.0) as f32;
    high[ob::OMEGA_REF] = (w_hi + 1.0) as f32;
    (low, high)
}
