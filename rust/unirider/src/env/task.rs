//! Tasks: named presets of the reset distribution, the reference speed, the episode limits
//! and the reward weights, all in one serde-overridable [`EnvConfig`].

use serde::{Deserialize, Deserializer, Serialize};

use crate::control::kind::ControllerKind;
use crate::control::mpc::MpcSettings;
use crate::control::pedal_rule::PedalMode;
use crate::env::actuator::Actuator;
use crate::env::bodies::{optional_ranges, BodyRanges};
use crate::episode_end::Limits;
use crate::error::{Error, Result};
use crate::params::Params;

/// The three tasks of the environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Stay upright with the wheel near rest (reference speed 0).
    Balance,
    /// Ride at a reference speed drawn per episode (default 0.5–1.5 m/s).
    Ride,
    /// The paper's run: wheel speed 10π rad/s (spec §8.1, §8.3).
    Paper,
}

impl Task {
    pub fn from_name(name: &str) -> Result<Task> {
        match name {
            "balance" => Ok(Task::Balance),
            "ride" => Ok(Task::Ride),
            "paper" => Ok(Task::Paper),
            _ => Err(Error::Input(format!(
                "unknown task {name:?} (use \"balance\", \"ride\" or \"paper\")"
            ))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Task::Balance => "balance",
            Task::Ride => "ride",
            Task::Paper => "paper",
        }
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

/// Where an episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Start {
    /// The trim posture of the episode's speed at a random crank angle, plus noise.
    Trim,
    /// The paper's literal start: every angle 0, θ̇w = ω_ref, plus noise.
    Upright,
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

/// Most RK4 sub-steps in one control step: about 20 ms of one core per rider and step, so that
/// no single step outlasts a Ctrl-C by long (`physics_dt = 1e-300` would otherwise loop for ever).
pub const MAX_SUBSTEPS: f64 = 10_000.0;
/// Longest episode (s): 10⁸ control steps at the default period, far beyond any training run.
pub const MAX_TIME_LIMIT: f64 = 1e6;
/// Largest reward weight: with every term O(1), the reward stays finite and meaningful.
pub const MAX_WEIGHT: f64 = 1e6;

/// Everything that defines an episode, besides the model parameters. A task is a preset of
/// these fields; any field can be overridden by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub task: Task,
    /// Seconds between actions (the torque command is held in between).
    pub control_period: f64,
    /// RK4 step (s); the control period must be a whole number of them.
    pub physics_dt: f64,
    /// Episodes are truncated at this time (s).
    pub time_limit: f64,

    /// Reference ground speed r_w ω_ref (m/s), uniform in [speed_min, speed_max] on a grid of
    /// step speed_step (the trims and controllers are cached per grid speed).
    pub speed_min: f64,
    pub speed_max: f64,
    pub speed_step: f64,

    pub start: Start,
    /// Crank angles per trim table (periodic interpolation in between).
    pub trim_points: usize,
    /// Half-widths of the uniform perturbations added to the start posture and rates.
    pub noise_theta_s: f64,
    pub noise_phi: f64,
    pub noise_theta_b: f64,
    pub noise_theta_w_dot: f64,
    pub noise_theta_s_dot: f64,
    pub noise_phi_dot: f64,
    pub noise_theta_b_dot: f64,

    /// Termination: |θs| (rad), |θb| (rad), leg span |J − x_p| / (l_c + l_t).
    pub theta_s_limit: f64,
    pub theta_b_limit: f64,
    pub reach_limit: f64,

    /// MBP/CP crossing hysteresis (m, spec §5).
    pub crossing_epsilon: f64,
    /// Which crossings earn the bonus (`reward.rs`): one per `crossing_window` seconds of the
    /// episode clock ("window", from v1), or at most `crossing_cap` per second ("bucket", v0).
    pub crossing_pay: CrossingPay,
    pub crossing_window: f64,
    /// At most this many crossings per second earn the bonus under "bucket" (a token bucket of
    /// one second).
    pub crossing_cap: f64,

    /// Reward weights (see `reward.rs` and the README).
    pub w_upright: f64,
    pub upright_theta_s_scale: f64,
    pub upright_theta_b_scale: f64,
    pub w_speed: f64,
    pub speed_scale: f64,
    pub w_crossing: f64,
    pub w_effort: f64,
    pub w_action_rate: f64,
    /// Weight of the action rate's absolute value (first order in a dither's amplitude, so
    /// that no small dither is free).
    pub w_action_rate_abs: f64,
    pub w_violation: f64,
    /// Weight of the torque the pedal rule removes (sub-step mean, units of τmax): asking a foot
    /// to pull is effort for nothing, and a dither whose pulling half is cut off would
    /// otherwise act as a free bias.
    pub w_pull: f64,

    /// How the command becomes the body's torque (`actuator.rs`): "direct" or "muscle"
    /// (first-order activation dynamics with these time constants, s).
    pub actuator: Actuator,
    pub muscle_activation_time: f64,
    pub muscle_deactivation_time: f64,

    /// How a commanded torque becomes the applied one at every physics sub-step, "feet only
    /// push" (spec §6): "project" (default), "clip" (the paper's τt ≥ 0) or "free". An
    /// environment rule, so here and not in the model parameters.
    pub pedal_mode: PedalMode,
    /// A feedback controller run inside the batch, the action then a residual on its command
    /// (serialised as its name; None, the default, is null, and `"none"` is read as None).
    #[serde(deserialize_with = "optional_controller")]
    pub controller: Option<ControllerKind>,
    /// The planner's settings for `controller = "mpc"` (control/mpc.rs): control steps planned
    /// ahead, candidate plans per step, noise (units of τmax) and its seed.
    pub mpc_horizon: usize,
    pub mpc_samples: usize,
    pub mpc_sigma: f64,
    pub mpc_seed: u64,
    /// Sample only when the warm start is predicted to fall within the horizon.
    pub mpc_screen: bool,
    /// Riders of different bodies (`bodies.rs`): null (the default) makes every rider the
    /// batch's parameter set; `{"height": [lo, hi], "mass": [lo, hi]}` (m, kg; optional
    /// `height_step`, `mass_step`) draws each episode's body uniformly on that grid, its
    /// parameters from `Params::from_body` with the batch's own overrides kept.
    #[serde(default, deserialize_with = "optional_ranges")]
    pub bodies: Option<BodyRanges>,
    /// Put each rider's height and mass in the observation (a block after the base entries and
    /// any activations; needs `bodies`). Off by default: a policy that must infer the body is
    /// the harder benchmark.
    #[serde(default)]
    pub observe_body: bool,
}

impl EnvConfig {
    /// The preset of a task for a parameter set (the paper's speed is 10π rad/s of the wheel).
    pub fn preset(task: Task, params: &Params) -> EnvConfig {
        let ride = EnvConfig {
            task,
            control_period: 0.01,
            physics_dt: 0.002,
            time_limit: 10.0,
            speed_min: 0.5,
            speed_max: 1.5,
            speed_step: 0.05,
            start: Start::Trim,
            trim_points: 72,
            noise_theta_s: 0.02,
            noise_phi: 0.1,
            noise_theta_b: 0.05,
            noise_theta_w_dot: 0.5,
            noise_theta_s_dot: 0.1,
            noise_phi_dot: 0.2,
            noise_theta_b_dot: 0.2,
            theta_s_limit: 0.5,
            theta_b_limit: 0.8,
            reach_limit: 0.99,
            crossing_epsilon: 0.002,
            crossing_pay: CrossingPay::Window,
            crossing_window: 0.5,
            crossing_cap: 6.0,
            w_upright: 1.0,
            upright_theta_s_scale: 0.05,
            upright_theta_b_scale: 0.1,
            w_speed: 0.5,
            speed_scale: 0.25,
            w_crossing: 2.0,
            w_effort: 0.2,
            w_action_rate: 0.2,
            w_action_rate_abs: 3.0,
            w_violation: 1.0,
            w_pull: 2.0,
            actuator: Actuator::Direct,
            muscle_activation_time: 0.015,
            muscle_deactivation_time: 0.050,
            pedal_mode: PedalMode::Project,
            controller: None,
            mpc_horizon: MpcSettings::DEFAULT.horizon,
            mpc_samples: MpcSettings::DEFAULT.samples,
            mpc_sigma: MpcSettings::DEFAULT.sigma,
            mpc_seed: MpcSettings::DEFAULT.seed,
            mpc_screen: MpcSettings::DEFAULT.screen,
            bodies: None,
            observe_body: false,
        };
        match task {
            Task::Ride => ride,
            Task::Balance => EnvConfig {
                speed_min: 0.0,
                speed_max: 0.0,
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
                if !fields.contains_key(key) {
                    let mut known: Vec<&str> = fields.keys().map(|k| k.as_str()).collect();
                    known.sort_unstable();
                    return Err(Error::Input(format!(
                        "unknown environment option {key:?} (known: {})",
                        known.join(", ")
                    )));
                }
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

    pub fn validate(&self) -> Result<()> {
        let bad = |msg: String| Err(Error::Input(msg));
        let positive = [
            ("control_period", self.control_period),
            ("physics_dt", self.physics_dt),
            ("time_limit", self.time_limit),
            ("theta_s_limit", self.theta_s_limit),
            ("theta_b_limit", self.theta_b_limit),
            ("reach_limit", self.reach_limit),
            ("crossing_epsilon", self.crossing_epsilon),
            ("upright_theta_s_scale", self.upright_theta_s_scale),
            ("upright_theta_b_scale", self.upright_theta_b_scale),
            ("speed_scale", self.speed_scale),
            ("crossing_window", self.crossing_window),
            ("muscle_activation_time", self.muscle_activation_time),
            ("muscle_deactivation_time", self.muscle_deactivation_time),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v} must be a positive finite number"));
            }
        }
        let weights = [
            ("w_upright", self.w_upright),
            ("w_speed", self.w_speed),
            ("w_crossing", self.w_crossing),
            ("w_effort", self.w_effort),
            ("w_action_rate", self.w_action_rate),
            ("w_action_rate_abs", self.w_action_rate_abs),
            ("w_violation", self.w_violation),
            ("w_pull", self.w_pull),
        ];
        let non_negative = [
            ("noise_theta_s", self.noise_theta_s),
            ("noise_phi", self.noise_phi),
            ("noise_theta_b", self.noise_theta_b),
            ("noise_theta_w_dot", self.noise_theta_w_dot),
            ("noise_theta_s_dot", self.noise_theta_s_dot),
            ("noise_phi_dot", self.noise_phi_dot),
            ("noise_theta_b_dot", self.noise_theta_b_dot),
            ("crossing_cap", self.crossing_cap),
            ("speed_step", self.speed_step),
        ];
        for (name, v) in non_negative.into_iter().chain(weights) {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} = {v} must be finite and >= 0"));
            }
        }
        for (name, v) in weights {
            if v > MAX_WEIGHT {
                return bad(format!("{name} = {v} must be <= {MAX_WEIGHT:e}"));
            }
        }
        for (name, v) in [
            ("muscle_activation_time", self.muscle_activation_time),
            ("muscle_deactivation_time", self.muscle_deactivation_time),
        ] {
            // Below a microsecond the dynamics are direct actuation; above 10 s no muscle.
            if !(1e-6..=10.0).contains(&v) {
                return bad(format!("{name} = {v} s must be in [1e-6, 10] s"));
            }
        }
        if self.crossing_window > MAX_TIME_LIMIT {
            return bad(format!(
                "crossing_window = {} s must be <= {MAX_TIME_LIMIT:e} s",
                self.crossing_window
            ));
        }
        if self.time_limit > MAX_TIME_LIMIT {
            return bad(format!(
                "time_limit = {} s must be <= {MAX_TIME_LIMIT:e} s",
                self.time_limit
            ));
        }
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
        if !(self.speed_min.is_finite() && self.speed_max.is_finite() && self.speed_min <= self.speed_max) {
            return bad(format!(
                "speed_min = {} must be <= speed_max = {} (both finite)",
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
        }
        // The trim LQR's gains are a discrete design for its own hold period: at another control
        // period they would be wrong, not just detuned.
        // The MPC plans around the trim LQR: the same holds for it.
        // The orbit LQR's gains are designed for the orbit's steps, within 5 % of 10 ms.
        if let Some(kind @ (ControllerKind::TrimLqr | ControllerKind::Mpc | ControllerKind::OrbitLqr)) = self.controller {
            if (self.control_period - crate::control::trim_lqr::CONTROL_PERIOD).abs() > 1e-12 {
                return bad(format!(
                    "controller {:?} is designed for control_period = {} s, got {}",
                    kind.name(),
                    crate::control::trim_lqr::CONTROL_PERIOD,
                    self.control_period
                ));
            }
        }
        self.mpc_settings().validate()?;
        if let Some(bodies) = &self.bodies {
            bodies.validate()?;
        }
        if self.observe_body && self.bodies.is_none() {
            return bad(
                "observe_body needs bodies (the riders' heights and masses): give config bodies, e.g. \
                 {\"height\": 1.7, \"mass\": 60}"
                    .into(),
            );
        }
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
            return bad(format!(
                "control_period = {} must be a whole multiple of physics_dt = {}",
                self.control_period, self.physics_dt
            ));
        }
        if self.physics_dt > 0.01 {
            return bad(format!(
                "physics_dt = {} s is too coarse for RK4 on this model (use <= 0.01 s)",
                self.physics_dt
            ));
        }
        if self.reach_limit >= 1.0 {
            return bad(format!(
                "reach_limit = {} must be < 1 (the legs are singular at full reach)",
                self.reach_limit
            ));
        }
        if !(4..=10_000).contains(&self.trim_points) {
            return bad(format!("trim_points = {} must be in 4..=10000", self.trim_points));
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
        for task in [Task::Balance, Task::Ride, Task::Paper] {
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
            e.contains("\"TrimLqr\"") && e.contains("\"trim_lqr\" or \"split_lqr\"") && e.contains("\"none\""),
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
}
