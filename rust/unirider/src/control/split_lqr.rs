//! The paper's split LQR (spec §8.1), implemented literally.
//!
//! Two linear models at the upright position, each with a continuous-time LQR gain (CARE):
//! - the unicycle part: the wheel and one rigid frame, the saddle with the whole rider frozen
//!   in the upright posture (q = [π/2, 0, 0, 0]: crank horizontal), rolling on the ground;
//!   state `[θw − θw_ref, θs, θ̇w − ω_ref, θ̇s]`, input u_ws the torque of the legs on the
//!   wheel (its reaction on the frame);
//! - the body part: the upper body as an inverted pendulum about a still hip joint; state
//!   `[θb, θ̇b]`, input τb.
//!
//! `u_ws` goes to the thighs by the leg rule: the leg whose thigh turns with the wheel the way
//! u_ws asks (`b_k = ∂θtk/∂θw` of the sign of u_ws) takes `τt = u_ws / b_k` (the same power
//! into the wheel), the other leg 0, both clipped to [0, τt_max]; where neither qualifies
//! (the dead spot), both are 0.

use std::f64::consts::FRAC_PI_2;
use std::sync::{Arc, LazyLock};

use nalgebra::DMatrix;

use super::riccati::care;
use super::Controller;
use crate::control::cache::{self, Cache, Footprint};
use crate::error::{check_finite, Result};
use crate::physics::kinematics::{idx, kinematics, NQ, V2};
use crate::physics::model::Model;
use crate::physics::observation::Decoded;

/// Q_ws, R_ws, Q_b, R_b of the paper's §V.
pub const Q_WS: [f64; 4] = [1e-5, 1e4, 1e-11, 1.0];
pub const R_WS: f64 = 1.0;
pub const Q_B: [f64; 2] = [1.0, 1e4];
pub const R_B: f64 = 1.0;

/// The two linear models and their gains.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitLqrGains {
    /// ẋ = A x + B u of the unicycle part (4×4, 4×1), row-major.
    pub a_ws: [[f64; 4]; 4],
    pub b_ws: [f64; 4],
    /// u_ws = −K_ws [θw − θw_ref, θs, θ̇w − ω_ref, θ̇s].
    pub k_ws: [f64; 4],
    pub a_b: [[f64; 2]; 2],
    pub b_b: [f64; 2],
    /// τb = −K_b [θb, θ̇b].
    pub k_b: [f64; 2],
}

/// The frozen frame seen from the axle: mass, first moments and inertia about the axle.
struct Frame {
    mass: f64,
    /// Σ m r_x and Σ m r_y of the frame bodies about the axle (r from the wheel centre).
    moment: V2<f64>,
    inertia_about_axle: f64,
}

fn frozen_frame(model: &Model) -> Result<Frame> {
    let p = &model.params;
    let f = model.frame([FRAC_PI_2, 0.0, 0.0, 0.0])?;
    let mut bodies: Vec<(f64, f64, V2<f64>)> =
        vec![(p.m_s, p.J_s, f.saddle), (p.m_h, p.J_h, f.hip), (p.m_b, p.J_b, f.body)];
    for leg in &f.legs {
        bodies.push((p.m_t, p.J_t, leg.thigh));
        bodies.push((p.m_c, p.J_c, leg.shank));
        bodies.push((p.m_p, p.J_p, leg.pedal));
    }
    let mut frame = Frame {
        mass: 0.0,
        moment: V2::new(0.0, 0.0),
        inertia_about_axle: 0.0,
    };
    for (m, j, at) in bodies {
        let r = at - f.wheel;
        frame.mass += m;
        frame.moment = frame.moment + r * m;
        frame.inertia_about_axle += j + m * r.dot(r);
    }
    Ok(frame)
}

impl SplitLqrGains {
    fn build(model: &Model) -> Result<SplitLqrGains> {
        let p = &model.params;
        let fr = frozen_frame(model)?;
        // Wheel (θw) and frame (θs) linearized at θs = 0 (Lagrange): the mass matrix couples
        // the rolling wheel with the frame's first moment; gravity tips the frame by
        // g Σ m r_y θs; friction C_ws acts between them; u turns the wheel against the frame.
        let m11 = p.J_w + (p.m_w + fr.mass) * p.r_w * p.r_w;
        let m12 = p.r_w * fr.moment.y;
        let m22 = fr.inertia_about_axle;
        let det = m11 * m22 - m12 * m12;
        let minv = [[m22 / det, -m12 / det], [-m12 / det, m11 / det]];
        let stiffness = p.g * fr.moment.y;
        let c = p.C_ws;
        // Generalized forces per state (x3 = θ̇w − ω, x4 = θ̇s) and per input.
        let force_w = [0.0, 0.0, -c, c];
        let force_s = [0.0, stiffness, c, -c];
        let input = [1.0, -1.0];
        let mut a_ws = [[0.0; 4]; 4];
        a_ws[0][2] = 1.0;
        a_ws[1][3] = 1.0;
        for j in 0..4 {
            a_ws[2][j] = minv[0][0] * force_w[j] + minv[0][1] * force_s[j];
            a_ws[3][j] = minv[1][0] * force_w[j] + minv[1][1] * force_s[j];
        }
        let b_ws = [
            0.0,
            0.0,
            minv[0][0] * input[0] + minv[0][1] * input[1],
            minv[1][0] * input[0] + minv[1][1] * input[1],
        ];
        // Upper body about a still hip joint: (J_b + m_b r_b²) θ̈b = m_b g r_b θb + τb.
        let jb = p.J_b + p.m_b * p.r_b * p.r_b;
        let a_b = [[0.0, 1.0], [p.m_b * p.g * p.r_b / jb, 0.0]];
        let b_b = [0.0, 1.0 / jb];

        let dm = |rows: usize, cols: usize, v: &[f64]| DMatrix::from_row_slice(rows, cols, v);
        let diag = |v: &[f64]| DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(v));
        let (_, k) = care(
            &dm(4, 4, a_ws.as_flattened()),
            &dm(4, 1, &b_ws),
            &diag(&Q_WS),
            &dm(1, 1, &[R_WS]),
        )?;
        let k_ws = [k[0], k[1], k[2], k[3]];
        let (_, k) = care(
            &dm(2, 2, a_b.as_flattened()),
            &dm(2, 1, &b_b),
            &diag(&Q_B),
            &dm(1, 1, &[R_B]),
        )?;
        Ok(SplitLqrGains {
            a_ws,
            b_ws,
            k_ws,
            a_b,
            b_b,
            k_b: [k[0], k[1]],
        })
    }
}

/// Gains of every parameter set in use.
static GAINS: LazyLock<Cache<SplitLqrGains>> = LazyLock::new(|| Cache::new(16 << 20));

impl Footprint for SplitLqrGains {
    fn bytes(&self) -> usize {
        std::mem::size_of::<SplitLqrGains>()
    }
}

/// The paper's split LQR for reference speed ω. Cloning shares the cached gains.
#[derive(Clone, Debug)]
pub struct SplitLqr {
    gains: Arc<SplitLqrGains>,
    omega: f64,
    theta_w0: f64,
}

impl SplitLqr {
    /// The gains do not depend on ω (the frame is linearized at rest); they are cached per
    /// parameter set.
    pub fn new(model: &Model, omega: f64) -> Result<SplitLqr> {
        check_finite("omega", &[omega])?;
        let gains = GAINS.get_or_build(cache::key(model, &[]), || SplitLqrGains::build(model))?;
        Ok(SplitLqr {
            gains,
            omega,
            theta_w0: 0.0,
        })
    }

    pub fn gains(&self) -> &SplitLqrGains {
        &self.gains
    }

    /// The wheel torque u_ws and τb the two LQRs ask for.
    pub fn command(&self, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> (f64, f64) {
        let k = &self.gains.k_ws;
        let x = [wheel_error, q[1], qd[0] - self.omega, qd[1]];
        let u_ws = -(0..4).map(|i| k[i] * x[i]).sum::<f64>();
        let tau_b = -(self.gains.k_b[0] * q[3] + self.gains.k_b[1] * qd[3]);
        (u_ws, tau_b)
    }

    /// (τb, τtL, τtR) by the leg rule (module doc); τb clipped to its bound.
    pub fn torque(&self, model: &Model, q: &[f64; NQ], qd: &[f64; NQ], wheel_error: f64) -> [f64; 3] {
        let p = &model.params;
        let (u_ws, tau_b) = self.command(q, qd, wheel_error);
        let tau_b = if tau_b.is_finite() {
            tau_b.clamp(-p.tau_b_max, p.tau_b_max)
        } else {
            0.0
        };
        let mut tau = [tau_b, 0.0, 0.0];
        let Ok(kin) = kinematics(&model.params, *q, [0.0; NQ]) else {
            return tau;
        };
        // b_k = ∂θtk/∂θw: how the thigh of leg k turns with the wheel.
        let b: [f64; 2] = std::array::from_fn(|k| kin.d[idx::leg(k) + idx::TH_T][idx::TH_W]);
        let leg = (0..2)
            .filter(|&k| b[k] * u_ws > 0.0)
            .max_by(|&i, &j| b[i].abs().total_cmp(&b[j].abs()));
        if let Some(k) = leg {
            let t = u_ws / b[k];
            tau[1 + k] = if t.is_finite() { t.clamp(0.0, p.tau_t_max) } else { 0.0 };
        }
        tau
    }

    /// The torques from an observation read back by [`crate::physics::observation::decode`].
    pub fn act_observed(&self, model: &Model, obs: &Decoded) -> [f64; 3] {
        self.torque(model, &obs.q, &obs.qd, obs.wheel_error)
    }
}

impl Controller for SplitLqr {
    fn reset(&mut self, q0: [f64; NQ]) {
        self.theta_w0 = q0[0];
    }

    fn act(&mut self, model: &Model, q: [f64; NQ], qd: [f64; NQ], t: f64) -> Result<[f64; 3]> {
        let wheel_error = q[0] - (self.theta_w0 + self.omega * t);
        Ok(self.torque(model, &q, &qd, wheel_error))
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }

    fn omega(&self) -> f64 {
        self.omega
    }

    fn theta_w0(&self) -> f64 {
        self.theta_w0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    #[test]
    fn gains_stabilise_their_own_linear_models_and_the_leg_rule_pushes() {
        let model = Model::new(Params::default()).unwrap();
        let c = SplitLqr::new(&model, 4.0).unwrap();
        let g = c.gains();
        let a = DMatrix::from_fn(4, 4, |i, j| g.a_ws[i][j] - g.b_ws[i] * g.k_ws[j]);
        assert!(a.complex_eigenvalues().iter().all(|z| z.re < 0.0));
        let a = DMatrix::from_fn(2, 2, |i, j| g.a_b[i][j] - g.b_b[i] * g.k_b[j]);
        assert!(a.complex_eigenvalues().iter().all(|z| z.re < 0.0));
        // Falling forward (θs > 0) asks for a forward wheel torque; thigh torques stay ≥ 0
        // and only one leg pushes.
        for theta_w in [0.0, 1.0, 2.0, 4.0, 5.5] {
            let tau = c.torque(&model, &[theta_w, 0.02, 0.02, 0.0], &[4.0, 0.0, 0.0, 0.0], 0.0);
            assert!(tau[1] >= 0.0 && tau[2] >= 0.0 && tau[1] * tau[2] == 0.0, "{tau:?}");
        }
        let (u, _) = c.command(&[0.0, 0.02, 0.02, 0.0], &[4.0, 0.0, 0.0, 0.0], 0.0);
        assert!(u > 0.0);
    }
}
