//! The rules that tie an [`EnvConfig`]'s fields together, checked once each field has passed
//! its own declaration: the steps, the speed grid, the controller, the pushes and the body.

use super::config::MAX_SUBSTEPS;
use super::{EnvConfig, SpeedProfile};
use crate::control::kind::ControllerKind;
use crate::env::actuator::Actuator;
use crate::error::{Error, Result};

/// The refusal of `observe_body` without `bodies`.
const NO_BODIES: &str = "observe_body needs bodies (the riders' heights and masses): give config bodies, e.g. \
                         {\"height\": 1.7, \"mass\": 60}";

fn bad(msg: String) -> Result<()> {
    Err(Error::Input(msg))
}

impl EnvConfig {
    /// Every field against its declaration, then the rules that tie fields together.
    pub fn validate(&self) -> Result<()> {
        self.check_fields()?;
        self.check_steps()?;
        self.check_speed_grid()?;
        self.check_controller()?;
        self.check_pushes()?;
        if self.observe_body && self.bodies.is_none() {
            return bad(NO_BODIES.into());
        }
        Ok(())
    }

    /// A whole number of physics steps per control step, not too many, and a crossing window
    /// of at least one control step.
    fn check_steps(&self) -> Result<()> {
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
        Ok(())
    }

    /// A speed grid that reaches speed_max in at most 1000 steps, and more than one speed for
    /// a changing reference.
    fn check_speed_grid(&self) -> Result<()> {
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
        Ok(())
    }

    /// The controller's own period, and the planner's settings where the planner runs.
    fn check_controller(&self) -> Result<()> {
        // The trim LQR's gains are a discrete design for its own hold period: at another control
        // period they would be wrong, not just detuned. The MPC plans around the trim LQR. The
        // orbit LQR's gains are designed for the orbit's steps, within 5 % of 10 ms. The muscle
        // LQR's are the trim LQR's design on the augmented state, and invert the muscles over 10 ms.
        if let Some(
            kind @ (ControllerKind::TrimLqr
            | ControllerKind::Mpc
            | ControllerKind::OrbitLqr
            | ControllerKind::MuscleLqr),
        ) = self.controller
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
        // The muscle LQR commands muscles and reads their activations.
        if self.controller == Some(ControllerKind::MuscleLqr) && self.actuator != Actuator::Muscle {
            return bad(format!(
                "controller \"muscle_lqr\" commands muscles and reads their activations, but actuator = {:?}: \
                 set actuator = \"muscle\", or ride direct torques with \"trim_lqr\"",
                self.actuator.name()
            ));
        }
        // The planner's knots must fit its horizon (checked where the planner runs, so that a
        // config without it is never refused for a planner field it does not use).
        if self.controller == Some(ControllerKind::Mpc) {
            self.mpc_settings().validate()?;
        }
        Ok(())
    }
}
