//! The rider environment (spec §5–§7 applied to episodes): task presets ([`task`]), riders
//! of different bodies ([`bodies`]), what a step returns ([`step_info`]), the reward
//! ([`reward`]), the actuator ([`actuator`]), what riders share ([`shared`]), one
//! rider in rooms ([`rider`]), pushes ([`push`]) and speed changes ([`speed_profile`]), four
//! riders' sub-steps in SIMD lanes ([`lanes`]), the riders in chunks across threads ([`chunks`])
//! and the parallel batch ([`batch`]) with its buffers ([`buffers`]).

pub mod actuator;
pub mod batch;
pub mod bodies;
pub mod buffers;
pub(crate) mod chunks;
pub(crate) mod lanes;
pub mod push;
pub mod reward;
pub mod rider;
pub mod shared;
pub mod speed_profile;
pub mod step_info;
pub mod task;

pub use batch::Batch;
pub use buffers::{Autoreset, Buffers, Outputs, Seeds};
pub use step_info::{EpisodeStats, Termination, EPISODE_FIELDS, INFO_FIELDS, INFO_SIZE, TERMINATION_NAMES};
pub use task::{EnvConfig, Start, Task};
