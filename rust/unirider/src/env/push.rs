//! Pushes (task `push`): pulses of a constant horizontal force on the upper body's centre of
//! mass, at times, directions and impulses drawn per rider from its own random stream. The
//! force enters the dynamics as `Dᵀ f` on the generalized forces ([`crate::physics::dynamics::Dynamics::push`]).
//!
//! One push is drawn at a time, when the previous one ends (three uniforms each: its start, its
//! impulse, its direction), so that a rider's draws depend only on its seed and its episode's
//! clock, and episodes without pushes draw nothing.

use serde::{Deserialize, Serialize};

use crate::env::task::{EnvConfig, PushDirection, MAX_PUSH_IMPULSE};
use crate::error::{Error, Result};

/// One push: a constant force for `steps` control steps from control step `start` (the step
/// that takes the clock from `start` to `start + 1` is the first pushed).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Push {
    pub start: u64,
    pub steps: u64,
    /// N, along +x (forward, the direction of travel).
    pub force: f64,
}

impl Push {
    /// The push after `previous` (None at reset: the episode's first push), from three draws of
    /// `uniform` in [0, 1): the start's jitter, the impulse's and the direction's. None when the
    /// configuration gives no further push (no pushes: then nothing is drawn; or the one push of
    /// `push_interval = 0` has been).
    pub fn draw(cfg: &EnvConfig, previous: Option<&Push>, mut uniform: impl FnMut() -> f64) -> Option<Push> {
        if !cfg.pushes() {
            return None;
        }
        let u = [0; 3].map(|_| uniform());
        let t = match previous {
            None if cfg.push_interval == 0.0 => cfg.push_start,
            None => cfg.push_start + u[0] * cfg.push_interval,
            Some(_) if cfg.push_interval == 0.0 => return None,
            Some(p) => p.start as f64 * cfg.control_period + (0.5 + u[0]) * cfg.push_interval,
        };
        let start = (t / cfg.control_period).round() as u64;
        let steps = cfg.push_steps();
        // Pushes do not overlap: push_interval >= 2 push_duration (`EnvConfig::validate`).
        let start = previous.map_or(start, |p| start.max(p.start + p.steps));
        let impulse = cfg.push_impulse_min + u[1] * (cfg.push_impulse_max - cfg.push_impulse_min);
        let sign = match cfg.push_direction {
            PushDirection::Forward => 1.0,
            PushDirection::Backward => -1.0,
            PushDirection::Both if u[2] < 0.5 => 1.0,
            PushDirection::Both => -1.0,
        };
        Some(Push {
            start,
            steps,
            force: sign * impulse / (steps as f64 * cfg.control_period),
        })
    }

    /// The force during the control step from `step` to `step + 1` (0 outside the push).
    pub fn force_at(&self, step: u64) -> f64 {
        if (self.start..self.start + self.steps).contains(&step) {
            self.force
        } else {
            0.0
        }
    }

    /// The push is over once the clock has reached `step`.
    pub fn is_over(&self, step: u64) -> bool {
        step >= self.start + self.steps
    }

    /// A push given from outside the episode's draws (a user's, on the live page): `impulse`
    /// N·s (+ forward) held over the configuration's `push_duration` from control step `start`.
    /// Refuses an impulse that is not finite or beyond the push fields' bound.
    pub fn given(cfg: &EnvConfig, start: u64, impulse: f64) -> Result<Push> {
        if !impulse.is_finite() || impulse.abs() > MAX_PUSH_IMPULSE {
            return Err(Error::Input(format!(
                "push impulse = {impulse} N·s must be finite and at most {MAX_PUSH_IMPULSE} N·s in size"
            )));
        }
        let steps = cfg.push_steps();
        Ok(Push {
            start,
            steps,
            force: impulse / (steps as f64 * cfg.control_period),
        })
    }

    /// Could have come from [`Push::draw`] or [`Push::given`] (for restored snapshots).
    pub fn is_valid(&self, cfg: &EnvConfig) -> bool {
        let largest = MAX_PUSH_IMPULSE / (cfg.push_steps() as f64 * cfg.control_period);
        self.steps == cfg.push_steps() && self.force.is_finite() && self.force.abs() <= largest * (1.0 + 1e-12)
    }
}

/// The push fields' rules: whether there are pushes, how long one is, and how the fields tie
/// together (checked by `EnvConfig::validate`).
impl EnvConfig {
    /// Whether episodes have pushes.
    pub fn pushes(&self) -> bool {
        self.push_impulse_max > 0.0
    }

    /// Control steps of one push.
    pub fn push_steps(&self) -> u64 {
        (self.push_duration / self.control_period).round().max(1.0) as u64
    }

    /// The push fields' rules among themselves and with the control period and the episode's
    /// length: all but the impulses' order only when there are pushes (`pushes`), so that a
    /// config without pushes is never refused for a push field it does not use.
    pub(crate) fn check_pushes(&self) -> Result<()> {
        let bad = |msg: String| Err(Error::Input(msg));
        if self.push_impulse_min > self.push_impulse_max {
            return bad(format!(
                "push_impulse_min = {} must be <= push_impulse_max = {}",
                self.push_impulse_min, self.push_impulse_max
            ));
        }
        if !self.pushes() {
            return Ok(());
        }
        if self.push_start >= self.time_limit {
            return bad(format!(
                "push_start = {} s must be before time_limit = {} s: no episode would be pushed (lower \
                 push_start, or set push_impulse_max = 0 for no pushes)",
                self.push_start, self.time_limit
            ));
        }
        let ratio = self.push_duration / self.control_period;
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
            return bad(format!(
                "push_duration = {} s must be a whole multiple of control_period = {} s (a push is held for \
                 whole control steps)",
                self.push_duration, self.control_period
            ));
        }
        if self.push_interval > 0.0 && self.push_interval < 2.0 * self.push_duration {
            return bad(format!(
                "push_interval = {} s must be 0 (one push) or at least 2 · push_duration = {} s (pushes \
                 (½ + u) · push_interval apart must not overlap)",
                self.push_interval,
                2.0 * self.push_duration
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::task::Task;
    use crate::physics::params::Params;

    /// The uniforms of a draw, in order.
    fn draws(u: [f64; 3]) -> impl FnMut() -> f64 {
        let mut next = u.into_iter();
        move || next.next().expect("three draws")
    }

    fn config(overrides: serde_json::Value) -> EnvConfig {
        EnvConfig::with_overrides(Task::Push, &Params::default(), &overrides).unwrap()
    }

    #[test]
    fn a_push_holds_its_impulse_over_whole_control_steps() {
        let cfg =
            config(serde_json::json!({"push_impulse_min": 10, "push_impulse_max": 10, "push_direction": "backward"}));
        let p = Push::draw(&cfg, None, draws([0.0, 0.3, 0.9])).unwrap();
        assert_eq!((p.start, p.steps), (100, 10));
        let impulse: f64 = (0..1000).map(|k| p.force_at(k) * cfg.control_period).sum();
        assert!((impulse + 10.0).abs() < 1e-12, "{impulse}");
        assert!(!p.is_over(109) && p.is_over(110));
    }

    #[test]
    fn pushes_follow_at_the_mean_interval_and_never_overlap() {
        let cfg = config(serde_json::json!({}));
        let first = Push::draw(&cfg, None, draws([0.999, 0.5, 0.2])).unwrap();
        assert_eq!(first.start, 300);
        assert!(first.force > 0.0);
        let next = Push::draw(&cfg, Some(&first), draws([0.0, 0.5, 0.7])).unwrap();
        assert_eq!(next.start, 400);
        assert!(next.force < 0.0);
        let one = config(serde_json::json!({"push_interval": 0, "push_start": 2.0}));
        let only = Push::draw(&one, None, draws([0.7, 0.0, 0.0])).unwrap();
        assert_eq!(only.start, 200);
        assert_eq!(Push::draw(&one, Some(&only), draws([0.0; 3])), None);
        assert_eq!(
            Push::draw(
                &EnvConfig::preset(Task::Ride, &Params::default()),
                None,
                draws([0.0; 3])
            ),
            None
        );
    }

    #[test]
    fn push_fields_that_contradict_each_other_are_refused() {
        let p = Params::default();
        let err = |o: serde_json::Value| EnvConfig::with_overrides(Task::Push, &p, &o).unwrap_err().to_string();
        assert!(err(serde_json::json!({"push_impulse_min": 30})).contains("push_impulse_min = 30 must be <="));
        assert!(err(serde_json::json!({"push_duration": 0.015})).contains("whole multiple of control_period"));
        assert!(err(serde_json::json!({"push_interval": 0.1})).contains("push_interval = 0.1 s must be 0"));
        assert!(err(serde_json::json!({"push_direction": "up"})).contains("\"both\", \"forward\" or \"backward\""));
    }
}
