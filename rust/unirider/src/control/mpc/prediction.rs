//! What the screen keeps of a prediction (`mpc/screen.rs`): the plain LQR's states ahead of
//! the rider, and the trace a rollout records them in.

use std::collections::VecDeque;

use crate::physics::integrate::State;

/// Each simulated step's end state and cost, in order.
#[derive(Default)]
pub(super) struct Trace(pub(super) Vec<(State, f64)>);

impl Trace {
    pub(super) fn push(&mut self, s: State, cost: f64) {
        self.0.push((s, cost));
    }
}

/// The plain LQR's predicted states ahead of the rider, from a screen that passed.
#[derive(Clone, Debug)]
pub(super) struct Prediction {
    /// When the prediction was made.
    pub(super) t0: f64,
    /// Control steps after `t0` of `ahead[0]`.
    pub(super) first: usize,
    /// The state after each predicted step, and that step's cost.
    pub(super) ahead: VecDeque<(State, f64)>,
}
