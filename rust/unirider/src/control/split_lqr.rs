//! The paper's split LQR (spec §8.1), implemented literally.
