"""The project's studies, run from a checkout with ``python -m tools.<name>``: the benchmark, the soak, the
generated docs tables, the LQR report, the planner's grid, the reward's adversaries and the
sympy-generated C reference of the bare RK4 (``tools.c_reference``)."""
