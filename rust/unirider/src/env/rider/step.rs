//! One control step, phases 1 to 5 in order: the command, the sub-steps, the evaluation at the
//! end state, then the step's end, reward and outputs (`env::lanes` runs the middle phases for
//! four riders at once and finishes each rider here).

use super::outputs::EndEval;
use super::substeps::{Command, SubSteps};
use super::{Rider, Slot};
use crate::env::shared::Shared;
use crate::error::Result;

impl Rider {
    /// One control step with action a ∈ ℝ³ (finite; clipped into [−1, 1]³ here). Fails when
    /// the in-batch controller is interrupted, before anything of the rider has changed, or at
    /// the step's end where the controller of a new reference speed cannot be built.
    pub fn step(&mut self, sh: &Shared, action: &[f64], out: &mut Slot<'_>) -> Result<()> {
        let command = self.command(sh, action)?;
        let sub = self.integrate(sh, &command.tau);
        let end = self.evaluate_end(sh, &command.tau, &sub);
        self.finish_step(sh, &command, &sub, end.as_ref(), out)
    }

    /// Phases 3 to 5 after the sub-steps and the evaluation at the end state (None: a
    /// sub-step or that evaluation failed); `env::lanes` runs both for four riders at once.
    /// Fails only where the reference speed moves to one whose controller cannot be built.
    pub(crate) fn finish_step(
        &mut self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        eval: Option<&EndEval>,
        out: &mut Slot<'_>,
    ) -> Result<()> {
        self.steps += 1;
        let end = self.step_end(sh, sub, eval);
        let terms = self.reward(sh, command, sub, end.paid);
        self.prev_action = command.action;
        // The step was rewarded against the reference it was taken under; the observation
        // shows the next one's.
        self.advance_speed(sh)?;
        self.write_outputs(sh, command, sub, &end, &terms, out);
        if let Some(p) = self.push.filter(|p| p.is_over(self.steps)) {
            self.push = self.draw_push(sh, Some(p));
        }
        Ok(())
    }
}
