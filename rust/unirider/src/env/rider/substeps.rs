//! Phases 1 and 2 of a control step: the command (the action on the in-batch controller's
//! torque, within the actuator limits) and the sub-steps (RK4 over the control period, through
//! the muscles when there are muscles, with the pedal rule at every sub-step and any push held).

use super::Rider;
use crate::env::actuator::Muscles;
use crate::env::shared::Shared;
use crate::env::step_info::actuator_angles;
use crate::error::Result;
use crate::physics::dynamics::NU;
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::pedal_rule::Applied;

/// The torque commanded for a control step, from the action and the in-batch controller.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Command {
    /// The action clipped into [−1, 1]³, and whether it had to be.
    pub(super) action: [f64; NU],
    pub(super) clipped: bool,
    /// controller + action · τmax within the actuator limits (0 where not finite).
    pub(crate) tau: [f64; NU],
    /// The limits changed controller + action · τmax.
    pub(super) altered: bool,
}

/// What the sub-steps of one control step did.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SubSteps {
    /// A sub-step left the model's reach: the state is the last valid one.
    pub(super) failed: bool,
    /// The pedal rule changed the command in some sub-step.
    pub(super) altered: bool,
    /// Sub-step means of Σ_k (τ_k/τ_k,max)² / 3 and of the applied torque.
    pub(super) effort: f64,
    pub(super) tau_mean: [f64; NU],
    /// The largest pedal violation of a sub-step (N) and how many sub-steps had one.
    pub(super) violation: f64,
    pub(super) violation_steps: u32,
    /// Sub-step mean of Σ_k abs(τ_k,body − τ_k,applied) / τ_k,max / 3: the part of the body's
    /// torque the pedal rule removed (a foot asked to pull).
    pub(super) removed: f64,
    /// The last sub-step's torque and actuator angles before it: its work is counted with the
    /// angles at the step's end.
    pub(super) last: Option<([f64; NU], [f64; NU])>,
    /// The push force held over the step (N, +x forward).
    pub(super) push: f64,
}

/// The sub-steps of one control step so far.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SubStepRun {
    pub(super) sub: SubSteps,
    pub(super) done: usize,
    /// The last completed sub-step's torque and actuator angles before it, for its work.
    pub(super) pending: Option<([f64; NU], [f64; NU])>,
}

impl SubSteps {
    /// A sub-step failed: there is no end state to evaluate.
    pub(crate) fn failed(&self) -> bool {
        self.failed
    }

    /// The push held over the step (N).
    pub(crate) fn push(&self) -> f64 {
        self.push
    }
}

impl SubStepRun {
    /// The sub-steps of a control step under a push of `push` N (0: none) held over it.
    pub(crate) fn under_push(push: f64) -> SubStepRun {
        let mut run = SubStepRun::default();
        run.sub.push = push;
        run
    }

    /// The push held over the step (N).
    pub(crate) fn push(&self) -> f64 {
        self.sub.push
    }

    pub(crate) fn finish(self) -> SubSteps {
        let mut sub = self.sub;
        sub.last = self.pending.filter(|_| !sub.failed);
        let done = self.done.max(1) as f64;
        sub.effort /= done;
        sub.removed /= done;
        sub.tau_mean = sub.tau_mean.map(|v| v / done);
        sub
    }
}

impl Rider {
    /// The push force over the control step that starts now (N).
    pub(crate) fn push_force(&self) -> f64 {
        self.push.map_or(0.0, |p| p.force_at(self.steps))
    }

    /// The torque the body produces at the step's end for a command: the command itself, or
    /// the muscles' net activation.
    pub(crate) fn body_torque(&self, sh: &Shared, cmd: &[f64; NU]) -> [f64; NU] {
        let actuation = &self.cell(sh).actuation;
        match actuation.muscle {
            Some(_) => {
                let net = self.muscles.net();
                std::array::from_fn(|k| net[k] * actuation.tau_max[k])
            }
            None => *cmd,
        }
    }

    /// Phase 1, the command: the action clipped into [−1, 1]³, added (times τmax) to the
    /// in-batch controller's torque, within the actuator limits.
    pub(crate) fn command(&mut self, sh: &Shared, action: &[f64]) -> Result<Command> {
        let cell = &sh.cells[self.body];
        let tau_max = &cell.actuation.tau_max;
        let raw: [f64; NU] = std::array::from_fn(|u| action[u]);
        let a = raw.map(|v| v.clamp(-1.0, 1.0));
        self.tell_foresight(sh);
        let (q, qd, t) = (self.state.q, self.state.qd, self.steps as f64 * sh.cfg.control_period);
        let base = match (self.controller.as_mut(), &cell.actuation.muscle) {
            (Some(c), Some(_)) => c.act_with_muscles(&cell.model, q, qd, t, &self.muscles.0)?,
            (Some(c), None) => c.act(&cell.model, q, qd, t)?,
            (None, _) => [0.0; NU],
        };
        let tau: [f64; NU] = std::array::from_fn(|u| {
            let c = base[u] + a[u] * tau_max[u];
            if c.is_finite() {
                c.clamp(-tau_max[u], tau_max[u])
            } else {
                0.0
            }
        });
        let altered = (0..NU).any(|u| tau[u] != base[u] + a[u] * tau_max[u]);
        Ok(Command {
            action: a,
            clipped: a != raw,
            tau,
            altered,
        })
    }

    /// Phase 2, the sub-steps: RK4 over the control period with the command and any push held,
    /// through the muscles' activation dynamics when there are muscles, and the pedal rule
    /// applied at every sub-step; the episode statistics gather work, peaks, violations.
    pub(super) fn integrate(&mut self, sh: &Shared, cmd: &[f64; NU]) -> SubSteps {
        let mut run = SubStepRun::under_push(self.push_force());
        for _ in 0..sh.cfg.substeps() {
            if !self.substep(sh, cmd, &mut run) {
                break;
            }
        }
        run.finish()
    }

    /// One sub-step on this rider alone; false when it failed (the state is the last valid one).
    pub(crate) fn substep(&mut self, sh: &Shared, cmd: &[f64; NU], run: &mut SubStepRun) -> bool {
        let cell = &sh.cells[self.body];
        let model = &cell.model;
        let push = run.sub.push;
        let Ok(dy) = model.dynamics_pushed(self.state.q, self.state.qd, push) else {
            run.sub.failed = true;
            return false;
        };
        let psi = actuator_angles(&dy);
        let (muscles, body) = self.substep_torque(sh, cmd);
        let applied = cell.actuation.pedal_rule.apply(&dy, &model.params, &body);
        let next = rk4_step_from(
            &model.pushed(push),
            &self.state,
            applied.qdd,
            &applied.tau,
            sh.cfg.physics_dt,
        )
        .ok()
        .filter(State::is_finite);
        self.commit_substep(sh, run, &psi, muscles, &body, &applied, next)
    }

    /// The muscles after a sub-step under a command, and the torque the body produces in it
    /// (before the pedal rule); nothing of the rider changes.
    pub(crate) fn substep_torque(&self, sh: &Shared, cmd: &[f64; NU]) -> (Muscles, [f64; NU]) {
        let actuation = &self.cell(sh).actuation;
        let tau_max = &actuation.tau_max;
        let mut muscles = self.muscles;
        let body = match &actuation.muscle {
            Some(m) => {
                let u = std::array::from_fn(|k| cmd[k] / tau_max[k]);
                let net = m.advance(&mut muscles, &u);
                std::array::from_fn(|k| net[k] * tau_max[k])
            }
            None => *cmd,
        };
        (muscles, body)
    }

    /// Takes a sub-step's results: actuator angles ψ at its start, the muscles after it, the
    /// body's torque, the pedal rule's torque, and the state after it (None: RK4 left the
    /// model's reach, the sub-step failed). False when it failed.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn commit_substep(
        &mut self,
        sh: &Shared,
        run: &mut SubStepRun,
        psi: &[f64; NU],
        muscles: Muscles,
        body: &[f64; NU],
        applied: &Applied,
        next: Option<State>,
    ) -> bool {
        let tau_max = &self.cell(sh).actuation.tau_max;
        let sub = &mut run.sub;
        if let Some((tau, before)) = run.pending.take() {
            self.episode.work(&tau, &before, psi);
        }
        self.muscles = muscles;
        sub.altered |= applied.altered;
        if applied.violation > 0.0 {
            sub.violation = sub.violation.max(applied.violation);
            sub.violation_steps += 1;
        }
        if applied.altered {
            sub.removed += (0..NU)
                .map(|k| (body[k] - applied.tau[k]).abs() / tau_max[k])
                .sum::<f64>()
                / NU as f64;
        }
        let Some(next) = next else {
            sub.failed = true;
            return false;
        };
        self.state = next;
        run.done += 1;
        self.episode.substep(&applied.tau, applied.violation);
        run.pending = Some((applied.tau, *psi));
        for ((mean, &tau), &max) in sub.tau_mean.iter_mut().zip(&applied.tau).zip(tau_max) {
            sub.effort += (tau / max).powi(2) / NU as f64;
            *mean += tau;
        }
        true
    }
}
