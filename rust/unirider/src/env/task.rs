//! Tasks: named presets of the reset distribution, the reference speed, the episode limits
//! and the reward weights, all in one serde-overridable [`EnvConfig`].

use serde::{Deserialize, Deserializer, Serialize};

use crate::control::kind::ControllerKind;
use crate::control::mpc::{MpcNominal, MpcSettings};
use crate::env::actuator::Actuator;
use crate::env::bodies::{optional_ranges, BodyRanges};
use crate::error::{Error, Result};
use crate::physics::episode_end::Limits;
use crate::physics::params::Params;
use crate::physics::pedal_rule::PedalMode;
use crate::schema::{Bound, Kind, Setting, SettingValue};

crate::named_enum! {
    /// The tasks of the environment. Serialised as its name.
    pub enum Task ("task") {
        /// Stay upright with the wheel near rest (reference speed 0).
        Balance = "balance",
        /// Ride at a reference speed drawn per episode (default 0.5–1.5 m/s).
        Ride = "ride",
        /// The paper's run: wheel speed 10π rad/s (spec §8.1, §8.3).
        Paper = "paper",
        /// Ride at human cadences: 2–5 m/s (about 9–22 rad/s of the default wheel), starting on
        /// the periodic orbit of the episode's speed (`control/orbit.rs`).
        Cruise = "cruise",
        /// Ride with pushes: horizontal force pulses on the upper body (`push_*` fields).
        Push = "push",
        /// Follow a reference speed that changes during the episode (`speed_profile`), 0–1.5 m/s.
        Track = "track",
    }
}

/// The `controller` option: null (no controller), or a controller's name; `"none"` is accepted
/// for null (what the option used to be spelled).
fn optional_controller<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<Option<ControllerKind>, D::Error> {
    match Option::<String>::deserialize(d)? {
        None => Ok(None),
        Some(name) if name == "none" => Ok(None),
        Some(name) => ControllerKind::from_name(&name)
            .map(Some)
            .map_err(|e| serde::de::Error::custom(format!("{e}; \"none\" or null for no controller"))),
    }
}

crate::named_enum! {
    /// Where an episode starts. Serialised as its name.
    pub enum Start ("start") {
        /// The trim posture of the episode's speed at a random crank angle, plus noise.
        Trim = "trim",
        /// The paper's literal start: every angle 0, θ̇w = ω_ref, plus noise.
        Upright = "upright",
        /// The periodic orbit of the episode's speed (`control::orbit`, default margins) at a
        /// random step of its revolution, plus noise; the upright term's θs* is then the
        /// orbit's θs at the crank angle instead of the trim's.
        Orbit = "orbit",
    }
}

crate::named_enum! {
    /// Which crossings earn the bonus (`reward.rs`). Serialised as its name.
    pub enum CrossingPay ("crossing_pay") {
        /// The first crossing of each window of `crossing_window` s on the episode clock (v1).
        Window = "window",
        /// Every crossing, at most `crossing_cap` per second (a token bucket of one second; v0).
        Bucket = "bucket",
    }
}

crate::named_enum! {
    /// Which way pushes act (`push_*` fields). Serialised as its name.
    pub enum PushDirection ("push_direction") {
        /// Forward or backward with equal odds, drawn per push.
        Both = "both",
        /// Along the direction of travel (+x), from behind.
        Forward = "forward",
        /// Against the direction of travel.
        Backward = "backward",
    }
}

crate::named_enum! {
    /// How the reference speed changes during an episode (`env/speed_profile.rs`). Serialised
    /// as its name.
    pub enum SpeedProfile ("speed_profile") {
        /// It does not: the episode's speed is drawn at reset and held.
        None = "none",
        /// Jumps to another grid speed.
        Steps = "steps",
        /// Ramps to another grid speed at speed_ramp_rate.
        Ramps = "ramps",
        /// A step or a ramp with even odds per change.
        Both = "both",
    }
}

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
            fn ride() -> EnvConfig {
                EnvConfig { task: Task::Ride, $( $field: $default, )* }
            }

            /// Every field against its declaration (bound, and a mapping's own checks).
            fn check_fields(&self) -> Result<()> {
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
        /// The planner samples only when the warm start is predicted to fall within the horizon.
        mpc_screen: bool ["–", None] = MpcSettings::DEFAULT.screen,
        /// The feedback the planner's plans are residuals on: "trim_lqr" or "orbit_lqr"
        /// (cruise's default: the trim LQR does not ride its speeds).
        mpc_nominal: MpcNominal ["–", None] = MpcSettings::DEFAULT.nominal,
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

impl EnvConfig {
    /// The preset of a task for a parameter set (the paper's speed is 10π rad/s of the wheel).
    pub fn preset(task: Task, params: &Params) -> EnvConfig {
        let ride = EnvConfig {
            task,
            ..EnvConfig::ride()
        };
        match task {
            Task::Ride => ride,
            Task::Balance => EnvConfig {
                speed_min: 0.0,
                speed_max: 0.0,
                ..ride
            },
            Task::Push => EnvConfig {
                push_impulse_min: PUSH_IMPULSE[0],
                push_impulse_max: PUSH_IMPULSE[1],
                ..ride
            },
            Task::Track => EnvConfig {
                speed_min: 0.0,
                speed_max: 1.5,
                speed_profile: SpeedProfile::Both,
                ..ride
            },
            Task::Paper => {
                let speed = 10.0 * std::f64::consts::PI * params.r_w;
                EnvConfig {
                    speed_min: speed,
                    speed_max: speed,
                    noise_theta_w_dot: 0.0,
                    ..ride
                }
            }
            // Seven grid speeds, one orbit each (under a second apiece, cached per process).
            Task::Cruise => EnvConfig {
                speed_min: 2.0,
                speed_max: 5.0,
                speed_step: 0.5,
                start: Start::Orbit,
                mpc_nominal: MpcNominal::OrbitLqr,
                ..ride
            },
        }
    }

    /// The preset of `task` with the fields of a JSON object replaced (unknown names refused).
    pub fn with_overrides(task: Task, params: &Params, overrides: &serde_json::Value) -> Result<EnvConfig> {
        let mut value = serde_json::to_value(EnvConfig::preset(task, params)).expect("EnvConfig serialises");
        let fields = value.as_object_mut().expect("EnvConfig is a JSON object");
        if let Some(map) = overrides.as_object() {
            for (key, v) in map {
                if key == "task" {
                    return Err(Error::Input(
                        "give the task as its own argument, not as an override".into(),
                    ));
                }
                let Some(setting) = CONFIG_FIELDS.iter().find(|f| f.name == key) else {
                    let mut known: Vec<&str> = CONFIG_FIELDS.iter().map(|f| f.name).collect();
                    known.sort_unstable();
                    return Err(Error::Input(format!(
                        "unknown environment option {key:?} (known: {})",
                        known.join(", ")
                    )));
                };
                setting.check_json(v)?;
                fields.insert(key.clone(), v.clone());
            }
        } else if !overrides.is_null() {
            return Err(Error::Input("environment overrides must be a mapping".into()));
        }
        let cfg: EnvConfig =
            serde_json::from_value(value).map_err(|e| Error::Input(format!("environment option: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("EnvConfig serialises")
    }

    /// The episode-end limits.
    pub fn limits(&self) -> Limits {
        Limits {
            theta_s: self.theta_s_limit,
            theta_b: self.theta_b_limit,
            reach: self.reach_limit,
        }
    }

    /// The planner's settings: its own from the `mpc_*` fields, the rules of this episode
    /// (pedal rule, control and physics steps, episode-end limits) from the rest.
    pub fn mpc_settings(&self) -> MpcSettings {
        MpcSettings {
            horizon: self.mpc_horizon,
            samples: self.mpc_samples,
            sigma: self.mpc_sigma,
            seed: self.mpc_seed,
            screen: self.mpc_screen,
            nominal: self.mpc_nominal,
            control_period: self.control_period,
            physics_dt: self.physics_dt,
            pedal_mode: self.pedal_mode,
            limits: self.limits(),
            ..MpcSettings::DEFAULT
        }
    }

    /// Physics sub-steps per control step.
    pub fn substeps(&self) -> usize {
        (self.control_period / self.physics_dt).round() as usize
    }

    /// Control steps per episode before truncation.
    pub fn max_steps(&self) -> u64 {
        (self.time_limit / self.control_period - 1e-9).ceil().max(1.0) as u64
    }

    /// The reference wheel speeds of the grid (rad/s), ascending.
    pub fn omega_grid(&self, params: &Params) -> Vec<f64> {
        self.speed_grid().into_iter().map(|v| v / params.r_w).collect()
    }

    /// The reference ground speeds of the grid (m/s), ascending.
    pub fn speed_grid(&self) -> Vec<f64> {
        if self.speed_max == self.speed_min {
            return vec![self.speed_min];
        }
        let n = ((self.speed_max - self.speed_min) / self.speed_step + 1e-9).floor() as usize;
        (0..=n).map(|i| self.speed_min + i as f64 * self.speed_step).collect()
    }

    /// Control steps between the grid moves of a ramp.
    pub fn ramp_steps(&self) -> u64 {
        (self.speed_step / self.speed_ramp_rate / self.control_period)
            .round()
            .max(1.0) as u64
    }

    /// Every field against its declaration, then the rules that tie fields together.
    pub fn validate(&self) -> Result<()> {
        self.check_fields()?;
        let bad = |msg: String| Err(Error::Input(msg));
        let ratio = self.control_period / self.physics_dt;
        if ratio > MAX_SUBSTEPS {
            return bad(format!(
                "control_period / physics_dt = {} / {} = {ratio:.3e} sub-steps per control step: at most \
                 {MAX_SUBSTEPS:.0} (raise physics_dt to >= {:e} s)",
                self.control_period,
                self.physics_dt,
                self.control_period / MAX_SUBSTEPS
            ));
        }
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
            return bad(format!(
                "control_period = {} must be a whole multiple of physics_dt = {}",
                self.control_period, self.physics_dt
            ));
        }
        // The reward is paid once per control step: a shorter window would pay every crossing,
        // as one control period does, and its index would leave the counter's range.
        if self.crossing_window < self.control_period {
            return bad(format!(
                "crossing_window = {:?} s must be at least control_period = {:?} s (a step pays at most one \
                 crossing: crossing_window = control_period pays every one)",
                self.crossing_window, self.control_period
            ));
        }
        if self.speed_min > self.speed_max {
            return bad(format!(
                "speed_min = {} must be <= speed_max = {}",
                self.speed_min, self.speed_max
            ));
        }
        if self.speed_max > self.speed_min {
            if self.speed_step <= 0.0 {
                return bad(format!(
                    "speed_step = {} must be > 0 when speed_min < speed_max (trims are cached per grid speed)",
                    self.speed_step
                ));
            }
            let n = (self.speed_max - self.speed_min) / self.speed_step;
            if n > 1000.0 {
                return bad(format!(
                    "the speed grid has {n:.0} points: raise speed_step = {}",
                    self.speed_step
                ));
            }
            // The grid is speed_min + k · speed_step: a step that does not divide the range
            // would never draw speed_max.
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                let last = ((self.speed_min + n.floor() * self.speed_step) * 1e6).round() / 1e6;
                return bad(format!(
                    "speed_step = {} must divide speed_max − speed_min = {}: the grid would end at {last} m/s, \
                     never reaching speed_max = {} (use a step of ({} − {}) / k)",
                    self.speed_step,
                    self.speed_max - self.speed_min,
                    self.speed_max,
                    self.speed_max,
                    self.speed_min
                ));
            }
        }
        // A changing reference changes to another grid speed: a grid of one speed never changes.
        if self.speed_profile != SpeedProfile::None && self.speed_max == self.speed_min {
            return bad(format!(
                "speed_profile = {:?} changes the reference to another speed of the grid, but the grid has \
                 one speed (speed_min = speed_max = {} m/s): widen it or set speed_profile \"none\"",
                self.speed_profile.name(),
                self.speed_min
            ));
        }
        // The trim LQR's gains are a discrete design for its own hold period: at another control
        // period they would be wrong, not just detuned. The MPC plans around the trim LQR. The
        // orbit LQR's gains are designed for the orbit's steps, within 5 % of 10 ms.
        if let Some(kind @ (ControllerKind::TrimLqr | ControllerKind::Mpc | ControllerKind::OrbitLqr)) = self.controller
        {
            if (self.control_period - crate::control::trim_lqr::CONTROL_PERIOD).abs() > 1e-12 {
                return bad(format!(
                    "controller {:?} is designed for control_period = {} s, got {}",
                    kind.name(),
                    crate::control::trim_lqr::CONTROL_PERIOD,
                    self.control_period
                ));
            }
        }
        // The planner's knots must fit its horizon (checked where the planner runs, so that a
        // config without it is never refused for a planner field it does not use).
        if self.controller == Some(ControllerKind::Mpc) {
            self.mpc_settings().validate()?;
        }
        self.check_pushes()?;
        if self.observe_body && self.bodies.is_none() {
            return bad(
                "observe_body needs bodies (the riders' heights and masses): give config bodies, e.g. \
                 {\"height\": 1.7, \"mass\": 60}"
                    .into(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid() {
        let p = Params::default();
        for task in Task::ALL {
            let cfg = EnvConfig::preset(task, &p);
            cfg.validate().unwrap();
            assert_eq!(cfg.substeps(), 5);
            assert_eq!(cfg.max_steps(), 1000);
        }
        let grid = EnvConfig::preset(Task::Ride, &p).speed_grid();
        assert_eq!(grid.len(), 21);
        assert!((grid[20] - 1.5).abs() < 1e-12);
        let paper = EnvConfig::preset(Task::Paper, &p).omega_grid(&p);
        assert!((paper[0] - 10.0 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn overrides_are_checked() {
        let p = Params::default();
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        let cfg =
            EnvConfig::with_overrides(Task::Ride, &p, &json(r#"{"w_effort": 0.5, "controller": "trim_lqr"}"#)).unwrap();
        assert_eq!(cfg.w_effort, 0.5);
        assert_eq!(cfg.controller, Some(ControllerKind::TrimLqr));
        let err = |s: &str| {
            EnvConfig::with_overrides(Task::Ride, &p, &json(s))
                .unwrap_err()
                .to_string()
        };
        assert!(err(r#"{"w_efort": 1}"#).contains("w_efort"));
        assert!(err(r#"{"physics_dt": 0.003}"#).contains("whole multiple"));
        assert!(err(r#"{"speed_step": 0}"#).contains("speed_step"));
        assert!(err(r#"{"controller": "pid"}"#).contains("pid"));
    }

    #[test]
    fn pedal_mode_is_an_environment_option() {
        let p = Params::default();
        assert_eq!(EnvConfig::preset(Task::Ride, &p).pedal_mode, PedalMode::Project);
        for mode in PedalMode::ALL {
            let o = serde_json::json!({"pedal_mode": mode.name()});
            let cfg = EnvConfig::with_overrides(Task::Paper, &p, &o).unwrap();
            assert_eq!(cfg.pedal_mode, mode);
            assert_eq!(cfg.to_json()["pedal_mode"], serde_json::json!(mode.name()));
        }
        let e = EnvConfig::with_overrides(Task::Ride, &p, &serde_json::json!({"pedal_mode": "glue"}))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("\"glue\"") && e.contains("\"project\", \"clip\" or \"free\""),
            "{e}"
        );
    }

    #[test]
    fn no_controller_is_null_and_none_is_still_read() {
        let p = Params::default();
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        let preset = EnvConfig::preset(Task::Ride, &p);
        assert_eq!(preset.controller, None);
        assert_eq!(preset.to_json()["controller"], serde_json::Value::Null);
        for none in [r#"{"controller": null}"#, r#"{"controller": "none"}"#, "{}"] {
            let cfg = EnvConfig::with_overrides(Task::Ride, &p, &json(none)).unwrap();
            assert_eq!(cfg, preset, "{none}");
        }
        for kind in ControllerKind::ALL {
            let cfg =
                EnvConfig::with_overrides(Task::Ride, &p, &serde_json::json!({"controller": kind.name()})).unwrap();
            assert_eq!(cfg.controller, Some(kind));
            assert_eq!(cfg.to_json()["controller"], serde_json::json!(kind.name()));
            // The effective configuration reads back as itself (Batch pickles through it).
            let back: EnvConfig = serde_json::from_value(cfg.to_json()).unwrap();
            assert_eq!(back, cfg);
        }
        let e = EnvConfig::with_overrides(Task::Ride, &p, &json(r#"{"controller": "TrimLqr"}"#))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("\"TrimLqr\"")
                && e.contains("\"trim_lqr\", \"split_lqr\", \"mpc\" or \"orbit_lqr\"")
                && e.contains("\"none\""),
            "{e}"
        );
    }

    #[test]
    fn configs_that_would_run_for_ever_are_refused() {
        let p = Params::default();
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        let err = |s: &str| {
            EnvConfig::with_overrides(Task::Ride, &p, &json(s))
                .unwrap_err()
                .to_string()
        };
        // 2⁶⁴ − 1 sub-steps per step before the bound.
        assert!(err(r#"{"physics_dt": 1e-300}"#).contains("at most 10000"));
        assert!(err(r#"{"control_period": 1, "physics_dt": 1e-6}"#).contains("sub-steps per control step"));
        assert!(err(r#"{"time_limit": 1e300}"#).contains("time_limit"));
        assert!(err(r#"{"w_crossing": 1e308}"#).contains("w_crossing"));
        // The bound itself is allowed.
        let cfg =
            EnvConfig::with_overrides(Task::Ride, &p, &json(r#"{"control_period": 0.1, "physics_dt": 1e-5}"#)).unwrap();
        assert_eq!(cfg.substeps(), 10_000);
    }
    #[test]
    fn the_declaration_names_every_field_and_each_refuses_a_wrong_type_or_bound_alike() {
        let p = Params::default();
        let mut keys: Vec<String> = EnvConfig::preset(Task::Ride, &p)
            .to_json()
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        keys.retain(|k| k != "task");
        let mut names: Vec<String> = CONFIG_FIELDS.iter().map(|f| f.name.to_string()).collect();
        keys.sort();
        names.sort();
        assert_eq!(keys, names);
        let refused = |field: &str, v: serde_json::Value| {
            let o = serde_json::json!({ field: v.clone() });
            let e = EnvConfig::with_overrides(Task::Ride, &p, &o)
                .expect_err(&format!("{field} = {v}"))
                .to_string();
            assert!(e.contains(&format!("{field} = {v}")) && e.contains("must be"), "{e}");
        };
        for f in CONFIG_FIELDS {
            match f.kind {
                Kind::Bool => refused(f.name, serde_json::json!(1)),
                _ => refused(f.name, serde_json::json!(true)),
            }
            if let Some(b) = f.bound {
                if b.lo.is_finite() {
                    refused(f.name, serde_json::json!(b.lo - 1.0));
                }
                if b.hi.is_finite() {
                    refused(f.name, serde_json::json!(b.hi * 2.0 + 1.0));
                }
            }
            if f.kind == Kind::Int {
                refused(f.name, serde_json::json!(8.5));
            }
        }
    }

    #[test]
    fn the_crossing_window_is_at_least_one_control_period() {
        let p = Params::default();
        let e = EnvConfig::with_overrides(Task::Ride, &p, &serde_json::json!({"crossing_window": 1e-20}))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("crossing_window = 1e-20 s must be at least control_period = 0.01 s"),
            "{e}"
        );
        let cfg = EnvConfig::with_overrides(Task::Ride, &p, &serde_json::json!({"crossing_window": 0.01})).unwrap();
        assert_eq!(cfg.crossing_window, cfg.control_period);
    }
}
