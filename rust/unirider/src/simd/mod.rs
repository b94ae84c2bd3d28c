//! The physics in SIMD lanes: four riders per instruction ([`lanes`]) and their RK4 sub-step
//! with the pedal rule ([`rk4`]), bit for bit each rider's scalar numbers. Physics only: no
//! controller, no environment (`tests/module_graph.rs` checks). The batch (`env`) and the
//! planner's rollouts (`control::mpc::lanes`) step through it.

pub mod lanes;
pub mod rk4;
