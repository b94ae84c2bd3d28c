"""Derives the rider's q̈(q, q̇, τ) with sympy from the model spec and writes it as C.

    python -m tools.c_reference.generate               # tools/c_reference/model_terms.c (the benchmark's)
    python -m tools.c_reference.generate --legs acos   # tools/c_reference/model_terms_acos.c
    python -m tools.c_reference.generate --out X.c     # elsewhere

The derivation transcribes the spec (§3, §4), not the Rust core:

- x(q), the 30 unconstrained coordinates, as closed-form expressions of q = [θw, θs, θh, θb] and
  the body parameters (kept as symbols: the C takes them as an input array, in `PARAMS` order).
  Each leg is closed by the law of cosines with the knee in front, in one of two forms:
  `acos`, the spec read literally, θc = atan2(s_x, s_y) + β with β = acos((l_c² + |s|² − l_t²) /
  (2 l_c |s|)), s = J − x_p, the knee at x_p + l_c e(θc); or `algebraic`, the same triangle
  with the angle sum written out (e(θc) = cos β ŝ + sin β n̂), so that no inverse trigonometry
  is evaluated (the core does the same, which makes `acos` the more independent check, and
  `algebraic` the fair speed reference). θt is the angle from the knee to the hip joint; only
  the rates of θc and θt enter q̈, and sympy differentiates atan2 and acos into algebra.
- D = ∂x/∂q by `sympy.Matrix.jacobian`, Ḋq̇ as the spec defines it, d²x(q + s q̇)/ds² at s = 0.
- The Projection Method (eq. 27): Mq = DᵀMD over all 30 coordinates with M = diag(...) of eq. 8,
  the bias Dᵀh₀ − DᵀMḊq̇ (h₀: gravity and wheel–saddle friction) and DᵀB, the generalized force
  of each unit torque (τb on θb, τt on its thigh, each reacted on θh).

These 10 + 4 + 12 expressions go through `sympy.cse` into one C function, `unirider_terms`.
The 4×4 solve (Cholesky) and RK4 are hand-written C in `reference.c`, which includes this file.
The generated files are committed, so that neither the tests nor the benchmark need sympy; a
run takes a few minutes (most of it sympy's differentiation and `cse`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE

from tools.c_reference import PARAMS

HERE = Path(__file__).resolve().parent
#: Where each form is written: reference.c includes model_terms.c unless told otherwise (-DMODEL_TERMS).
OUTPUTS = {"algebraic": HERE / "model_terms.c", "acos": HERE / "model_terms_acos.c"}


def e(theta: sp.Expr) -> sp.Matrix:
    """e(θ) = [sin θ, cos θ]: up at θ = 0, forward for θ > 0 (spec §1)."""
    return sp.Matrix([sp.sin(theta), sp.cos(theta)])


def t(theta: sp.Expr) -> sp.Matrix:
    """t(θ) = [cos θ, −sin θ]: the saddle-surface tangent (spec §1)."""
    return sp.Matrix([sp.cos(theta), -sp.sin(theta)])


def leg_acos(x_p: sp.Matrix, joint: sp.Matrix, p: dict[str, sp.Symbol]) -> tuple[sp.Expr, sp.Expr, sp.Matrix]:
    """θc, θt and the knee, the spec's law of cosines read literally: the shank turned clockwise
    (towards +x, the knee in front) from the span s = J − x_p by the angle β at the pedal."""
    s = joint - x_p
    dist = sp.sqrt(s[0] ** 2 + s[1] ** 2)
    beta = sp.acos((p["l_c"] ** 2 + dist**2 - p["l_t"] ** 2) / (2 * p["l_c"] * dist))
    th_c = sp.atan2(s[0], s[1]) + beta
    knee = x_p + p["l_c"] * e(th_c)
    th_t = sp.atan2(joint[0] - knee[0], joint[1] - knee[1])
    return th_c, th_t, knee


def leg_algebraic(x_p: sp.Matrix, joint: sp.Matrix, p: dict[str, sp.Symbol]) -> tuple[sp.Expr, sp.Expr, sp.Matrix]:
    """The same triangle without inverse trigonometry: e(θc) = cos β ŝ + sin β n̂ (the angle sum
    e(α + β) written out, ŝ = s/|s| = e(α), n̂ = (ŝ_y, −ŝ_x)), with l_c cos β = (l_c² + |s|² − l_t²)/(2|s|)
    and l_c sin β = √(l_c² − (l_c cos β)²). Only the angles' rates enter q̈, and they are algebraic."""
    s = joint - x_p
    dist2 = s[0] ** 2 + s[1] ** 2
    along = (p["l_c"] ** 2 + dist2 - p["l_t"] ** 2) / (2 * dist2)  # l_c cos β / |s|
    across = sp.sqrt(p["l_c"] ** 2 / dist2 - along**2)  # l_c sin β / |s|
    offset = sp.Matrix([along * s[0] + across * s[1], along * s[1] - across * s[0]])  # l_c e(θc)
    knee = x_p + offset
    th_c = sp.atan2(offset[0], offset[1])
    th_t = sp.atan2(joint[0] - knee[0], joint[1] - knee[1])
    return th_c, th_t, knee


#: The two forms of the leg closure: `algebraic` (fast, the benchmark's) and `acos` (literal).
LEGS = {"algebraic": leg_algebraic, "acos": leg_acos}


def coordinates(q: list[sp.Symbol], p: dict[str, sp.Symbol], legs: str) -> list[sp.Expr]:
    """The 30 unconstrained coordinates in the spec's order (§2), from the kinematics of §3."""
    th_w, th_s, th_h, th_b = q
    x_w = sp.Matrix([p["r_w"] * th_w, p["r_w"]])  # rolling without slip
    x_s = x_w + p["r_s"] * e(th_s)
    phi = th_h - th_s
    arc = x_w + (p["l_s"] + p["R"]) * e(th_s) + p["R"] * phi * t(th_s)
    x_h = arc - (p["R"] - p["r_h"]) * e(th_h)
    joint = arc - (p["R"] - p["l_h"]) * e(th_h)
    x_b = joint + p["r_b"] * e(th_b)
    x = [th_w, th_s, th_h, th_b, *x_w, *x_s, *x_h, *x_b]
    for side in (1, -1):  # left pedal at +r_p e(θw), right at −r_p e(θw)
        x_p = x_w + side * p["r_p"] * e(th_w)
        th_c, th_t, knee = LEGS[legs](x_p, joint, p)
        x_c = x_p + p["r_c"] / p["l_c"] * (knee - x_p)  # x_p + r_c e(θc)
        x_t = knee + p["r_t"] / p["l_t"] * (joint - knee)  # knee + r_t e(θt)
        x += [*x_t, th_t, *x_c, th_c, *x_p, th_c]  # θp = θc
    assert len(x) == 30
    return x


def derive(legs: str = "algebraic") -> tuple[list[sp.Symbol], list[sp.Symbol], list[sp.Symbol], list[sp.Expr]]:
    """Symbols (params, q, q̇) and the 26 outputs: Mq's upper triangle (row-major), bias, DᵀB."""
    p = {name: sp.Symbol(name, real=True) for name in PARAMS}
    q = list(sp.symbols("q0:4", real=True))
    qd = list(sp.symbols("qd0:4", real=True))
    s = sp.Symbol("s", real=True)
    x = sp.Matrix(coordinates(q, p, legs))
    d = x.jacobian(q)  # D = ∂x/∂q, 30 × 4
    moving = {qi: qi + s * vi for qi, vi in zip(q, qd, strict=True)}
    convective = [sp.diff(xi.subs(moving), s, 2).subs(s, 0) for xi in x]  # Ḋq̇ = d²x(q + s q̇)/ds²|₀
    leg = ["m_t", "m_t", "J_t", "m_c", "m_c", "J_c", "m_p", "m_p", "J_p"]
    names = ["J_w", "J_s", "J_h", "J_b", "m_w", "m_w", "m_s", "m_s", "m_h", "m_h", "m_b", "m_b", *leg, *leg]
    mass = [p[n] for n in names]
    h0 = [sp.Integer(0)] * 30
    friction = p["C_ws"] * (qd[0] - qd[1])
    h0[0], h0[1] = -friction, friction
    for i in (5, 7, 9, 11, 13, 16, 19, 22, 25, 28):  # every y: gravity
        h0[i] = -mass[i] * p["g"]
    mq = [sum(d[i, a] * mass[i] * d[i, b] for i in range(30)) for a in range(4) for b in range(a, 4)]
    bias = [sum(d[i, a] * (h0[i] - mass[i] * convective[i]) for i in range(30)) for a in range(4)]
    acted = (3, 14, 23)  # τb on θb, τtL on θtL, τtR on θtR; each reacted on θh (x index 2)
    actuation = [d[j, a] - d[2, a] for a in range(4) for j in acted]
    return [p[n] for n in PARAMS], q, qd, [*mq, *bias, *actuation]


class Printer(C99CodePrinter):
    """C99, with small integer and half-integer powers as products and `sqrt` (gcc turns only
    pow(x, 2) into a product without -ffast-math; pow(x, 3/2) would stay a libm call)."""

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, exponent = expr.as_base_exp()
        if exponent.is_Rational and exponent.q in (1, 2) and 1 < abs(exponent) <= 4:
            whole, half = divmod(int(2 * abs(exponent)), 2)
            term = self.parenthesize(base, PRECEDENCE["Mul"], strict=True)
            factors = [term] * whole + ([f"sqrt({self._print(base)})"] if half else [])
            # Parenthesized: the Mul printer puts a Pow unparenthesized after a '/' (x/y**2).
            product = "*".join(factors)
            return f"({product})" if exponent > 0 else f"(1.0/({product}))"
        return super()._print_Pow(expr)


def emit(params: list[sp.Symbol], q: list[sp.Symbol], qd: list[sp.Symbol], outputs: list[sp.Expr], legs: str) -> str:
    """`void unirider_terms(p, q, qd, mq, bias, act)`: the outputs through `sympy.cse`, as C99."""
    replacements, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("w"), optimizations="basic")
    inputs = {sym: sp.Symbol(f"p[{k}]") for k, sym in enumerate(params)}
    inputs.update({sym: sp.Symbol(f"q[{k}]") for k, sym in enumerate(q)})
    inputs.update({sym: sp.Symbol(f"qd[{k}]") for k, sym in enumerate(qd)})
    printer = Printer()
    body = [
        f"    const double {printer.doprint(w)} = {printer.doprint(expr.xreplace(inputs))};" for w, expr in replacements
    ]
    targets = [f"mq[{k}]" for k in range(10)] + [f"bias[{k}]" for k in range(4)] + [f"act[{k}]" for k in range(12)]
    body += [
        f"    {name} = {printer.doprint(expr.xreplace(inputs))};" for name, expr in zip(targets, reduced, strict=True)
    ]
    names = ", ".join(f'"{n}"' for n in PARAMS)
    head = (
        f"/* Generated by `python -m tools.c_reference.generate --legs {legs}` (sympy {sp.__version__}): do not edit."
    )
    return f"""{head}
 *
 * The rider's equations of motion by the Projection Method (spec §3-4, paper eq. 27),
 * derived symbolically in tools/c_reference/generate.py ({legs} leg closure) and reduced by sympy.cse
 * ({len(replacements)} common subexpressions): Mq q̈ = bias + act τ.
 *   p:    the {len(PARAMS)} body parameters, in unirider_param_names' order
 *   q:    [θw, θs, θh, θb];  qd: their rates
 *   mq:   upper triangle of Mq = DᵀMD, row-major (00 01 02 03 11 12 13 22 23 33)
 *   bias: Dᵀh − DᵀMḊq̇ at τ = 0 (gravity, wheel-saddle friction, velocity terms)
 *   act:  DᵀB, row-major 4 × 3 (columns τb, τtL, τtR)
 * NaN where a leg cannot reach its pedal (the root or acos of a number out of its domain).
 */
#include <math.h>

#define UNIRIDER_NP {len(PARAMS)}

const char *const unirider_param_names[UNIRIDER_NP] = {{{names}}};

static void unirider_terms(const double *restrict p, const double *restrict q, const double *restrict qd,
                           double *restrict mq, double *restrict bias, double *restrict act) {{
{chr(10).join(body)}
}}
"""


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tools.c_reference.generate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ap.add_argument("--legs", choices=sorted(LEGS), default="algebraic", help="the form of the leg closure")
    ap.add_argument("--out", type=Path, help="the C file to write (default: model_terms.c, or model_terms_acos.c)")
    args = ap.parse_args(argv)
    args.out = args.out or OUTPUTS[args.legs]
    t0 = time.perf_counter()
    source = emit(*derive(args.legs), args.legs)
    # Written beside the target and renamed: an interrupted run leaves the old file.
    fd, tmp = tempfile.mkstemp(dir=args.out.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(source)
        os.chmod(tmp, 0o644)
        os.replace(tmp, args.out)
    except BaseException:
        os.unlink(tmp)
        raise
    print(f"wrote {args.out} ({len(source.splitlines())} lines) in {time.perf_counter() - t0:.1f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
