//! What a step returns besides observation and reward, declared once: the info row
//! ([`StepInfo`], table [`INFO_FIELDS`]), the termination reasons, and an episode's statistics
//! gathered beside the step ([`EpisodeStats`], table [`EPISODE_FIELDS`]). The binding exports
//! these tables to Python, the docs' tables are checked against them, and adding a field is one
//! entry here plus the line that fills it.

use serde::{Deserialize, Serialize};

use crate::physics::dynamics::{Dynamics, NU};
pub use crate::physics::episode_end::{Termination, TERMINATION_NAMES};
use crate::physics::jet::Real;
use crate::physics::kinematics::{idx, NQ};
use crate::record;
use crate::schema::{Dtype, RecordValue};

impl RecordValue for Termination {
    const DTYPE: Dtype = Dtype::Int64;
    fn to_f64(self) -> f64 {
        self as u8 as f64
    }
}

record! {
    /// One rider's info row of one step. The saddle and pedal entries describe the state at
    /// the end of the step under the command held there; the rest are the step's events.
    pub struct StepInfo, INFO_FIELDS {
        /// centre of pressure on the saddle, R (θh − θs) (eq. 30)
        cp: f64 ["m"],
        /// moment balancing point cp + τs / F (eq. 3); NaN where F ≤ 0
        mbp: f64 ["m"],
        /// wheel component of the MBP, −Mq[2,1] θ̈w / F
        mbp_w: f64 ["m"],
        /// hip component of the MBP, −Mq[2,3] θ̈h / F
        mbp_h: f64 ["m"],
        /// upper-body component of the MBP, −Mq[2,4] θ̈b / F
        mbp_b: f64 ["m"],
        /// gravity, friction, torque and velocity component of the MBP, so that mbp = cp + mbp_w + mbp_h + mbp_b + mbp_q
        mbp_q: f64 ["m"],
        /// the paper's "saddle moment" Mq[2,2] θ̈s (eq. 29): an inertia-weighted saddle acceleration
        tau_s: f64 ["N·m"],
        /// normal force of the saddle on the hip (> 0 while seated)
        f_saddle: f64 ["N"],
        /// tangential (friction) force of the saddle on the hip, along the saddle surface
        f_saddle_t: f64 ["N"],
        /// the paper's F (eq. 32): the hip's own net constraint force on the saddle normal
        f_paper: f64 ["N"],
        /// left pedal force P_L (> 0: the foot pushes)
        pedal_force_L: f64 ["N"],
        /// right pedal force P_R
        pedal_force_R: f64 ["N"],
        /// moment of the left foot's force on its crank about the wheel axle (+ drives the wheel forward): the force's component tangential to the crank times the crank length
        crank_torque_L: f64 ["N·m"],
        /// right foot's crank torque
        crank_torque_R: f64 ["N·m"],
        /// magnitude of the left foot's force on its crank pin (pedal_force_L is its part along the shank)
        pedal_total_L: f64 ["N"],
        /// magnitude of the right foot's force on its crank pin
        pedal_total_R: f64 ["N"],
        /// an MBP/CP crossing completed at this step (paid or not)
        crossing: bool ["–"],
        /// the action had an entry outside [−1, 1]
        action_clipped: bool ["–"],
        /// the applied torque differed from controller + action · τmax (limits or pedal rule)
        action_altered: bool ["–"],
        /// largest pull of the feet in a sub-step of this step (sum over both feet of max(0, −P))
        pedal_violation: f64 ["N"],
        /// sub-steps of this step with a pedal violation
        violation_steps: u32 ["sub-steps"],
        /// applied τb, averaged over the sub-steps
        tau_b: f64 ["N·m"],
        /// applied τtL, averaged over the sub-steps
        tau_tL: f64 ["N·m"],
        /// applied τtR, averaged over the sub-steps
        tau_tR: f64 ["N·m"],
        /// commanded τb: controller + action · τmax within the limits, before the pedal rule
        tau_cmd_b: f64 ["N·m"],
        /// commanded τtL
        tau_cmd_tL: f64 ["N·m"],
        /// commanded τtR
        tau_cmd_tR: f64 ["N·m"],
        /// the episode's reference wheel speed
        omega_ref: f64 ["rad/s"],
        /// ground speed r_w θ̇w
        speed: f64 ["m/s"],
        /// the larger leg span, abs(hip joint − pedal) / (l_c + l_t)
        leg_reach: f64 ["–"],
        /// why the episode ended (table above; 0 while riding)
        termination: Termination ["code"],
        /// upright term of this step's reward
        r_upright: f64 ["reward"],
        /// speed term
        r_speed: f64 ["reward"],
        /// crossing term
        r_crossing: f64 ["reward"],
        /// effort term (≤ 0)
        r_effort: f64 ["reward"],
        /// action-rate term (≤ 0)
        r_action_rate: f64 ["reward"],
        /// pedal-violation term (≤ 0)
        r_violation: f64 ["reward"],
        /// time since the episode's reset
        time: f64 ["s"],
        /// MBP/CP crossings so far in this episode
        crossings: u32 ["count"],
        /// the rider's height (config `bodies`; NaN where parameters were given that no body describes)
        height: f64 ["m"],
        /// the rider's mass (not counting the unicycle; NaN as for height)
        mass: f64 ["kg"],
        /// horizontal push on the upper body's centre of mass held over this step (+ forward; pushes: push_* config)
        push_force: f64 ["N"],
    }
}

pub const INFO_SIZE: usize = INFO_FIELDS.len();

/// Index of an info entry by name, for readers of the row.
pub mod info {
    use super::INFO_FIELDS;
    use crate::schema::index_of;

    pub const CP: usize = index_of(INFO_FIELDS, "cp");
    pub const MBP: usize = index_of(INFO_FIELDS, "mbp");
    pub const CROSSING: usize = index_of(INFO_FIELDS, "crossing");
    pub const PEDAL_VIOLATION: usize = index_of(INFO_FIELDS, "pedal_violation");
    /// τb, then τtL and τtR.
    pub const TAU: usize = index_of(INFO_FIELDS, "tau_b");
    /// The commanded τb, then τtL and τtR (before the pedal rule).
    pub const TAU_CMD: usize = index_of(INFO_FIELDS, "tau_cmd_b");
    pub const TERMINATION: usize = index_of(INFO_FIELDS, "termination");
    pub const TIME: usize = index_of(INFO_FIELDS, "time");
    pub const CROSSINGS: usize = index_of(INFO_FIELDS, "crossings");
    pub const F_SADDLE: usize = index_of(INFO_FIELDS, "f_saddle");
    pub const HEIGHT: usize = index_of(INFO_FIELDS, "height");
    pub const MASS: usize = index_of(INFO_FIELDS, "mass");
    pub const PUSH_FORCE: usize = index_of(INFO_FIELDS, "push_force");
    /// The crank readouts: crank_torque_L, crank_torque_R, pedal_total_L, pedal_total_R.
    pub const CRANKS: usize = index_of(INFO_FIELDS, "crank_torque_L");
}

record! {
    /// One rider's episode so far, gathered beside the step (every sub-step where it matters),
    /// so that evaluation reads it instead of re-deriving it from recorded states.
    pub struct EpisodeStats, EPISODE_FIELDS {
        /// control steps taken
        steps: u32 ["steps"],
        /// sum of the step rewards
        episode_return: f64 ["reward"],
        /// actuator work Σ abs(τ Δψ) over sub-steps and the three actuators (ψ: θb − θh, θtL − θh, θtR − θh)
        work_abs: f64 ["J"],
        /// net actuator work Σ τ Δψ
        work_net: f64 ["J"],
        /// mean abs(θs − θs*(θw)) over the start and every step, θs* the reward's trim
        mean_abs_theta_s_error: f64 ["rad"],
        /// largest abs(applied τb) in any sub-step
        peak_tau_b: f64 ["N·m"],
        /// largest abs(applied τtL) in any sub-step
        peak_tau_tL: f64 ["N·m"],
        /// largest abs(applied τtR) in any sub-step
        peak_tau_tR: f64 ["N·m"],
        /// sub-steps with a pedal violation
        violation_substeps: u32 ["sub-steps"],
        /// largest pedal violation of any sub-step
        max_pedal_violation: f64 ["N"],
        /// MBP/CP crossings (paid or not)
        crossings: u32 ["count"],
        /// crossings that earned the bonus
        paid_crossings: u32 ["count"],
    }
}

pub const EPISODE_SIZE: usize = EPISODE_FIELDS.len();

/// The angles the actuators drive, relative to the hip: θb − θh, θtL − θh, θtR − θh.
pub fn actuator_angles<S: Real>(dy: &Dynamics<S>) -> [S; NU] {
    let f = &dy.kin.frame;
    let hip = f.q[idx::TH_H];
    [f.q[idx::TH_B] - hip, f.legs[0].theta_t - hip, f.legs[1].theta_t - hip]
}

/// The running sums behind [`EpisodeStats`] (serialised with the rider).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeAccumulator {
    steps: u32,
    episode_return: f64,
    work_abs: f64,
    work_net: f64,
    theta_s_error_sum: f64,
    samples: u32,
    peak_tau: [f64; NU],
    violation_substeps: u32,
    max_pedal_violation: f64,
    crossings: u32,
    paid_crossings: u32,
}

impl EpisodeAccumulator {
    /// The work of one sub-step: its applied torque and the actuator angles before and after.
    pub fn work(&mut self, tau: &[f64; NU], psi_before: &[f64; NU], psi_after: &[f64; NU]) {
        for u in 0..NU {
            let w = tau[u] * (psi_after[u] - psi_before[u]);
            self.work_abs += w.abs();
            self.work_net += w;
        }
    }

    /// One sub-step's applied torque and pedal violation.
    pub fn substep(&mut self, tau: &[f64; NU], violation: f64) {
        for u in 0..NU {
            self.peak_tau[u] = self.peak_tau[u].max(tau[u].abs());
        }
        if violation > 0.0 {
            self.violation_substeps += 1;
            self.max_pedal_violation = self.max_pedal_violation.max(violation);
        }
    }

    /// A sample of the saddle angle against its trim (the start, then every step's end).
    pub fn sample(&mut self, q: &[f64; NQ], theta_s_trim: f64) {
        self.theta_s_error_sum += (q[idx::TH_S] - theta_s_trim).abs();
        self.samples += 1;
    }

    /// One control step's reward and crossing.
    pub fn step(&mut self, reward: f64, crossed: bool, paid: bool) {
        self.steps += 1;
        self.episode_return += reward;
        self.crossings += crossed as u32;
        self.paid_crossings += paid as u32;
    }

    pub fn stats(&self) -> EpisodeStats {
        EpisodeStats {
            steps: self.steps,
            episode_return: self.episode_return,
            work_abs: self.work_abs,
            work_net: self.work_net,
            mean_abs_theta_s_error: self.theta_s_error_sum / self.samples.max(1) as f64,
            peak_tau_b: self.peak_tau[0],
            peak_tau_tL: self.peak_tau[1],
            peak_tau_tR: self.peak_tau[2],
            violation_substeps: self.violation_substeps,
            max_pedal_violation: self.max_pedal_violation,
            crossings: self.crossings,
            paid_crossings: self.paid_crossings,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::index_of;

    #[test]
    fn the_tables_name_every_field_once() {
        for fields in [INFO_FIELDS, EPISODE_FIELDS] {
            for (i, f) in fields.iter().enumerate() {
                assert_eq!(index_of(fields, f.name), i, "{} twice", f.name);
                assert!(
                    !f.doc.trim().is_empty() && !f.unit.is_empty(),
                    "{} undocumented",
                    f.name
                );
            }
        }
        assert_eq!(INFO_FIELDS[info::TERMINATION].dtype, Dtype::Int64);
        assert_eq!(INFO_FIELDS[info::CROSSING].dtype, Dtype::Bool);
        assert_eq!(INFO_FIELDS[info::TAU + 2].name, "tau_tR");
    }

    #[test]
    fn work_is_torque_times_the_actuator_angle_change() {
        let mut acc = EpisodeAccumulator::default();
        acc.work(&[10.0, -2.0, 0.0], &[0.0; 3], &[0.1, 0.5, 1.0]);
        acc.substep(&[10.0, -2.0, 0.0], 0.0);
        acc.work(&[-10.0, 0.0, 0.0], &[0.1, 0.5, 1.0], &[0.2, 0.5, 1.0]);
        acc.substep(&[-10.0, 0.0, 0.0], 3.0);
        let s = acc.stats();
        assert!((s.work_net - (1.0 - 1.0 - 1.0)).abs() < 1e-12);
        assert!((s.work_abs - 3.0).abs() < 1e-12);
        assert_eq!((s.peak_tau_b, s.peak_tau_tL), (10.0, 2.0));
        assert_eq!((s.violation_substeps, s.max_pedal_violation), (1, 3.0));
    }
}
