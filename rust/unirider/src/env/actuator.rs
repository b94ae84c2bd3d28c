//! How a commanded joint torque becomes the torque the rider's body produces (before the pedal
//! rule): at once (`"direct"`, the paper's idealisation), or through muscle activation dynamics
//! (`"muscle"`).
//!
//! The muscle model is first-order activation dynamics (Zajac 1989, eq. 1; the time constants
//! of Thelen 2003): each joint is driven by an agonist–antagonist pair with activations
//! a⁺, a⁻ ∈ [0, 1] and net torque τ = τmax (a⁺ − a⁻). A command u = τ_cmd / τmax ∈ [−1, 1]
//! excites the agonist by e⁺ = max(u, 0) and the antagonist by e⁻ = max(−u, 0), and each
//! activation follows its excitation,
//!
//!   ȧ = (e − a) / T,   T = T_act where e > a (activating), T_deact otherwise,
//!
//! so a reversal of torque is limited by the slower relaxation of the muscle that was working,
//! not only by the build-up of its antagonist. Held over a physics sub-step, e is constant and
//! the equation is solved exactly: a(t) = e + (a₀ − e) exp(−t / T). The sub-step applies the
//! activation's mean over the sub-step (exact for the held command), so the result does not
//! depend on how finely the control period is sub-stepped to first order.
//!
//! References: F. E. Zajac, "Muscle and tendon: properties, models, scaling, and application to
//! biomechanics and motor control", Critical Reviews in Biomedical Engineering 17(4), 359–411,
//! 1989. D. G. Thelen, "Adjustment of muscle mechanics model parameters to simulate dynamic
//! contractions in older adults", Journal of Biomechanical Engineering 125(1), 70–77, 2003
//! (activation 15 ms, deactivation 50 ms; OpenSim's defaults).

use serde::{Deserialize, Serialize};

use crate::physics::dynamics::NU;

crate::named_enum! {
    /// The `actuator` option. Serialised as its name.
    pub enum Actuator ("actuator") {
        /// The commanded torque is applied at once.
        Direct = "direct",
        /// The commanded torque excites first-order muscle activation dynamics.
        Muscle = "muscle",
    }
}

/// One time constant's exact update over a sub-step of length h: a ← e + (a − e) · decay, and
/// the sub-step mean e + (a − e) · mean.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Relaxation {
    decay: f64,
    mean: f64,
}

impl Relaxation {
    fn new(time_constant: f64, h: f64) -> Relaxation {
        let x = h / time_constant;
        // (1 − e^{−x}) / x, written with exp_m1 so that it stays exact as x → 0.
        Relaxation {
            decay: (-x).exp(),
            mean: -(-x).exp_m1() / x,
        }
    }
}

/// The activation dynamics of one environment, for its physics sub-step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MuscleDynamics {
    activating: Relaxation,
    deactivating: Relaxation,
}

impl MuscleDynamics {
    /// Time constants (s) of activation and deactivation, and the physics sub-step h (s).
    pub fn new(t_act: f64, t_deact: f64, h: f64) -> MuscleDynamics {
        MuscleDynamics {
            activating: Relaxation::new(t_act, h),
            deactivating: Relaxation::new(t_deact, h),
        }
    }

    /// Advances one sub-step under command u ∈ [−1, 1]³ (τ_cmd / τmax); returns the sub-step
    /// mean of the net activation a⁺ − a⁻ per joint (the torque it applies, / τmax).
    pub fn advance(&self, muscles: &mut Muscles, u: &[f64; NU]) -> [f64; NU] {
        std::array::from_fn(|k| {
            let [pos, neg] = &mut muscles.0[k];
            self.relax(pos, u[k].max(0.0)) - self.relax(neg, (-u[k]).max(0.0))
        })
    }

    /// One activation toward its excitation: returns the sub-step mean, leaves the end value.
    fn relax(&self, a: &mut f64, e: f64) -> f64 {
        let r = if e > *a { self.activating } else { self.deactivating };
        let gap = *a - e;
        *a = e + gap * r.decay;
        e + gap * r.mean
    }
}

/// Each joint's (a⁺, a⁻), in the order τb, τtL, τtR.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Muscles(pub [[f64; 2]; NU]);

impl Muscles {
    /// At rest under command u held for ever: the agonist at e⁺, the antagonist at e⁻.
    pub fn steady(u: &[f64; NU]) -> Muscles {
        Muscles(u.map(|v| [v.max(0.0), (-v).max(0.0)]))
    }

    /// Whether these could be activations: finite and in [0, 1].
    pub fn is_valid(&self) -> bool {
        self.0.iter().flatten().all(|a| (0.0..=1.0).contains(a))
    }

    /// The net activation a⁺ − a⁻ per joint.
    pub fn net(&self) -> [f64; NU] {
        self.0.map(|[p, n]| p - n)
    }

    /// The six activations in the observation's order (a⁺, a⁻ per joint).
    pub fn flat(&self) -> [f64; 2 * NU] {
        std::array::from_fn(|i| self.0[i / 2][i % 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 0.002;

    fn run(m: &MuscleDynamics, muscles: &mut Muscles, u: [f64; NU], steps: usize) -> Vec<[f64; NU]> {
        (0..steps).map(|_| m.advance(muscles, &u)).collect()
    }

    #[test]
    fn a_step_command_rises_with_the_activation_time_constant() {
        let m = MuscleDynamics::new(0.015, 0.050, H);
        let mut muscles = Muscles::default();
        run(&m, &mut muscles, [1.0, 0.5, 0.0], 15); // 30 ms = two activation time constants
        let net = muscles.net();
        let expect = 1.0 - (-2.0f64).exp();
        assert!((net[0] - expect).abs() < 1e-12, "{net:?}");
        assert!((net[1] - 0.5 * expect).abs() < 1e-12);
        assert_eq!(net[2], 0.0);
    }

    #[test]
    fn release_is_slower_than_build_up_and_reversal_uses_both() {
        let m = MuscleDynamics::new(0.015, 0.050, H);
        // Release from full activation: the deactivation time constant (50 ms).
        let mut muscles = Muscles::steady(&[1.0; NU]);
        run(&m, &mut muscles, [0.0; NU], 25);
        assert!((muscles.net()[0] - (-1.0f64).exp()).abs() < 1e-12);
        // Reversal +1 → −1: the antagonist builds up at 15 ms while the agonist relaxes at 50 ms,
        // so the net torque crosses zero between the two time constants' half-times.
        let mut muscles = Muscles::steady(&[1.0; NU]);
        let means = run(&m, &mut muscles, [-1.0; NU], 100);
        let zero = means.iter().position(|v| v[0] < 0.0).unwrap() as f64 * H;
        assert!(
            0.015 * 2f64.ln() < zero && zero < 0.050 * 2f64.ln(),
            "zero crossing at {zero} s"
        );
        // After 200 ms the antagonist is fully on; the agonist still holds e^{−200/50}.
        let expect = -(1.0 - (-0.2f64 / 0.015).exp()) + (-0.2f64 / 0.050).exp();
        assert!((muscles.net()[0] - expect).abs() < 1e-12, "{:?}", muscles.net());
    }

    #[test]
    fn the_sub_step_mean_is_exact_and_does_not_depend_on_the_sub_step() {
        // Over 10 ms from rest at u = 1, the mean activation is 1 − T/t (1 − e^{−t/T}).
        let (t, tc): (f64, f64) = (0.010, 0.015);
        let exact: f64 = 1.0 - tc / t * (1.0 - (-t / tc).exp());
        for n in [1, 5, 50] {
            let m = MuscleDynamics::new(tc, 0.05, t / n as f64);
            let mut muscles = Muscles::default();
            let mean = run(&m, &mut muscles, [1.0; NU], n).iter().map(|v| v[0]).sum::<f64>() / n as f64;
            assert!((mean - exact).abs() < 1e-12, "{n} sub-steps: {mean} against {exact}");
        }
        // At a vanishing sub-step the mean is the start value (no 0/0).
        let r = Relaxation::new(0.015, 1e-300);
        assert_eq!((r.decay, r.mean), (1.0, 1.0));
    }

    #[test]
    fn activations_stay_in_the_unit_interval() {
        let m = MuscleDynamics::new(0.015, 0.050, H);
        let mut muscles = Muscles::default();
        for i in 0..1000 {
            let u = [
                ((i * 7919) % 13) as f64 / 6.0 - 1.0,
                if i % 2 == 0 { 1.0 } else { -1.0 },
                0.3,
            ];
            m.advance(&mut muscles, &u);
            assert!(muscles.is_valid(), "{muscles:?}");
        }
        assert!(!Muscles([[1.5, 0.0]; NU]).is_valid());
        assert!(!Muscles([[f64::NAN, 0.0]; NU]).is_valid());
    }
}
