//! The body and what it can do, with no controller in sight: the rider's parameters ([`params`],
//! from a height and mass: [`body`]) → exact derivatives ([`jet`]) → [`kinematics`] →
//! [`dynamics`] by the Projection Method → the [`saddle`] and [`pedals`] forces → [`integrate`];
//! [`model::Model`] puts them behind one validated type. What torque a body can apply is physics
//! too: a foot only pushes ([`pedal_rule`], solved by the [`push_only`] projection). The episode's
//! physical end ([`episode_end`]: a leg out of reach, the saddle lifting off) and what a rider
//! senses ([`observation`]) are read off the same state.
//!
//! Nothing here names `control`, `env` or `simulate` (`tests/module_graph.rs` checks).

pub mod body;
pub mod constraints;
pub mod dynamics;
pub mod episode_end;
pub mod integrate;
pub mod jet;
pub mod kinematics;
pub mod model;
pub mod observation;
pub mod params;
pub mod pedal_rule;
pub mod pedals;
pub mod push_only;
pub mod saddle;

pub use body::Body;
pub use integrate::State;
pub use model::{Evaluation, Model};
pub use params::{MbpForce, Params};
pub use pedal_rule::PedalMode;
