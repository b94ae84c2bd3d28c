"""A C reference of the rider's bare RK4: q̈ derived with sympy from the model spec, emitted as CSE'd C
(``generate``), compiled at run time and called through ctypes (``build``). The benchmark's C
reference row (``python -m tools.benchmark --c-reference``) and ``tests/test_c_reference.py`` use it."""

#: The body parameters the C takes, in this order (names as in `unirider.Model().params`).
PARAMS = (
    "g", "r_w", "m_w", "J_w", "m_s", "J_s", "r_s", "l_s", "C_ws", "R", "r_h", "l_h", "m_h", "J_h",
    "r_b", "m_b", "J_b", "l_t", "r_t", "m_t", "J_t", "l_c", "r_c", "m_c", "J_c", "m_p", "J_p", "r_p",
)  # fmt: skip
