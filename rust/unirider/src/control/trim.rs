//! Push-only trims (spec §8.2 step 1) and their periodic table over the crank circle.

use crate::error::Result;
use crate::kinematics::NQ;
use crate::model::Model;

/// A trim at wheel speed ω and crank angle θw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trim {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub tau: [f64; 3],
    pub qdd: [f64; NQ],
    pub pedal_forces: [f64; 2],
    pub f_saddle: f64,
    /// q̈ = 0 holds with both pedal forces ≥ the margin; false in the dead windows.
    pub exact: bool,
}

pub fn solve_trim(model: &Model, omega: f64, theta_w: f64) -> Result<Trim> {
    let _ = (model, omega, theta_w);
    todo!("control work")
}

/// Trims at n equally spaced crank angles, interpolated periodically in θw.
#[derive(Clone, Debug)]
pub struct TrimTable {
    pub omega: f64,
    pub trims: Vec<Trim>,
}

impl TrimTable {
    pub fn new(model: &Model, omega: f64, n: usize) -> Result<TrimTable> {
        let _ = (model, omega, n);
        todo!("control work")
    }
    /// The trim posture/torques at crank angle θw (any real θw; periodic interpolation).
    pub fn at(&self, theta_w: f64) -> Trim {
        let _ = theta_w;
        todo!("control work")
    }
}
