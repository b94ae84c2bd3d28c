"""The project's studies, run from a checkout with ``python -m tools.<name>``: the benchmark, the soak, the
generated docs tables, the LQR report, the planner's grid and the reward's adversaries."""
