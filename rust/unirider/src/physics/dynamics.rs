//! Equations of motion by the Projection Method (spec §4, paper eqs. 8, 26–27, 31):
//! `Mq q̈ = Dᵀh − DᵀMḊq̇` with `Mq = DᵀMD`, and the constraint reaction `Cᵀλ`.

use crate::error::Result;
use crate::physics::jet::{Jet, Real};
use crate::physics::kinematics::{coordinates, idx, jet_frame, Angles, Kinematics, NQ, NX};
use crate::physics::params::Params;

/// Number of actuators: τ = (τb, τtL, τtR).
pub const NU: usize = 3;

/// Where each actuator acts in x (paper eq. 8): τb on θb, τt on its thigh, all reacted on θh.
fn actuated_coordinate(u: usize) -> usize {
    match u {
        0 => idx::TH_B,
        k => idx::leg(k - 1) + idx::TH_T,
    }
}

/// The applied generalized forces h of eq. 8 for torques τ: gravity on every y, wheel–saddle
/// friction, the actuators and their reaction on the hip.
#[inline(always)]
pub fn applied_forces<S: Real>(p: &Params, mass: &[f64; NX], qd: &[S; NQ], tau: &[S; NU]) -> [S; NX] {
    let mut h = [S::zero(); NX];
    let friction = (qd[idx::TH_W] - qd[idx::TH_S]) * p.C_ws;
    h[idx::TH_W] = -friction;
    h[idx::TH_S] = friction;
    for y in HEIGHTS {
        h[y] = S::cst(-mass[y] * p.g);
    }
    for (u, &t) in tau.iter().enumerate() {
        let i = actuated_coordinate(u);
        h[i] = h[i] + t;
        h[idx::TH_H] = h[idx::TH_H] - t;
    }
    h
}

/// The coordinates of x that are heights y (gravity acts on them).
pub const HEIGHTS: [usize; 10] = [5, 7, 9, 11, 13, 16, 19, 22, 25, 28];

/// Everything of eq. 27 at one state that does not depend on τ.
#[derive(Clone, Copy, Debug)]
pub struct Dynamics<S: Real> {
    pub kin: Kinematics<S>,
    /// `Mq = DᵀMD` (the paper's `M_IA`).
    pub mq: [[S; NQ]; NQ],
    /// `Dᵀh − DᵀMḊq̇` at τ = 0: gravity, friction and velocity terms.
    pub bias: [S; NQ],
    /// `DᵀB`: the generalized force of each unit torque (columns τb, τtL, τtR).
    pub actuation: [[S; NU]; NQ],
    chol: [[S; NQ]; NQ],
}

impl<S: Real> Dynamics<S> {
    #[inline(always)]
    pub fn new(p: &Params, mass: &[f64; NX], q: [S; NQ], qd: [S; NQ]) -> Result<Self> {
        Self::with_angles(p, mass, q, qd, Angles::Values)
    }

    /// [`Dynamics::new`] with the leg angles' values as `angles` asks (the rest bit for bit).
    #[inline(always)]
    pub(crate) fn with_angles(p: &Params, mass: &[f64; NX], q: [S; NQ], qd: [S; NQ], angles: Angles) -> Result<Self> {
        // Read in place: moving the frame of jets out of its Result is a copy of kilobytes.
        let frame = jet_frame(p, q, qd, angles);
        let jf = match &frame {
            Ok(jf) => jf,
            Err(_) => return frame.map(|_| unreachable!()),
        };
        let jx = coordinates(jf);
        let Projection { mq, bias, actuation } = project(p, mass, &qd, &jx);
        Ok(Dynamics {
            kin: Kinematics::from_jets(jf, &jx),
            mq,
            bias,
            actuation,
            chol: cholesky(&mq),
        })
    }

    /// Rider `i`'s dynamics out of lanes: the same numbers as its own scalar evaluation.
    pub fn lane(&self, i: usize) -> Dynamics<f64> {
        let m = |v: S| v.lane(i);
        let matrix = |a: &[[S; NQ]; NQ]| a.map(|row| row.map(m));
        Dynamics {
            kin: self.kin.map(m),
            mq: matrix(&self.mq),
            bias: self.bias.map(m),
            actuation: self.actuation.map(|row| row.map(m)),
            chol: matrix(&self.chol),
        }
    }

    /// Adds a horizontal force F (N, along +x, the direction of travel) on the upper body's
    /// centre of mass to the generalized forces: the Projection Method takes an external force in
    /// the unconstrained coordinates directly, as `Dᵀ f` with f = F on x_b (eq. 27). Everything
    /// computed from this [`Dynamics`] afterwards (q̈, the pedal and saddle forces, the pedal
    /// rule's P0) then includes the push.
    pub fn push(&mut self, force: S) {
        self.bias = pushed(self.bias, &self.kin.d[idx::X_B], force);
    }

    /// Solves `Mq y = rhs`.
    #[inline(always)]
    pub fn solve(&self, rhs: [S; NQ]) -> [S; NQ] {
        cholesky_solve(&self.chol, rhs)
    }

    /// The right side of eq. 27 for torques τ.
    #[inline(always)]
    pub fn generalized_force(&self, tau: &[S; NU]) -> [S; NQ] {
        generalized_force(&self.bias, &self.actuation, tau)
    }

    /// q̈ for torques τ applied as given (eq. 27).
    #[inline(always)]
    pub fn qdd(&self, tau: &[S; NU]) -> [S; NQ] {
        self.solve(self.generalized_force(tau))
    }

    /// `∂q̈/∂τ` (4×3): q̈ is affine in τ, `q̈ = q̈(0) + A τ`.
    #[inline(always)]
    pub fn qdd_per_torque(&self) -> [[S; NU]; NQ] {
        let mut a = [[S::zero(); NU]; NQ];
        for u in 0..NU {
            let col = self.solve(std::array::from_fn(|r| self.actuation[r][u]));
            for r in 0..NQ {
                a[r][u] = col[r];
            }
        }
        a
    }

    /// Acceleration of coordinate i of x: `(D q̈ + Ḋq̇)_i`.
    #[inline(always)]
    pub fn coordinate_acceleration(&self, i: usize, qdd: &[S; NQ]) -> S {
        let mut a = self.kin.dd_qd[i];
        for j in 0..NQ {
            a = a + self.kin.d[i][j] * qdd[j];
        }
        a
    }

    /// The net constraint reaction on every unconstrained coordinate (eq. 31, in its
    /// equivalent form `Cᵀλ = M(Dq̈ + Ḋq̇) − h`, spec §4).
    pub fn constraint_forces(
        &self,
        p: &Params,
        mass: &[f64; NX],
        qd: &[S; NQ],
        qdd: &[S; NQ],
        tau: &[S; NU],
    ) -> [S; NX] {
        let h = applied_forces(p, mass, qd, tau);
        std::array::from_fn(|i| self.coordinate_acceleration(i, qdd) * mass[i] - h[i])
    }
}

/// The rows of x below q that the projection sums: all but the feet's θp (a copy of θc).
const PROJECTED_ROWS: [usize; NX - NQ - 2] = {
    let mut rows = [0; NX - NQ - 2];
    let (mut i, mut n) = (NQ, 0);
    while i < NX {
        if !(i >= idx::leg(0) && (i - idx::leg(0)) % (idx::leg(1) - idx::leg(0)) == idx::TH_P) {
            rows[n] = i;
            n += 1;
        }
        i += 1;
    }
    rows
};

/// The τ-independent parts of eq. 27 projected onto q.
struct Projection<S> {
    mq: [[S; NQ]; NQ],
    bias: [S; NQ],
    actuation: [[S; NU]; NQ],
}

/// `Mq = DᵀMD`, `Dᵀh − DᵀMḊq̇` at τ = 0 and `DᵀB` from the jets of x (gradient rows D, second
/// derivatives Ḋq̇).
#[inline(always)]
fn project<S: Real>(p: &Params, mass: &[f64; NX], qd: &[S; NQ], jx: &[Jet<NQ, S>; NX]) -> Projection<S> {
    let h0 = applied_forces(p, mass, qd, &[S::zero(); NU]);
    let mut mq = [[S::zero(); NQ]; NQ];
    let mut bias = [S::zero(); NQ];
    // The first four rows of D are the identity (x starts with q itself).
    for a in 0..NQ {
        mq[a][a] = S::cst(mass[a]);
        bias[a] = h0[a];
    }
    // The foot turns with the shank (eqs. 16, 18): θp has θc's row of D and Ḋq̇ and no applied
    // force, so its inertia joins θc's and its row is left out of the sums.
    let mut m = *mass;
    for k in 0..2 {
        m[idx::leg(k) + idx::TH_C] += m[idx::leg(k) + idx::TH_P];
    }
    for i in PROJECTED_ROWS {
        let (xi, m) = (&jx[i], m[i]);
        let di = xi.g;
        let force = h0[i] - xi.h * m;
        for a in 0..NQ {
            let mda = di[a] * m;
            for b in a..NQ {
                mq[a][b] = mq[a][b] + mda * di[b];
            }
            bias[a] = bias[a] + di[a] * force;
        }
    }
    for a in 0..NQ {
        for b in 0..a {
            mq[a][b] = mq[b][a];
        }
    }
    // τ acts on its coordinate and is reacted on θh (eq. 8): rows of D, differenced.
    let actuation =
        std::array::from_fn(|a| std::array::from_fn(|u| jx[actuated_coordinate(u)].g[a] - jx[idx::TH_H].g[a]));
    Projection { mq, bias, actuation }
}

/// The generalized forces plus a horizontal force F on x_b, whose row of D is `d_body`:
/// `bias + D_xbᵀ F`.
#[inline(always)]
fn pushed<S: Real>(bias: [S; NQ], d_body: &[S; NQ], force: S) -> [S; NQ] {
    std::array::from_fn(|a| bias[a] + d_body[a] * force)
}

/// q̈ for torques τ (eq. 27) without the rest of [`Dynamics`]: no plain values of x, no
/// frame of plain numbers, and no leg angles (their `atan2`s enter neither D nor Ḋq̇).
#[inline(always)]
pub fn accelerations<S: Real>(p: &Params, mass: &[f64; NX], q: [S; NQ], qd: [S; NQ], tau: &[S; NU]) -> Result<[S; NQ]> {
    accelerations_pushed(p, mass, q, qd, tau, None)
}

/// [`accelerations`] with a horizontal push F (N) on the upper body's centre of mass
/// ([`Dynamics::push`]); `None` adds nothing (not even a zero, so that no bit changes).
#[inline(always)]
pub(crate) fn accelerations_pushed<S: Real>(
    p: &Params,
    mass: &[f64; NX],
    q: [S; NQ],
    qd: [S; NQ],
    tau: &[S; NU],
    push: Option<S>,
) -> Result<[S; NQ]> {
    let frame = jet_frame(p, q, qd, Angles::RatesOnly);
    let jx = match &frame {
        Ok(jf) => coordinates(jf),
        Err(_) => return frame.map(|_| unreachable!()),
    };
    let Projection {
        mut bias,
        mq,
        actuation,
    } = project(p, mass, &qd, &jx);
    if let Some(force) = push {
        bias = pushed(bias, &jx[idx::X_B].g, force);
    }
    Ok(cholesky_solve(
        &cholesky(&mq),
        generalized_force(&bias, &actuation, tau),
    ))
}

#[inline(always)]
fn generalized_force<S: Real>(bias: &[S; NQ], actuation: &[[S; NU]; NQ], tau: &[S; NU]) -> [S; NQ] {
    std::array::from_fn(|a| {
        let mut f = bias[a];
        for u in 0..NU {
            f = f + actuation[a][u] * tau[u];
        }
        f
    })
}

/// Solves `L Lᵀ y = rhs` for a lower Cholesky factor L.
#[inline(always)]
fn cholesky_solve<S: Real>(l: &[[S; NQ]; NQ], rhs: [S; NQ]) -> [S; NQ] {
    let mut y = rhs;
    for i in 0..NQ {
        for j in 0..i {
            y[i] = y[i] - l[i][j] * y[j];
        }
        y[i] = y[i] / l[i][i];
    }
    for i in (0..NQ).rev() {
        for j in i + 1..NQ {
            y[i] = y[i] - l[j][i] * y[j];
        }
        y[i] = y[i] / l[i][i];
    }
    y
}

/// Lower Cholesky factor of a symmetric positive definite 4×4 matrix.
#[inline(always)]
fn cholesky<S: Real>(m: &[[S; NQ]; NQ]) -> [[S; NQ]; NQ] {
    let mut l = [[S::zero(); NQ]; NQ];
    for i in 0..NQ {
        for j in 0..=i {
            let mut s = m[i][j];
            for k in 0..j {
                s = s - l[i][k] * l[j][k];
            }
            l[i][j] = if i == j { s.sqrt() } else { s / l[j][j] };
        }
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::kinematics::mass_diag;

    #[test]
    fn heights_are_the_y_coordinates() {
        let mut ys = vec![idx::X_W + 1, idx::X_S + 1, idx::X_H + 1, idx::X_B + 1];
        for k in 0..2 {
            for body in [idx::THIGH, idx::SHANK, idx::PEDAL] {
                ys.push(idx::leg(k) + body + 1);
            }
        }
        assert_eq!(ys, HEIGHTS.to_vec());
    }

    #[test]
    fn cholesky_solve_inverts_the_mass_matrix() {
        let p = Params::default();
        let m = mass_diag(&p);
        let dy = Dynamics::new(&p, &m, [0.4, -0.05, 0.1, 0.02], [3.0, 0.1, -0.2, 0.3]).unwrap();
        let rhs = [1.0, -2.0, 0.5, 3.0];
        let y = dy.solve(rhs);
        for a in 0..NQ {
            let back: f64 = (0..NQ).map(|b| dy.mq[a][b] * y[b]).sum();
            assert!((back - rhs[a]).abs() < 1e-10);
        }
    }
}
