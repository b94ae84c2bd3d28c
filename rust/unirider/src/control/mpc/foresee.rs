//! The clairvoyant planner's rollouts (`MpcSettings::clairvoyant`): the plans are rolled out
//! under what the environment tells of the episode's next steps ([`Foresight`]): each step's
//! push force, applied as the environment applies it (the pushed dynamics at every sub-step,
//! RK4 under the push, the episode-end rule under it), and each step's reference speed: the
//! nominal of that speed on the wheel-angle reference the environment keeps continuous, and
//! the cost's speed and posture of that nominal. One rollout at a time (the lanes carry no push).
//!
//! Told nothing but its own speed (a planner stepped outside an environment), a clairvoyant
//! planner makes the plain planner's plans number for number.

use super::{Mpc, Run};
use crate::control::nominal::Nominal;
use crate::control::trim_lqr::AllocationTerms;
use crate::control::Foresight;
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::kinematics::idx;
use crate::physics::model::Model;

impl Mpc {
    /// A foresight over what the planner looks ahead (the screen's twice the horizon), no push
    /// and its own speed until it is told more.
    pub(super) fn blank_foresight(&self) -> Foresight {
        let mut out = Foresight::with_steps(2 * self.settings.horizon);
        out.omega.fill(self.lqr.omega());
        out
    }

    /// Builds the nominal of every reference speed the foresight names (the gains come from
    /// the shared cache: the environment built them for its own controllers); at most one per
    /// speed of the task's grid.
    pub(super) fn prepare_nominals(&mut self, model: &Model) -> Result<()> {
        for k in 0..self.foresight.steps() {
            let omega = self.foresight.omega[k];
            let known = self.nominals.iter().any(|n| n.omega().to_bits() == omega.to_bits());
            if omega.to_bits() != self.lqr.omega().to_bits() && !known {
                self.nominals
                    .push(self.settings.nominal.build(model, omega, self.settings.orbit)?);
            }
        }
        Ok(())
    }

    /// The nominal of reference speed ω: the planner's own, or a foresight's.
    fn nominal_for(&self, omega: f64) -> &dyn Nominal {
        self.nominals
            .iter()
            .find(|n| omega.to_bits() != self.lqr.omega().to_bits() && n.omega().to_bits() == omega.to_bits())
            .map_or(&*self.lqr, |n| &**n)
    }

    /// [`Mpc::simulate`] under the foresight: the running cost (stopped at `bound`, with the
    /// cost after `mark` steps kept aside) of `plan` from `start` at time `t0`, the foresight's
    /// step 0 being the one that starts at `t0`.
    pub(super) fn simulate_foreseen(
        &self,
        model: &Model,
        start: &State,
        t0: f64,
        plan: &[[f64; NU]],
        bound: f64,
        mark: usize,
    ) -> Result<Run> {
        let (dt, own) = (self.settings.control_period, self.lqr.omega());
        let mut run = Run {
            cost: 0.0,
            fell: None,
            marked: None,
            steps: 0,
        };
        let mut s = *start;
        let Ok(mut dy) = model.dynamics(s.q, s.qd) else {
            run.fell = Some(0);
            return Ok(run.counted(&self.rollout_steps));
        };
        // How far the reference's changes have moved the wheel-angle reference from θw0 + ω t.
        let mut shift = 0.0;
        for (k, residual) in plan.iter().enumerate() {
            if k == mark {
                run.marked = Some(run.cost);
            }
            if run.cost >= bound {
                return Ok(run.counted(&self.rollout_steps));
            }
            interrupt::poll()?;
            run.steps += 1;
            let t = t0 + k as f64 * dt;
            let omega = self.foresight.omega_at(k, own);
            let nominal = self.nominal_for(omega);
            let wheel_error = s.q[idx::TH_W] - (self.lqr.theta_w0() + own * t) - shift;
            let terms = AllocationTerms::new(&dy, &model.params);
            let cmd = self.limited(&nominal.torque_with(model, &terms, &s.q, &s.qd, wheel_error), residual);
            let Some((next, next_dy)) = self.pushed_step(model, s, dy, &cmd, self.foresight.force_at(k)) else {
                run.fell = Some(k);
                return Ok(run.counted(&self.rollout_steps));
            };
            (s, dy) = (next, next_dy);
            shift += (omega - own) * dt;
            run.cost += self.step_cost_at(model, &s, residual, nominal, omega);
        }
        if plan.len() == mark {
            run.marked = Some(run.cost);
        }
        Ok(run.counted(&self.rollout_steps))
    }

    /// One control step from `s` (its unpushed dynamics `dy`) under `cmd` and a push of `force`
    /// N held over it, as the environment steps it: the state reached and its unpushed
    /// dynamics, or None where a sub-step left the model's reach or the episode ends there.
    fn pushed_step(
        &self,
        model: &Model,
        mut s: State,
        mut dy: Dynamics<f64>,
        cmd: &[f64; NU],
        force: f64,
    ) -> Option<(State, Dynamics<f64>)> {
        let pushed = |dy: &Dynamics<f64>| {
            let mut out = *dy;
            if force != 0.0 {
                out.push(force);
            }
            out
        };
        for _ in 0..self.settings.substeps() {
            let applied = self.rule.apply(&pushed(&dy), &model.params, cmd);
            s = rk4_step_from(
                &model.pushed(force),
                &s,
                applied.qdd,
                &applied.tau,
                self.settings.physics_dt,
            )
            .ok()
            .filter(State::is_finite)?;
            dy = model.dynamics(s.q, s.qd).ok()?;
        }
        (!self.ends(model, &pushed(&dy), &s, cmd)).then_some((s, dy))
    }

    /// The cost of one planned step that ends at `s` under `residual` (`Mpc::step_cost`), of
    /// `nominal`'s posture and reference speed `omega`.
    pub(super) fn step_cost_at(
        &self,
        model: &Model,
        s: &State,
        residual: &[f64; NU],
        nominal: &dyn Nominal,
        omega: f64,
    ) -> f64 {
        let posture = nominal.posture(s.q[idx::TH_W]);
        let zs = (s.q[idx::TH_S] - posture[idx::TH_S]) / 0.05;
        let zb = (s.q[idx::TH_B] - posture[idx::TH_B]) / 0.1;
        let zv = model.params.r_w * (s.qd[idx::TH_W] - omega) / 0.25;
        let effort: f64 = residual.iter().map(|r| r * r).sum();
        zs * zs + zb * zb + 0.5 * zv * zv + 0.1 * effort
    }
}
