//! Exact 3-variable QPs by active-set enumeration: the push-only torque allocation
//! (spec §8.2 step 5) and the environment's "project" pedal mode (spec §6).

use crate::pedals::PedalAffine;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Allocation {
    pub tau: [f64; 3],
    /// Both pedal constraints and the bounds hold (to round-off).
    pub feasible: bool,
    /// How far the pedal constraints are violated at the answer (N, ≥ 0; 0 when feasible).
    pub violation: f64,
}

/// min (τ − target)ᵀ H (τ − target)  s.t.  P0 + Gτ ≥ min_force (both feet), |τ_i| ≤ tau_max_i.
/// When no τ satisfies both, returns the bounded τ minimising the pedal violation (then the
/// closest to target among those), with feasible = false.
pub fn push_only(hessian: &[[f64; 3]; 3], target: &[f64; 3], pedals: &PedalAffine, min_force: f64, tau_max: &[f64; 3]) -> Allocation {
    let _ = (hessian, target, pedals, min_force, tau_max);
    todo!("control work")
}
