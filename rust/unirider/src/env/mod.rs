//! The rider environment: task presets, reward, one Rider, the Batch (owned by the env work).
