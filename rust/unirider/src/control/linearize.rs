//! Exact linearization of the full model (8 states [q, q̇], 3 torques) and ZOH discretization.
