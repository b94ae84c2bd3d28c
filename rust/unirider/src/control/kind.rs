//! Which baseline controller: the one enum of their names, used by the environment (its
//! `controller` option), by the policies on observations and by the binding (`baseline_actions`,
//! `unirider._core.CONTROLLERS`). Names are parsed here and nowhere else; serde goes through
//! [`ControllerKind::from_name`] too.

use serde::{Deserialize, Serialize};

use super::mpc::{Mpc, MpcSettings};
use super::orbit_lqr::OrbitLqr;
use super::split_lqr::SplitLqr;
use super::trim_lqr::TrimLqr;
use super::Controller;
use crate::error::{Error, Result};
use crate::model::Model;

/// The two baselines of spec §8 and the planner. "No controller" is `Option::None` where one is optional (the
/// environment's configuration).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum ControllerKind {
    /// The trim-scheduled LQR with push-only allocation (spec §8.2): "trim_lqr".
    TrimLqr,
    /// The paper's split LQR (spec §8.1): "split_lqr".
    SplitLqr,
    /// Predictive sampling around the trim LQR ([`super::mpc`]): "mpc".
    Mpc,
    /// The periodic LQR around the orbit at the reference speed ([`super::orbit_lqr`]): "orbit_lqr".
    OrbitLqr,
}

impl ControllerKind {
    /// Every baseline, in the order of [`ControllerKind::NAMES`].
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::TrimLqr,
        ControllerKind::SplitLqr,
        ControllerKind::Mpc,
        ControllerKind::OrbitLqr,
    ];
    /// Their names (Python: `unirider._core.CONTROLLERS`).
    pub const NAMES: [&'static str; 4] = [
        ControllerKind::TrimLqr.name(),
        ControllerKind::SplitLqr.name(),
        ControllerKind::Mpc.name(),
        ControllerKind::OrbitLqr.name(),
    ];

    pub const fn name(self) -> &'static str {
        match self {
            ControllerKind::TrimLqr => "trim_lqr",
            ControllerKind::SplitLqr => "split_lqr",
            ControllerKind::Mpc => "mpc",
            ControllerKind::OrbitLqr => "orbit_lqr",
        }
    }

    /// The baseline of a name; the message lists the names.
    pub fn from_name(name: &str) -> Result<ControllerKind> {
        Self::ALL.into_iter().find(|k| k.name() == name).ok_or_else(|| {
            let known: Vec<String> = Self::NAMES.iter().map(|n| format!("{n:?}")).collect();
            Error::Input(format!(
                "unknown baseline controller {name:?} (use {})",
                known.join(" or ")
            ))
        })
    }

    /// A fresh controller of this kind for reference speed ω (gains from the shared cache;
    /// the MPC with these settings, which only it reads).
    pub fn controller(self, model: &Model, omega: f64, mpc: &MpcSettings) -> Result<Box<dyn Controller>> {
        Ok(match self {
            ControllerKind::SplitLqr => Box::new(SplitLqr::new(model, omega)?),
            ControllerKind::TrimLqr => Box::new(TrimLqr::new(model, omega)?),
            ControllerKind::Mpc => Box::new(Mpc::new(model, omega, *mpc)?),
            ControllerKind::OrbitLqr => Box::new(OrbitLqr::new(model, omega)?),
        })
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl TryFrom<String> for ControllerKind {
    type Error = Error;
    fn try_from(name: String) -> Result<ControllerKind> {
        ControllerKind::from_name(&name)
    }
}

impl From<ControllerKind> for &'static str {
    fn from(kind: ControllerKind) -> &'static str {
        kind.name()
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
        assert_eq!(ControllerKind::NAMES, ["trim_lqr", "split_lqr", "mpc", "orbit_lqr"]);
        for bad in ["none", "TrimLqr", "TRIM_LQR", "lqr", ""] {
            let e = ControllerKind::from_name(bad).unwrap_err().to_string();
            assert!(
                e.contains(&format!("{bad:?}"))
                    && e.contains("\"trim_lqr\" or \"split_lqr\" or \"mpc\" or \"orbit_lqr\""),
                "{e}"
            );
            assert!(serde_json::from_value::<ControllerKind>(serde_json::json!(bad)).is_err());
        }
    }
}
