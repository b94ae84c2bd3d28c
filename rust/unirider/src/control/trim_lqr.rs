//! The trim-scheduled LQR with push-only allocation (spec §8.2).
