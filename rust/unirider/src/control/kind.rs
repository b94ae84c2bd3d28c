//! Which baseline controller: the one enum of their names, used by the environment (its
//! `controller` option), by the policies on observations and by the binding (`baseline_actions`,
//! `unirider._core.CONTROLLERS`). Names are parsed here and nowhere else; serde goes through
//! [`ControllerKind::from_name`] too.

use super::mpc::{Mpc, MpcSettings};
use super::muscle_lqr::{MuscleLag, MuscleLqr};
use super::orbit::{check_speed, OrbitOptions};
use super::orbit_lqr::OrbitLqr;
use super::split_lqr::SplitLqr;
use super::trim_lqr::TrimLqr;
use super::Controller;
use crate::error::Result;
use crate::physics::model::Model;

crate::named_enum! {
    /// The two baselines of spec §8, the orbit LQR and the planner (Python:
    /// `unirider._core.CONTROLLERS`, and `CONTROLLER_ALIASES` for the command lines' older names).
    /// "No controller" is `Option::None` where one is optional (the environment's configuration).
    pub enum ControllerKind ("baseline controller") {
        /// The trim-scheduled LQR with push-only allocation (spec §8.2).
        TrimLqr = "trim_lqr" | "lqr",
        /// The paper's split LQR (spec §8.1).
        SplitLqr = "split_lqr" | "split-lqr",
        /// Predictive sampling around a nominal controller ([`super::mpc`]).
        Mpc = "mpc",
        /// The periodic LQR around the orbit at the reference speed ([`super::orbit_lqr`]).
        OrbitLqr = "orbit_lqr" | "orbit-lqr",
        /// The trim LQR on the state augmented with the muscles' torque, for
        /// `actuator = "muscle"` ([`super::muscle_lqr`]).
        MuscleLqr = "muscle_lqr" | "muscle-lqr",
    }
}

impl ControllerKind {
    /// A fresh controller of this kind for reference speed ω (gains from the shared cache;
    /// the MPC with these settings; the orbit LQR with the firmness the planner's nominal would
    /// have, `mpc.orbit`, one option for both; the muscle LQR for these muscles).
    pub fn controller(
        self,
        model: &Model,
        omega: f64,
        mpc: &MpcSettings,
        muscles: MuscleLag,
    ) -> Result<Box<dyn Controller>> {
        Ok(match self {
            ControllerKind::SplitLqr => Box::new(SplitLqr::new(model, omega)?),
            ControllerKind::TrimLqr => Box::new(TrimLqr::new(model, omega)?),
            ControllerKind::Mpc => Box::new(Mpc::new(model, omega, *mpc)?),
            ControllerKind::OrbitLqr => Box::new(OrbitLqr::tuned(model, omega, &OrbitOptions::default(), mpc.orbit)?),
            ControllerKind::MuscleLqr => Box::new(MuscleLqr::with_lag(model, omega, muscles)?),
        })
    }

    /// What [`ControllerKind::controller`] refuses without building anything: a controller on
    /// an orbit (the orbit LQR, the planner around it) at a speed where no orbit is solved. A
    /// batch checks this for every speed of its grid when it is made, and builds a controller
    /// only when a rider first needs it (`env/shared.rs`).
    pub fn check_speed(self, omega: f64, mpc: &MpcSettings) -> Result<()> {
        let on_orbit = match self {
            ControllerKind::OrbitLqr => true,
            ControllerKind::Mpc => mpc.nominal.needs_orbit(omega),
            ControllerKind::TrimLqr | ControllerKind::SplitLqr | ControllerKind::MuscleLqr => false,
        };
        if on_orbit {
            check_speed(omega)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_the_one_parser_and_serde() {
        for kind in ControllerKind::ALL {
            assert_eq!(ControllerKind::from_name(kind.name()).unwrap(), kind);
            let json = serde_json::to_value(kind).unwrap();
            assert_eq!(json, serde_json::Value::from(kind.name()));
            assert_eq!(serde_json::from_value::<ControllerKind>(json).unwrap(), kind);
        }
        assert_eq!(
            ControllerKind::NAMES,
            ["trim_lqr", "split_lqr", "mpc", "orbit_lqr", "muscle_lqr"]
        );
        for bad in ["none", "TrimLqr", "TRIM_LQR", "trim-lqr", ""] {
            let e = ControllerKind::from_name(bad).unwrap_err().to_string();
            assert!(
                e.contains(&format!("{bad:?}"))
                    && e.contains("\"trim_lqr\", \"split_lqr\", \"mpc\", \"orbit_lqr\" or \"muscle_lqr\""),
                "{e}"
            );
            assert!(serde_json::from_value::<ControllerKind>(serde_json::json!(bad)).is_err());
        }
    }

    #[test]
    fn the_command_lines_older_names_are_aliases() {
        for (alias, kind) in [
            ("lqr", ControllerKind::TrimLqr),
            ("split-lqr", ControllerKind::SplitLqr),
            ("orbit-lqr", ControllerKind::OrbitLqr),
            ("muscle-lqr", ControllerKind::MuscleLqr),
        ] {
            assert_eq!(ControllerKind::from_name(alias).unwrap(), kind);
            let parsed: ControllerKind = serde_json::from_value(serde_json::json!(alias)).unwrap();
            assert_eq!(serde_json::to_value(parsed).unwrap(), kind.name());
        }
    }
}
