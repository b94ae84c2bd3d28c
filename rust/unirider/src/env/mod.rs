//! The rider environment (spec §5–§7 applied to episodes): task presets ([`task`]), the
//! reward ([`reward`]), one rider ([`rider`]) and the parallel batch ([`batch`]).

pub mod batch;
pub mod reward;
pub mod rider;
pub mod task;

pub use batch::{Autoreset, Batch, Buffers, Outputs, Seeds};
pub use rider::{Termination, INFO_NAMES, INFO_SIZE};
pub use task::{ControllerKind, EnvConfig, Start, Task};
