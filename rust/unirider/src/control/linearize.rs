//! Exact linearization of the full model (8 states [q, q̇], 3 torques) and ZOH discretization.
//!
//! `ẋ = f(x, τ)` with `x = [q, q̇]`, `f = [q̇, q̈(q, q̇, τ)]` (eq. 27). Its Jacobians come from
//! one evaluation of the dynamics on [`Jet`]s seeded on the 4 + 4 + 3 inputs (the kinematics
//! inside nest a second jet level for D and Ḋq̇), so they are exact to round-off; finite
//! differences appear only in the tests, as a check.

use nalgebra::{SMatrix, SVector};

use crate::error::{check_finite, Error, Result};
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::jet::Jet;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;

/// Number of states `[q, q̇]`.
pub const NS: usize = 2 * NQ;
/// Seeds of the derivative jet: q (4), q̇ (4), τ (3).
const SEEDS: usize = NS + NU;

pub type StateMatrix = SMatrix<f64, NS, NS>;
pub type InputMatrix = SMatrix<f64, NS, NU>;

/// `ẋ ≈ A (x − x0) + B (τ − τ0)` about (x0, τ0), and `f(x0, τ0)` itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearization {
    pub a: StateMatrix,
    pub b: InputMatrix,
    /// `[q̇0, q̈0]`: zero only at an equilibrium.
    pub rate: SVector<f64, NS>,
}

/// A = ∂[q̇; q̈]/∂[q, q̇], B = ∂[q̇; q̈]/∂τ at (q, q̇, τ), by forward-mode differentiation.
pub fn linearize(model: &Model, q: [f64; NQ], qd: [f64; NQ], tau: [f64; NU]) -> Result<Linearization> {
    check_finite("q", &q)?;
    check_finite("qd", &qd)?;
    check_finite("tau", &tau)?;
    type J = Jet<SEEDS, f64>;
    let qj: [J; NQ] = std::array::from_fn(|i| J::variable(q[i], i, 0.0));
    let qdj: [J; NQ] = std::array::from_fn(|i| J::variable(qd[i], NQ + i, 0.0));
    let tauj: [J; NU] = std::array::from_fn(|u| J::variable(tau[u], NS + u, 0.0));
    let dy = Dynamics::new(&model.params, model.mass(), qj, qdj)?;
    let qdd = dy.qdd(&tauj);
    let mut a = StateMatrix::zeros();
    let mut b = InputMatrix::zeros();
    let mut rate = SVector::<f64, NS>::zeros();
    for i in 0..NQ {
        a[(i, NQ + i)] = 1.0;
        rate[i] = qd[i];
        rate[NQ + i] = qdd[i].v;
        for j in 0..NS {
            a[(NQ + i, j)] = qdd[i].g[j];
        }
        for u in 0..NU {
            b[(NQ + i, u)] = qdd[i].g[NS + u];
        }
    }
    if !(a.iter().chain(b.iter()).chain(rate.iter()).all(|v| v.is_finite())) {
        return Err(Error::State(format!(
            "the linearization at q = {q:?}, q̇ = {qd:?} is not finite"
        )));
    }
    Ok(Linearization { a, b, rate })
}

/// Zero-order-hold discretization with period `ts`: `Ad = e^{A ts}`, `Bd = ∫₀^ts e^{As} ds B`,
/// both read off the exponential of the augmented matrix `[[A, B], [0, 0]] ts` (Van Loan),
/// which nalgebra computes by scaling and squaring with Padé approximants (Higham 2005).
pub fn zoh<const N: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, M>,
    ts: f64,
) -> Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(Error::Input(format!(
            "sample period ts = {ts} must be positive and finite"
        )));
    }
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return Err(Error::Input("zoh: A and B must be finite".into()));
    }
    let mut aug = nalgebra::DMatrix::<f64>::zeros(N + M, N + M);
    aug.view_mut((0, 0), (N, N)).copy_from(&(a * ts));
    aug.view_mut((0, N), (N, M)).copy_from(&(b * ts));
    let e = aug.exp();
    if !e.iter().all(|v| v.is_finite()) {
        return Err(Error::Input(format!("zoh: exp([A B; 0 0]·Ts) overflows for Ts = {ts}")));
    }
    Ok((
        e.fixed_view::<N, N>(0, 0).into_owned(),
        e.fixed_view::<N, M>(0, N).into_owned(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    #[test]
    fn jacobians_match_central_differences() {
        let model = Model::new(Params::default()).unwrap();
        let (q, qd, tau) = ([0.7, -0.04, 0.02, 0.05], [4.0, 0.3, -0.2, 0.4], [3.0, 5.0, -2.0]);
        let lin = linearize(&model, q, qd, tau).unwrap();
        let h = 1e-6;
        let qdd = |q: [f64; 4], qd: [f64; 4], tau: [f64; 3]| model.accelerations(q, qd, tau).unwrap();
        let plain = qdd(q, qd, tau);
        for i in 0..NQ {
            assert!((lin.rate[NQ + i] - plain[i]).abs() < 1e-12 * (1.0 + plain[i].abs()));
        }
        for j in 0..NS + NU {
            let shifted = |s: f64| {
                let (mut q, mut qd, mut tau) = (q, qd, tau);
                match j {
                    0..4 => q[j] += s,
                    4..8 => qd[j - 4] += s,
                    _ => tau[j - 8] += s,
                }
                qdd(q, qd, tau)
            };
            let (p, m) = (shifted(h), shifted(-h));
            for i in 0..NQ {
                let fd = (p[i] - m[i]) / (2.0 * h);
                let exact = if j < NS {
                    lin.a[(NQ + i, j)]
                } else {
                    lin.b[(NQ + i, j - NS)]
                };
                assert!(
                    (exact - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "∂q̈{i}/∂x{j}: {exact} vs {fd}"
                );
            }
        }
    }

    #[test]
    fn zoh_of_a_double_integrator_is_exact() {
        // ẍ = u: Ad = [[1, T], [0, 1]], Bd = [T²/2, T].
        let a = SMatrix::<f64, 2, 2>::new(0.0, 1.0, 0.0, 0.0);
        let b = SMatrix::<f64, 2, 1>::new(0.0, 1.0);
        let (ad, bd) = zoh(&a, &b, 0.1).unwrap();
        assert!((ad - SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 1.0)).norm() < 1e-15);
        assert!((bd - SMatrix::<f64, 2, 1>::new(0.005, 0.1)).norm() < 1e-15);
        // ẋ = −x + u: Ad = e^{−T}, Bd = 1 − e^{−T}.
        let (ad, bd) = zoh(&SMatrix::<f64, 1, 1>::new(-1.0), &SMatrix::<f64, 1, 1>::new(1.0), 0.3).unwrap();
        assert!((ad[0] - (-0.3f64).exp()).abs() < 1e-15 && (bd[0] - (1.0 - (-0.3f64).exp())).abs() < 1e-15);
        assert!(zoh(&a, &b, 0.0).is_err());
    }
}
