//! Tasks: named presets of the reset distribution, the reference speed, the episode limits
//! and the reward weights, all in one serde-overridable [`EnvConfig`].
//!
//! Here: the tasks and the named options, the presets and the overrides. The configuration's
//! one declaration is `task/config.rs`; the rules that tie its fields together,
//! `task/rules.rs`.

use serde::{Deserialize, Deserializer};

use crate::control::kind::ControllerKind;
use crate::control::mpc::{MpcNominal, MpcSettings};
use crate::control::orbit_lqr::OrbitTuning;
use crate::error::{Error, Result};
use crate::physics::episode_end::Limits;
use crate::physics::params::Params;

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

mod config;
mod rules;

pub use config::{
    EnvConfig, CONFIG_FIELDS, MAX_PHYSICS_DT, MAX_PUSH_IMPULSE, MAX_SPEED, MAX_SUBSTEPS, MAX_TIME_LIMIT, MAX_WEIGHT,
    PUSH_IMPULSE,
};

/// The paper task's `orbit_torque_scale`, chosen on validation episodes from the 10π orbit with
/// the task's start noise and 250 N·m thighs (docs/results.md, "The paper's rider, robustly").
pub const PAPER_ORBIT_TORQUE_SCALE: f64 = 4.0;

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
                    // The orbit LQR rides 10π only with firmer feedback (`OrbitTuning`).
                    orbit_torque_scale: PAPER_ORBIT_TORQUE_SCALE,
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
            rescue_horizon: self.mpc_rescue_horizon,
            rescue_samples: self.mpc_rescue_samples,
            rescue_time: self.mpc_rescue_time,
            clairvoyant: self.mpc_clairvoyant,
            nominal: self.mpc_nominal,
            orbit: OrbitTuning {
                torque_scale: self.orbit_torque_scale,
            },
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::pedal_rule::PedalMode;
    use crate::schema::Kind;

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
            // The muscle LQR rides only muscles (tests/muscles.rs: refused without).
            let actuator = if kind == ControllerKind::MuscleLqr {
                "muscle"
            } else {
                "direct"
            };
            let overrides = serde_json::json!({"controller": kind.name(), "actuator": actuator});
            let cfg = EnvConfig::with_overrides(Task::Ride, &p, &overrides).unwrap();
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
                && e.contains("\"trim_lqr\", \"split_lqr\", \"mpc\", \"orbit_lqr\" or \"muscle_lqr\"")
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
