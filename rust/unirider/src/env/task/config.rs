//! The configuration's one declaration: every field of [`EnvConfig`] with its type, unit,
//! bound, ride default and doc, and the limits the bounds are made of. From it follow the
//! struct, [`CONFIG_FIELDS`], the ride preset and the per-field checks.

use serde::{Deserialize, Serialize};

use super::{optional_controller, CrossingPay, PushDirection, SpeedProfile, Start, Task};
use crate::control::kind::ControllerKind;
use crate::control::mpc::{MpcNominal, MpcSettings};
use crate::control::orbit_lqr::OrbitTuning;
use crate::env::actuator::Actuator;
use crate::env::bodies::{optional_ranges, BodyRanges};
use crate::error::Result;
use crate::physics::pedal_rule::PedalMode;
use crate::schema::{Bound, Kind, Setting, SettingValue};

impl SettingValue for Option<ControllerKind> {
    const KIND: Kind = Kind::Name {
        names: &ControllerKind::NAMES,
        nullable: true,
    };
}

impl SettingValue for Option<BodyRanges> {
    const KIND: Kind = Kind::Mapping;
    fn check(&self) -> Result<()> {
        self.as_ref().map_or(Ok(()), BodyRanges::validate)
    }
}

/// Most RK4 sub-steps in one control step: about 20 ms of one core per rider and step, so that
/// no single step outlasts a Ctrl-C by long (`physics_dt = 1e-300` would otherwise loop for ever).
pub const MAX_SUBSTEPS: f64 = 10_000.0;
/// Longest episode (s): 10⁸ control steps at the default period, far beyond any training run.
pub const MAX_TIME_LIMIT: f64 = 1e6;
/// Largest reward weight: with every term O(1), the reward stays finite and meaningful.
pub const MAX_WEIGHT: f64 = 1e6;
/// Largest push impulse (N·s): 1000 N·s moves the whole rider at ~10 m/s, far past any recovery.
pub const MAX_PUSH_IMPULSE: f64 = 1000.0;
/// Largest reference ground speed either way (m/s): 89 rad/s of the default wheel, inside the
/// observation's clip of θ̇w (100 rad/s) and the orbits' range (1–100 rad/s).
pub const MAX_SPEED: f64 = 20.0;
/// The push task's impulse range (N·s), drawn uniformly per push.
pub const PUSH_IMPULSE: [f64; 2] = [0.0, 20.0];
/// Coarsest RK4 step (s) that integrates this model.
pub const MAX_PHYSICS_DT: f64 = 0.01;

const WEIGHT: Option<Bound> = Some(Bound::closed(0.0, MAX_WEIGHT));
const NON_NEGATIVE: Option<Bound> = Some(Bound::NON_NEGATIVE);
const POSITIVE: Option<Bound> = Some(Bound::POSITIVE);
/// Below a microsecond the muscles are direct actuation; above 10 s no muscle.
const MUSCLE_TIME: Option<Bound> = Some(Bound::closed(1e-6, 10.0));

/// Declares [`EnvConfig`] once: each field with its type, unit, bound, ride default and doc.
/// From it follow the struct (serde, unknown names refused), [`CONFIG_FIELDS`] (the binding's
/// `CONFIG_FIELDS`, the docs table, the stubs), the ride preset and the per-field checks.
macro_rules! env_config {
    (
        $(#[doc = $sdoc:literal])*
        pub struct EnvConfig {
            $(
                $(#[doc = $doc:literal])*
                $(#[serde($($serde:tt)*)])*
                $field:ident : $ty:ty [$unit:literal, $bound:expr] = $default:expr
            ),* $(,)?
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct EnvConfig {
            pub task: Task,
            $( $(#[doc = $doc])* $(#[serde($($serde)*)])* pub $field: $ty, )*
        }

        /// Every field of [`EnvConfig`] but `task` (given on its own), in declaration order.
        pub const CONFIG_FIELDS: &[Setting] = &[
            $( Setting {
                name: stringify!($field),
                kind: <$ty as SettingValue>::KIND,
                bound: $bound,
                unit: $unit,
                doc: concat!($($doc),*),
            }, )*
        ];

        impl EnvConfig {
            /// The ride task's preset: every field's declared default.
            pub(super) fn ride() -> EnvConfig {
                EnvConfig { task: Task::Ride, $( $field: $default, )* }
            }

            /// Every field against its declaration (bound, and a mapping's own checks).
            pub(super) fn check_fields(&self) -> Result<()> {
                let mut fields = CONFIG_FIELDS.iter();
                $( fields.next().expect("one setting per field").check(&self.$field)?; )*
                Ok(())
            }
        }
    };
}

env_config! {
    /// Everything that defines an episode, besides the model parameters. A task is a preset of
    /// these fields; any field can be overridden by name.
    pub struct EnvConfig {
        /// Seconds between actions (the torque command is held in between).
        control_period: f64 ["s", Some(Bound::above(0.0, MAX_SUBSTEPS * MAX_PHYSICS_DT))] = 0.01,
        /// RK4 step; the control period must be a whole number (at most 10000) of them.
        physics_dt: f64 ["s", Some(Bound::above(0.0, MAX_PHYSICS_DT))] = 0.002,
        /// Episodes are truncated at this time.
        time_limit: f64 ["s", Some(Bound::above(0.0, MAX_TIME_LIMIT))] = 10.0,

        /// Slowest reference ground speed r_w ω_ref, drawn per episode uniformly on the grid
        /// [speed_min, speed_max] of step speed_step (trims and controllers are cached per grid speed).
        speed_min: f64 ["m/s", Some(Bound::closed(-MAX_SPEED, MAX_SPEED))] = 0.5,
        /// Fastest reference ground speed (>= speed_min).
        speed_max: f64 ["m/s", Some(Bound::closed(-MAX_SPEED, MAX_SPEED))] = 1.5,
        /// Step of the speed grid (> 0 when speed_min < speed_max, a whole fraction of their
        /// difference; at most 1000 steps).
        speed_step: f64 ["m/s", NON_NEGATIVE] = 0.05,

        /// Where an episode starts: "trim" (the trim posture at a random crank angle),
        /// "upright" (the paper's: every angle 0, θ̇w = ω_ref) or "orbit" (the speed's periodic
        /// orbit at a random step), plus noise.
        start: Start ["–", None] = Start::Trim,
        /// Crank angles per trim table (periodic interpolation in between).
        trim_points: usize ["–", Some(Bound::closed(4.0, 10_000.0))] = 72,
        /// Half-width of the uniform start perturbation of θs.
        noise_theta_s: f64 ["rad", NON_NEGATIVE] = 0.02,
        /// Half-width of the uniform start perturbation of φ = θh − θs.
        noise_phi: f64 ["rad", NON_NEGATIVE] = 0.1,
        /// Half-width of the uniform start perturbation of θb.
        noise_theta_b: f64 ["rad", NON_NEGATIVE] = 0.05,
        /// Half-width of the uniform start perturbation of θ̇w.
        noise_theta_w_dot: f64 ["rad/s", NON_NEGATIVE] = 0.5,
        /// Half-width of the uniform start perturbation of θ̇s.
        noise_theta_s_dot: f64 ["rad/s", NON_NEGATIVE] = 0.1,
        /// Half-width of the uniform start perturbation of φ̇.
        noise_phi_dot: f64 ["rad/s", NON_NEGATIVE] = 0.2,
        /// Half-width of the uniform start perturbation of θ̇b.
        noise_theta_b_dot: f64 ["rad/s", NON_NEGATIVE] = 0.2,

        /// Termination at |θs| beyond this.
        theta_s_limit: f64 ["rad", POSITIVE] = 0.5,
        /// Termination at |θb| beyond this.
        theta_b_limit: f64 ["rad", POSITIVE] = 0.8,
        /// Termination at a leg span |J − x_p| / (l_c + l_t) beyond this (the legs are singular
        /// at full reach).
        reach_limit: f64 ["–", Some(Bound::open(0.0, 1.0))] = 0.99,

        /// MBP/CP crossing hysteresis (spec §5).
        crossing_epsilon: f64 ["m", POSITIVE] = 0.002,
        /// Which crossings earn the bonus (`reward.rs`): the first of each `crossing_window`
        /// of the episode clock ("window", from v1), or at most `crossing_cap` per second ("bucket", v0).
        crossing_pay: CrossingPay ["–", None] = CrossingPay::Window,
        /// The window of "window" crossings (at least one control period: a step pays at most once).
        crossing_window: f64 ["s", Some(Bound::above(0.0, MAX_TIME_LIMIT))] = 0.5,
        /// At most this many crossings per second earn the bonus under "bucket" (a token bucket
        /// of one second).
        crossing_cap: f64 ["1/s", NON_NEGATIVE] = 6.0,

        /// Weight of the upright term (`reward.rs`).
        w_upright: f64 ["–", WEIGHT] = 1.0,
        /// Scale of θs − θs* in the upright term.
        upright_theta_s_scale: f64 ["rad", POSITIVE] = 0.05,
        /// Scale of θb − θb* in the upright term.
        upright_theta_b_scale: f64 ["rad", POSITIVE] = 0.1,
        /// Weight of the speed term.
        w_speed: f64 ["–", WEIGHT] = 0.5,
        /// Scale of the ground-speed error in the speed term.
        speed_scale: f64 ["m/s", POSITIVE] = 0.25,
        /// Bonus of a paid MBP/CP crossing.
        w_crossing: f64 ["–", WEIGHT] = 2.0,
        /// Weight of the effort penalty (applied torque, units of τmax, squared).
        w_effort: f64 ["–", WEIGHT] = 0.2,
        /// Weight of the squared action rate.
        w_action_rate: f64 ["–", WEIGHT] = 0.2,
        /// Weight of the action rate's absolute value (first order in a dither's amplitude, so
        /// that no small dither is free).
        w_action_rate_abs: f64 ["–", WEIGHT] = 3.0,
        /// Weight of the pedal violation (N, per unit of the rider's weight).
        w_violation: f64 ["–", WEIGHT] = 1.0,
        /// Weight of the torque the pedal rule removes (sub-step mean, units of τmax): asking a
        /// foot to pull is effort for nothing, and a dither whose pulling half is cut off would
        /// otherwise act as a free bias.
        w_pull: f64 ["–", WEIGHT] = 2.0,

        /// How the command becomes the body's torque (`actuator.rs`): "direct" or "muscle"
        /// (first-order activation dynamics).
        actuator: Actuator ["–", None] = Actuator::Direct,
        /// The muscles' activation time constant.
        muscle_activation_time: f64 ["s", MUSCLE_TIME] = 0.015,
        /// The muscles' deactivation time constant.
        muscle_deactivation_time: f64 ["s", MUSCLE_TIME] = 0.050,

        /// How a commanded torque becomes the applied one at every physics sub-step, "feet only
        /// push" (spec §6): "project", "clip" (the paper's τt ≥ 0) or "free". An environment
        /// rule, so here and not in the model parameters.
        pedal_mode: PedalMode ["–", None] = PedalMode::Project,
        /// A feedback controller run inside the batch, the action then a residual on its
        /// command: null (none; "none" is read as null) or a controller's name.
        #[serde(deserialize_with = "optional_controller")]
        controller: Option<ControllerKind> ["–", None] = None,
        /// The planner's (`controller = "mpc"`, control/mpc.rs) control steps planned ahead.
        mpc_horizon: usize ["steps", Some(Bound::closed(1.0, 1000.0))] = MpcSettings::DEFAULT.horizon,
        /// The planner's candidate plans per step.
        mpc_samples: usize ["–", Some(Bound::closed(2.0, 4096.0))] = MpcSettings::DEFAULT.samples,
        /// The planner's noise at its knots (units of τmax).
        mpc_sigma: f64 ["–", Some(Bound::closed(0.0, 2.0))] = MpcSettings::DEFAULT.sigma,
        /// The planner's noise seed.
        mpc_seed: u64 ["–", None] = MpcSettings::DEFAULT.seed,
        /// The planner samples only when the plain LQR is predicted to fall within twice the horizon.
        mpc_screen: bool ["–", None] = MpcSettings::DEFAULT.screen,
        /// The planner's horizon for mpc_rescue_time after a push is felt (the rider off its
        /// screen's prediction); 0: mpc_horizon.
        mpc_rescue_horizon: usize ["steps", Some(Bound::closed(0.0, 1000.0))] = MpcSettings::DEFAULT.rescue_horizon,
        /// The planner's candidate plans per step after a push is felt; 0: mpc_samples.
        mpc_rescue_samples: usize ["–", Some(Bound::closed(0.0, 4096.0))] = MpcSettings::DEFAULT.rescue_samples,
        /// How long after a push is felt the planner plans with its rescue budget; 0: never.
        mpc_rescue_time: f64 ["s", Some(Bound::closed(0.0, 1000.0))] = MpcSettings::DEFAULT.rescue_time,
        /// The planner knows the episode's future: its rollouts apply the pushes to come and
        /// follow the reference speed's changes to come (for the suite's ceiling; no rider knows them).
        mpc_clairvoyant: bool ["–", None] = MpcSettings::DEFAULT.clairvoyant,
        /// The feedback the planner's plans are residuals on: "trim_lqr", "orbit_lqr" (cruise's
        /// default: the trim LQR does not ride its speeds) or "by_speed" (the trim LQR below
        /// 2.5 rad/s, the orbit LQR from there on).
        mpc_nominal: MpcNominal ["–", None] = MpcSettings::DEFAULT.nominal,
        /// The orbit LQR's firmness (`controller = "orbit_lqr"`, and the planner's nominal):
        /// its Bryson torque scales times this; larger is firmer feedback. The paper task's
        /// default is 4 (10π rad/s is ridden only so: docs/results.md).
        orbit_torque_scale: f64 ["–", Some(Bound::closed(0.1, 100.0))] = OrbitTuning::DEFAULT.torque_scale,
        /// Riders of different bodies (`bodies.rs`): null makes every rider the batch's
        /// parameter set; {"height": [lo, hi], "mass": [lo, hi]} (m, kg; optional height_step,
        /// mass_step) draws each episode's body uniformly on that grid, its parameters from
        /// Params::from_body with the batch's own overrides kept.
        #[serde(deserialize_with = "optional_ranges")]
        bodies: Option<BodyRanges> ["–", None] = None,
        /// Put each rider's height and mass in the observation (a block after the base entries
        /// and any activations; needs bodies). Off by default: a policy that must infer the
        /// body is the harder benchmark.
        observe_body: bool ["–", None] = false,

        /// Smallest impulse of a push (`env/push.rs`), drawn uniformly in [push_impulse_min,
        /// push_impulse_max] per push.
        push_impulse_min: f64 ["N·s", Some(Bound::closed(0.0, MAX_PUSH_IMPULSE))] = 0.0,
        /// Largest impulse of a push; 0 (the default but for task "push") means no pushes.
        push_impulse_max: f64 ["N·s", Some(Bound::closed(0.0, MAX_PUSH_IMPULSE))] = 0.0,
        /// Length of a push: a constant horizontal force on the upper body's centre of mass for
        /// this long (a whole number of control periods), impulse / push_duration newtons.
        push_duration: f64 ["s", Some(Bound::above(0.0, 10.0))] = 0.1,
        /// Earliest start of the first push.
        push_start: f64 ["s", Some(Bound::closed(0.0, MAX_TIME_LIMIT))] = 1.0,
        /// Mean time between push starts: the first starts push_start + u · push_interval, each
        /// next (½ + u) · push_interval after it, u uniform in [0, 1) per push; 0 gives one push,
        /// exactly at push_start. Starts fall on the control steps.
        push_interval: f64 ["s", Some(Bound::closed(0.0, MAX_TIME_LIMIT))] = 2.0,
        /// Which way pushes act: "both" (forward or backward, even odds per push), "forward"
        /// (from behind, along the travel) or "backward".
        push_direction: PushDirection ["–", None] = PushDirection::Both,

        /// How the reference speed changes during an episode (`env/speed_profile.rs`): "none"
        /// (the default but for task "track"), "steps" (jumps to another grid speed), "ramps"
        /// (there at speed_ramp_rate) or "both" (even odds per change). The observation's
        /// omega_ref, speed and wheel errors follow the changed reference; no preview.
        speed_profile: SpeedProfile ["–", None] = SpeedProfile::None,
        /// Mean time between speed changes: each starts (½ + u) · speed_change_interval after the
        /// previous one is complete (after reset for the first), u uniform in [0, 1); the target is
        /// uniform over the grid's other speeds.
        speed_change_interval: f64 ["s", Some(Bound::above(0.0, MAX_TIME_LIMIT))] = 3.0,
        /// Acceleration of a ramp: one grid step (speed_step) every speed_step / speed_ramp_rate
        /// seconds (whole control steps, at least one).
        speed_ramp_rate: f64 ["m/s²", Some(Bound::above(0.0, 100.0))] = 0.25,
    }
}
