//! The screen, and its prediction kept from one control step to the next. A screen that passes
//! has simulated the plain LQR 2 · horizon steps ahead of the rider. While the rider is where
//! that prediction put it, bit for bit (no push felt, no plan applied, the planner's own model),
//! the next screen needs only the step that extends the prediction to 2 · horizon steps again:
//! a screened stretch of an episode costs one rollout step a control step, not 2 · horizon.
//!
//! A rider found off the prediction has felt something the planner did not foresee, a push:
//! the planner then plans with its rescue budget for a while (`MpcSettings::rescue_time`).
//!
//! A continued prediction is the one a fresh screen from the same state would make but for the
//! rounding of the clock its wheel reference reads (step k of a prediction made at t0 runs at
//! t0 + k · period; a fresh screen's step j at t + j · period), a difference of the last bits of
//! the reference: `tests/mpc_plans.rs` pins that the torques and the episodes ridden are those
//! of fresh screens.

use super::prediction::{Prediction, Trace};
use super::{Mpc, Run, FALL_COST};
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::model::Model;

impl Mpc {
    /// Whether the plain LQR is predicted to ride 2 · `h` steps from `start` at `t`: by the
    /// kept prediction where the rider is on it, else by a fresh screen (kept if it passes; the
    /// clairvoyant planner's rollouts see the pushes to come and keep nothing). None where it
    /// rides; else the fresh screen's run (its first `h` steps are the plain LQR's candidate).
    pub(super) fn screen(&mut self, model: &Model, start: &State, t: f64, h: usize) -> Result<Option<Run>> {
        let window = 2 * h;
        if let Some(kept) = self.prediction.take() {
            if let Some(kept) = self.continued(model, kept, start, t, window)? {
                self.prediction = Some(kept);
                return Ok(None);
            }
        }
        let check = vec![[0.0; NU]; window];
        let mut trace = Trace::default();
        let run = if self.settings.clairvoyant {
            self.simulate(model, start, t, &check, FALL_COST, h)?
        } else {
            self.simulate_traced(model, start, t, &check, FALL_COST, h, Some(&mut trace))?
        };
        if run.cost(window) >= FALL_COST {
            return Ok(Some(run));
        }
        if !self.settings.clairvoyant {
            self.prediction = Some(Prediction {
                t0: t,
                first: 1,
                ahead: trace.0.into(),
            });
        }
        Ok(None)
    }

    /// Whether the rider at `start`, `t` is off the kept prediction: where the prediction says
    /// it would be at `t`, it is not.
    pub(super) fn felt_push(&self, start: &State, t: f64) -> bool {
        let Some(p) = &self.prediction else {
            return false;
        };
        matches!(self.predicted_at(p, t), Some(i) if !on(&p.ahead[i].0, start))
    }

    /// The index in `p.ahead` of the state predicted for `t`: None unless `t` is a whole number
    /// of control steps after the prediction was made, within what it holds.
    fn predicted_at(&self, p: &Prediction, t: f64) -> Option<usize> {
        let period = self.settings.control_period;
        let steps = ((t - p.t0) / period).round();
        let whole = steps >= p.first as f64 && (t - (p.t0 + steps * period)).abs() <= 1e-9 * period;
        let i = whole.then(|| steps as usize - p.first)?;
        (i < p.ahead.len()).then_some(i)
    }

    /// The kept prediction moved on to the rider at `start`, `t`, and extended (or cut) to
    /// `window` steps ahead of it; None where the rider is not on it (or not a whole number of
    /// control steps later), or where the plain LQR falls in the extension or strays (its
    /// window costs as much as a fall).
    fn continued(
        &self,
        model: &Model,
        mut p: Prediction,
        start: &State,
        t: f64,
        window: usize,
    ) -> Result<Option<Prediction>> {
        let period = self.settings.control_period;
        let Some(i) = self.predicted_at(&p, t) else {
            return Ok(None);
        };
        if !on(&p.ahead[i].0, start) {
            return Ok(None);
        }
        p.ahead.drain(..=i);
        p.first += i + 1;
        p.ahead.truncate(window);
        let mut end = p.ahead.back().map_or(*start, |a| a.0);
        while p.ahead.len() < window {
            interrupt::poll()?;
            // The step that ends in state number first + len starts from the one before it.
            let k = p.first + p.ahead.len() - 1;
            let Ok(dy) = model.dynamics(end.q, end.qd) else {
                return Ok(None);
            };
            self.rollout_steps.add(1);
            let Some((next, _)) = self.control_step(model, end, dy, p.t0 + k as f64 * period, &[0.0; NU]) else {
                return Ok(None);
            };
            end = next;
            p.ahead.push_back((next, self.step_cost(model, &next, &[0.0; NU])));
        }
        let cost: f64 = p.ahead.iter().map(|a| a.1).sum();
        Ok((cost < FALL_COST).then_some(p))
    }
}

/// Whether the rider is at the predicted state, bit for bit.
fn on(predicted: &State, rider: &State) -> bool {
    predicted.q == rider.q && predicted.qd == rider.qd
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::mpc::MpcSettings;
    use crate::control::trim::TrimTable;
    use crate::control::Controller;
    use crate::physics::kinematics::idx;
    use crate::physics::params::Params;

    /// Riding the prediction costs one rollout step a control step and commands what a fresh
    /// screen would; a rider off it by 1e-12 rad/s, or seen at another time, is screened afresh.
    #[test]
    fn a_rider_on_the_prediction_costs_one_step_and_one_off_it_a_fresh_screen() {
        let model = Model::new(Params::default()).unwrap();
        let omega = 1.0 / model.params.r_w;
        let trim = TrimTable::new(&model, omega, 72).unwrap().at(0.4);
        let mut mpc = Mpc::new(&model, omega, MpcSettings::default()).unwrap();
        let window = 2 * mpc.settings.horizon as u64;
        mpc.reset(trim.q);
        mpc.act(&model, trim.q, trim.qd, 0.0).unwrap();
        assert_eq!(mpc.rollout_steps(), window, "a fresh screen that passes");
        let mut t = 0.0;
        for _ in 0..20 {
            let next = mpc.prediction.as_ref().expect("kept").ahead[0].0;
            t += mpc.settings.control_period;
            let mut fresh = mpc.clone();
            fresh.prediction = None;
            let before = mpc.rollout_steps();
            let torque = mpc.act(&model, next.q, next.qd, t).unwrap();
            assert_eq!(mpc.rollout_steps() - before, 1);
            assert_eq!(torque, fresh.act(&model, next.q, next.qd, t).unwrap());
        }
        let on = mpc.prediction.as_ref().unwrap().ahead[0].0;
        let mut off = on;
        off.qd[0] += 1e-12;
        let before = mpc.rollout_steps();
        let (mut pushed, mut late) = (mpc.clone(), mpc.clone());
        pushed.act(&model, off.q, off.qd, t + 0.01).unwrap();
        late.act(&model, on.q, on.qd, t + 0.02).unwrap();
        mpc.act(&model, on.q, on.qd, t + 0.01).unwrap();
        // A copy counts from its original's count on.
        assert_eq!(pushed.rollout_steps() - before, window);
        assert_eq!(late.rollout_steps() - before, window);
        assert_eq!(mpc.rollout_steps() - before, 1);
    }

    /// A rider off the prediction has felt a push: the planner plans with its rescue budget for
    /// `rescue_time`, and only then; a rider on it feels none.
    #[test]
    fn a_push_felt_brings_the_rescue_budget_for_the_rescue_time() {
        let model = Model::new(Params::default()).unwrap();
        let omega = 1.0 / model.params.r_w;
        let trim = TrimTable::new(&model, omega, 72).unwrap().at(0.4);
        let settings = MpcSettings {
            rescue_horizon: 50,
            rescue_samples: 8,
            rescue_time: 0.05,
            ..MpcSettings::DEFAULT
        };
        let plain = (settings.horizon, settings.samples);
        let mut mpc = Mpc::new(&model, omega, settings).unwrap();
        mpc.reset(trim.q);
        mpc.act(&model, trim.q, trim.qd, 0.0).unwrap();
        let on = mpc.prediction.as_ref().expect("kept").ahead[0].0;
        let mut calm = mpc.clone();
        assert!(!calm.felt_push(&on, 0.01));
        calm.act(&model, on.q, on.qd, 0.01).unwrap();
        assert_eq!(calm.budget(0.02), plain);
        let mut pushed = on;
        pushed.qd[idx::TH_S] += 0.3;
        assert!(mpc.felt_push(&pushed, 0.01));
        mpc.act(&model, pushed.q, pushed.qd, 0.01).unwrap();
        assert_eq!(mpc.plan.len(), 50);
        assert_eq!(mpc.budget(0.05), (50, 8));
        assert_eq!(mpc.budget(0.07), plain);
    }
}
