//! What a state reads out, and what a step writes: the saddle and pedal readout, the
//! termination and crossing at a step's end (phase 3), the reward (phase 4), the observation,
//! done flags, info row and episode statistics (phase 5).

use super::substeps::{Command, SubSteps};
use super::{Rider, Slot};
use crate::env::reward::{RewardTerms, StepSummary};
use crate::env::shared::Shared;
use crate::env::step_info::{actuator_angles, StepInfo, Termination};
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::episode_end::{leg_reach, termination};
use crate::physics::integrate::State;
use crate::physics::kinematics::{idx, NQ};
use crate::physics::observation as ob;
use crate::physics::pedal_rule::Applied;
use crate::physics::pedals::{cranks, Cranks};
use crate::physics::saddle::Saddle;

/// What one evaluation at the end of a step gives the observation, reward and info.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Readout {
    pub(crate) saddle: Saddle,
    pub(crate) pedal_forces: [f64; 2],
    pub(crate) cranks: Cranks<f64>,
    pub(crate) reach: f64,
}

/// The evaluation at a step's end state: the actuator angles there (the last sub-step's work)
/// and the readout under the body's torque. By [`Rider::evaluate_end`], or in lanes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EndEval {
    pub(crate) psi: [f64; NU],
    pub(crate) readout: Readout,
}

/// The step's end (phase 3): what the readout, termination and crossing rule found.
#[derive(Clone, Copy, Debug)]
pub(super) struct StepEnd {
    pub(super) readout: Readout,
    pub(super) reason: Termination,
    /// mbp − cp crossed the ±ε band, and the crossing earned the bonus.
    pub(super) crossed: bool,
    pub(super) paid: bool,
    /// A sub-step failed: no readout (the state is the last valid one).
    pub(super) failed: bool,
}

impl Rider {
    /// The reward's reference posture at crank angle θw for this episode's body and speed: the
    /// speed's orbit with the "orbit" start, its trim otherwise.
    pub(super) fn reference_posture(&self, sh: &Shared, theta_w: f64) -> [f64; NQ] {
        let grid = &self.cell(sh).grid;
        match grid.orbits.get(self.grid) {
            Some(orbit) => orbit.posture_at(theta_w),
            None => grid.trims[self.grid].posture_at(theta_w),
        }
    }

    /// The saddle and pedal quantities at a state for a command held there, and the torque
    /// the pedal rule makes of it.
    pub(super) fn read(&self, sh: &Shared, dy: &Dynamics<f64>, cmd: &[f64; NU]) -> (Readout, Applied) {
        let cell = self.cell(sh);
        let applied = cell.actuation.pedal_rule.apply(dy, &cell.model.params, cmd);
        let saddle = Saddle::new(dy, &cell.model.params, cell.model.mass(), &applied.qdd, &applied.tau);
        (
            Readout {
                saddle,
                pedal_forces: applied.pedals,
                cranks: cranks(dy, &cell.model.params, &applied.qdd, &applied.tau),
                reach: leg_reach(&cell.model, dy),
            },
            applied,
        )
    }

    pub(super) fn termination(&self, sh: &Shared, s: &State, r: &Readout) -> Termination {
        termination(&self.cell(sh).model, &sh.cfg.limits(), s, &r.saddle, r.reach)
    }

    /// The evaluation at the end state of a step under command torque `cmd`: none after a
    /// failed sub-step (the state is then the last valid one) or where the model refuses it.
    pub(crate) fn evaluate_end(&self, sh: &Shared, cmd: &[f64; NU], sub: &SubSteps) -> Option<EndEval> {
        if sub.failed {
            return None;
        }
        // Under the step's push, as under its command.
        let dy = self
            .cell(sh)
            .model
            .dynamics_pushed(self.state.q, self.state.qd, sub.push)
            .ok()?;
        Some(EndEval {
            psi: actuator_angles(&dy),
            readout: self.read(sh, &dy, &self.body_torque(sh, cmd)).0,
        })
    }

    /// Phase 3, the step's end: the readout's termination and crossing, and the last sub-step's
    /// work; none without an evaluation at the end state.
    pub(super) fn step_end(&mut self, sh: &Shared, sub: &SubSteps, eval: Option<&EndEval>) -> StepEnd {
        let Some(&EndEval { psi, readout }) = eval else {
            return StepEnd {
                readout: Readout::default(),
                reason: Termination::ModelFailure,
                crossed: false,
                paid: false,
                failed: true,
            };
        };
        if let Some((tau, before)) = sub.last {
            self.episode.work(&tau, &before, &psi);
        }
        let reason = self.termination(sh, &self.state, &readout);
        let (crossed, paid) = self
            .crossings
            .update(&sh.cfg, readout.saddle.mbp - readout.saddle.cp, self.steps);
        StepEnd {
            readout,
            reason,
            crossed,
            paid,
            failed: false,
        }
    }

    /// Phase 4, the reward of the step (the state is already the step's end).
    pub(super) fn reward(
        &mut self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        paid_crossing: bool,
    ) -> RewardTerms {
        let cell = &sh.cells[self.body];
        let q = &self.state.q;
        let reference = self.reference_posture(sh, q[idx::TH_W]);
        self.episode.sample(q, reference[idx::TH_S]);
        RewardTerms::new(
            &sh.cfg,
            &StepSummary {
                theta_s: q[idx::TH_S],
                theta_b: q[idx::TH_B],
                theta_s_trim: reference[idx::TH_S],
                theta_b_trim: reference[idx::TH_B],
                speed_error: self.state.qd[idx::TH_W] - self.omega_ref,
                paid_crossing,
                effort: sub.effort,
                action: command.action,
                prev_action: self.prev_action,
                violation: sub.violation,
                removed: sub.removed,
                weight: cell.weight,
                r_w: cell.model.params.r_w,
            },
        )
    }

    /// Phase 5, the outputs: the observation, the done flags, the reward, the episode
    /// statistics and the info row.
    pub(super) fn write_outputs(
        &mut self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        end: &StepEnd,
        terms: &RewardTerms,
        out: &mut Slot<'_>,
    ) {
        // After a failed sub-step the saddle entries stay those of the last valid observation.
        let mut last_saddle = [0.0f32; 4];
        last_saddle.copy_from_slice(&self.obs[ob::MBP_MINUS_CP..=ob::F_SADDLE]);
        self.write_observation(sh, &end.readout);
        if end.failed {
            self.obs[ob::MBP_MINUS_CP..=ob::F_SADDLE].copy_from_slice(&last_saddle);
        }
        out.obs.copy_from_slice(self.observation(sh));

        let terminated = end.reason != Termination::None;
        let truncated = !terminated && self.steps >= sh.cfg.max_steps();
        *out.terminated = terminated;
        *out.truncated = truncated;
        *out.reward = terms.total();
        self.needs_reset = terminated || truncated;
        self.episode.step(*out.reward, end.crossed, end.paid);
        self.step_info(sh, command, sub, end, terms).write(out.info);
    }

    /// The info row of a step: the state's entries and the step's events.
    pub(super) fn step_info(
        &self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        end: &StepEnd,
        terms: &RewardTerms,
    ) -> StepInfo {
        StepInfo {
            crossing: end.crossed,
            action_clipped: command.clipped,
            action_altered: command.altered || sub.altered,
            pedal_violation: sub.violation,
            violation_steps: sub.violation_steps,
            tau_b: sub.tau_mean[0],
            tau_tL: sub.tau_mean[1],
            tau_tR: sub.tau_mean[2],
            tau_cmd_b: command.tau[0],
            tau_cmd_tL: command.tau[1],
            tau_cmd_tR: command.tau[2],
            termination: end.reason,
            r_upright: terms.upright,
            r_speed: terms.speed,
            r_crossing: terms.crossing,
            r_effort: terms.effort,
            r_action_rate: terms.action_rate,
            r_violation: terms.violation,
            push_force: sub.push,
            ..self.state_info(sh, &end.readout)
        }
    }

    /// The info entries that describe the current state (the step's events left at zero).
    pub(super) fn state_info(&self, sh: &Shared, r: &Readout) -> StepInfo {
        let s = &r.saddle;
        let cell = self.cell(sh);
        // NaN only where no body describes the parameters (given directly, not the defaults).
        let body = cell.body.map_or((f64::NAN, f64::NAN), |b| (b.height, b.mass));
        StepInfo {
            cp: s.cp,
            mbp: s.mbp,
            mbp_w: s.mbp_w,
            mbp_h: s.mbp_h,
            mbp_b: s.mbp_b,
            mbp_q: s.mbp_q,
            tau_s: s.tau_s,
            f_saddle: s.f_saddle,
            f_saddle_t: s.f_saddle_t,
            f_paper: s.f_paper,
            pedal_force_L: r.pedal_forces[0],
            pedal_force_R: r.pedal_forces[1],
            crank_torque_L: r.cranks.torque[0],
            crank_torque_R: r.cranks.torque[1],
            pedal_total_L: r.cranks.force[0],
            pedal_total_R: r.cranks.force[1],
            omega_ref: self.omega_ref,
            speed: self.state.qd[idx::TH_W] * cell.model.params.r_w,
            leg_reach: r.reach,
            time: self.time(&sh.cfg),
            crossings: self.crossings.count,
            height: body.0,
            mass: body.1,
            ..StepInfo::default()
        }
    }

    /// The observation (layout in `observation.rs`), clipped into its box, never NaN.
    pub(super) fn write_observation(&mut self, sh: &Shared, r: &Readout) {
        let cfg = &sh.cfg;
        let (q, qd) = (&self.state.q, &self.state.qd);
        let t = self.time(cfg);
        let mut o = [0.0f64; ob::MAX_SIZE];
        o[ob::SIN_THETA_W] = q[idx::TH_W].sin();
        o[ob::COS_THETA_W] = q[idx::TH_W].cos();
        o[ob::THETA_S] = q[idx::TH_S];
        o[ob::PHI] = q[idx::TH_H] - q[idx::TH_S];
        o[ob::THETA_B] = q[idx::TH_B];
        o[ob::THETA_W_DOT] = qd[idx::TH_W];
        o[ob::THETA_S_DOT] = qd[idx::TH_S];
        o[ob::PHI_DOT] = qd[idx::TH_H] - qd[idx::TH_S];
        o[ob::THETA_B_DOT] = qd[idx::TH_B];
        o[ob::OMEGA_REF] = self.omega_ref;
        o[ob::SPEED_ERROR] = qd[idx::TH_W] - self.omega_ref;
        o[ob::WHEEL_ERROR] = q[idx::TH_W] - (self.theta_w0 + self.omega_ref * t);
        o[ob::TIME_FRACTION] = t / cfg.time_limit;
        let d = r.saddle.mbp - r.saddle.cp;
        o[ob::MBP_MINUS_CP] = if d.is_finite() { d } else { 0.0 };
        let weight = self.cell(sh).weight;
        o[ob::PEDAL_L] = r.pedal_forces[0] / weight;
        o[ob::PEDAL_R] = r.pedal_forces[1] / weight;
        o[ob::F_SADDLE] = r.saddle.f_saddle / weight;
        o[ob::PREV_ACTION..ob::PREV_ACTION + NU].copy_from_slice(&self.prev_action);
        let layout = &sh.obs_box.layout;
        if let Some(start) = layout.activation {
            o[start..start + ob::activation::SIZE].copy_from_slice(&self.muscles.flat());
        }
        if let (Some(start), Some(body)) = (layout.body, self.cell(sh).body) {
            o[start + ob::body::HEIGHT] = body.height;
            o[start + ob::body::MASS] = body.mass;
        }
        let bounds = &sh.obs_box;
        for (((obs, &v), &low), &high) in self.obs.iter_mut().zip(&o).zip(&bounds.low).zip(&bounds.high) {
            let v = (v as f32).clamp(low, high);
            *obs = if v.is_finite() { v } else { 0.0 };
        }
    }
}
