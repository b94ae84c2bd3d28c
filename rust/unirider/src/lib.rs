//! unirider: the Iwase-Åström human-unicycle model by the Projection Method, in pure Rust.
//!
//! Data flows one way, and each group names only the groups before it
//! (`tests/module_graph.rs` checks both the order and the absence of cycles):
//!
//! - [`physics`]: the body and what it can apply — parameters, kinematics, dynamics, the saddle
//!   and pedal forces, the pedal rule, RK4 — behind [`Model`];
//! - `simd`: the same physics for four riders per instruction (internal: the batch and the
//!   planner step through it);
//! - [`control`]: trims, orbits, the LQR baselines and the planner, behind one
//!   [`control::Controller`] trait and one registry of names ([`ControllerKind`]);
//! - [`simulate`]: one rider under a controller or a torque schedule, recorded;
//! - [`env`]: task presets, one rider's episodes and the parallel [`Batch`].
//!
//! Beside them: [`Error`]/[`Result`], the declared-once records ([`schema`]) the binding
//! exports, and Ctrl-C polling ([`interrupt`]).

pub mod control;
pub mod env;
mod error;
pub mod interrupt;
mod named;
pub mod physics;
pub mod schema;
// Public only so that the criterion benches and the integration tests can time and pin the lanes
// against the scalar path; not part of the crate's face.
#[doc(hidden)]
pub mod simd;
pub mod simulate;

pub use control::{Controller, ControllerKind};
pub use env::{Batch, EnvConfig, Task};
pub use error::{Error, Result};
pub use physics::{Body, Evaluation, MbpForce, Model, Params, PedalMode, State};
