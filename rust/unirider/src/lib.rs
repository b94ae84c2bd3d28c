//! unirider: the Iwase-Åström human-unicycle model by the Projection Method, in pure Rust.
//!
//! Data flows one way: [`params`] (a rider's from its height and mass: [`body`]) → [`kinematics`] → [`dynamics`] → [`saddle`], [`pedals`] →
//! [`integrate`]; [`model::Model`] puts them behind one validated type. No module imports one
//! that imports it back, directly or around a ring (`tests/module_graph.rs` checks both crates).

pub mod body;
pub mod cache;
pub mod constraints;
pub mod control;
pub mod dynamics;
pub mod env;
pub mod episode_end;
pub mod error;
pub mod integrate;
pub mod interrupt;
pub mod jet;
pub mod kinematics;
pub mod lanes;
pub mod lanes_rk4;
pub mod model;
pub mod named;
pub mod observation;
pub mod params;
pub mod pedals;
pub mod saddle;
pub mod schema;
pub mod simulate;

pub use body::Body;
pub use control::pedal_rule::PedalMode;
pub use error::{Error, Result};
pub use integrate::State;
pub use model::{Evaluation, Model};
pub use params::{MbpForce, Params};
