//! Periodic orbits over one crank revolution (spec §8.3): riding is a periodic motion, not a
//! still posture.
//!
//! An orbit at wheel speed ω is a state x = [q, q̇] and torques held per control step, n steps
//! of `dt_control = (2π/ω)/n`, each integrated by RK4 with `substeps` sub-steps exactly as
//! `Model.simulate` does, that returns after one period to its start with θw + 2π (so the mean
//! wheel speed is exactly ω). Found by direct multiple shooting over the half revolution: the
//! model is symmetric under θw + π with the legs swapped, so the second half is the first with
//! τtL and τtR exchanged, and the shooting closes on `x_{n/2} = x_0 + π e_θw`.
//!
//! Constraints at every physics sub-step (its start, and each step's end under the step's own
//! torques, the instant before they switch): both pedal forces ≥ `pedal_min`, the saddle force ≥
//! `saddle_min`, |cp| ≤ `cp_max`, both legs within `reach_max` of their length, and
//! |τ| ≤ the model's limits. The margins are the robustness (the orbit LQR's survival depends on
//! them, not on the torque); among the orbits that meet them, the objective prefers cp near the
//! saddle's centre, then low torque.
//!
//! Solver: a sequential quadratic program with an ℓ1 exact-penalty merit and a trust region
//! (Fletcher's Sℓ1QP). Each step's sensitivity ∂x_{k+1}/∂(x_k, τ_k) and the constraints'
//! gradients are exact: the RK4 sub-steps run on jets seeded on the step's 11 inputs (the
//! model's nested jets already differentiate q̈). The objective is exactly quadratic, so each
//! subproblem is a convex QP (Gauss–Newton: no constraint curvature), solved by Clarabel, an
//! interior-point conic solver; elastic slacks make every subproblem feasible (a zero step with
//! slacks equal to the violations is a point of it). In floating point the solver can still
//! fail on badly scaled ones, so the contact margins are bounded by the rider's weight
//! ([`OrbitOptions::validate`]) and a failed subproblem is reported with the margins it had.
//!
//! The rooms, each naming only those before it: `options` (the margins and the
//! discretization), `step` (one control step on jets: its map, its sensitivities and the
//! constraints at its sub-steps), `problem` (the half orbit's nodes, objective and merit),
//! `result` (the [`Orbit`], assembled from the solved half), `sqp` (each subproblem's QP,
//! assembled and solved, and the trust-region iteration), `continuation` (the first
//! guesses, the ladder of speeds and the cache) and `transient` (the same program with fixed
//! ends: from a start onto an orbit).

mod continuation;
mod options;
mod problem;
mod result;
mod sqp;
mod step;
mod transient;

pub use continuation::{check_speed, orbit, orbit_continued, orbit_from_trims, ORBIT_SPEEDS};
pub use options::OrbitOptions;
pub use result::{Orbit, DEFECT_TOLERANCE};
pub use transient::{check_steps, transient, Transient, MAX_TRANSIENT_STEPS};
