//! Exact derivatives by forward-mode automatic differentiation.
//!
//! A [`Jet`] carries a value, its gradient with respect to N seeds, and its first and second
//! derivatives along one direction `u`: evaluating the kinematics x(q) on jets seeded with
//! `g = I`, `u = q̇` gives x, D = ∂x/∂q and the convective term Ḋq̇ = d²x(q + s q̇)/ds² in a
//! single pass. num-dual offers the gradient (`DualVec`, which is not `Copy` because its
//! derivative is an `Option`) and the directional second derivative (`Dual2`) only as
//! separate types, which would double the passes on the hot path; this 80-line type is
//! `Copy`, fixed-size and nests (a `Jet` of `Jet`s differentiates q̈ itself for linearization).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The scalar the model is written in: `f64` on the hot path, [`Jet`] to differentiate it.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
    + std::fmt::Debug
{
    /// How many riders' values one `Self` carries: 1, or 4 for the SIMD lanes' `F64x4`.
    const LANES: usize;
    fn cst(x: f64) -> Self;
    /// The plain value (the real part of every nested jet; the first lane of lanes).
    fn re(self) -> f64;
    /// The plain value of lane `i` < [`Real::LANES`] (of the only one for scalars).
    fn lane(self, i: usize) -> f64;
    fn sin_cos(self) -> (Self, Self);
    fn sqrt(self) -> Self;
    fn acos(self) -> Self;
    /// Four-quadrant arctangent of `self / x`, like `f64::atan2`.
    fn atan2(self, x: Self) -> Self;
    fn zero() -> Self {
        Self::cst(0.0)
    }
    /// The angle θ whose sine and cosine are given (s² + c² = 1): cheaper than `atan2` on
    /// jets, since dθ = c ds − s dc needs no transcendental beyond the value's.
    fn angle_of(sin: Self, cos: Self) -> Self;
    /// [`angle_of`](Real::angle_of) with the angle itself left 0: on jets its derivatives need
    /// only the sine and cosine, the value an `atan2` that the q̈-only path does without.
    fn angle_rates_of(sin: Self, cos: Self) -> Self {
        Self::angle_of(sin, cos)
    }
    /// `1 / self`: on jets one chain rule instead of a product with a reciprocal jet.
    fn recip(self) -> Self {
        Self::cst(1.0) / self
    }
}

impl Real for f64 {
    const LANES: usize = 1;
    #[inline(always)]
    fn lane(self, _i: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn re(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn acos(self) -> Self {
        f64::acos(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    #[inline(always)]
    fn angle_of(sin: Self, cos: Self) -> Self {
        f64::atan2(sin, cos)
    }
    #[inline(always)]
    fn angle_rates_of(_sin: Self, _cos: Self) -> Self {
        0.0
    }
    #[inline(always)]
    fn recip(self) -> Self {
        1.0 / self
    }
}

/// Value `v`, gradient `g` (N seeds), and first/second derivatives `d`, `h` along a direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jet<const N: usize, S: Real = f64> {
    pub v: S,
    pub g: [S; N],
    pub d: S,
    pub h: S,
}

impl<const N: usize, S: Real> Jet<N, S> {
    /// The seed for variable `i` moving with rate `rate` along the direction.
    #[inline(always)]
    pub fn variable(value: S, i: usize, rate: S) -> Self {
        let mut g = [S::zero(); N];
        g[i] = S::cst(1.0);
        Jet {
            v: value,
            g,
            d: rate,
            h: S::zero(),
        }
    }

    /// Applies a scalar function through its value and first two derivatives at `v`.
    #[inline(always)]
    fn chain(self, f0: S, f1: S, f2: S) -> Self {
        Jet {
            v: f0,
            g: self.g.map(|gi| f1 * gi),
            d: f1 * self.d,
            h: f1 * self.h + f2 * self.d * self.d,
        }
    }
}

impl<const N: usize, S: Real> Add for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut g = self.g;
        for (gi, oi) in g.iter_mut().zip(o.g) {
            *gi = *gi + oi;
        }
        Jet {
            v: self.v + o.v,
            g,
            d: self.d + o.d,
            h: self.h + o.h,
        }
    }
}

impl<const N: usize, S: Real> Sub for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self + (-o)
    }
}

impl<const N: usize, S: Real> Neg for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Jet {
            v: -self.v,
            g: self.g.map(|gi| -gi),
            d: -self.d,
            h: -self.h,
        }
    }
}

impl<const N: usize, S: Real> Mul for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut g = self.g;
        for (gi, oi) in g.iter_mut().zip(o.g) {
            *gi = self.v * oi + o.v * *gi;
        }
        Jet {
            v: self.v * o.v,
            g,
            d: self.v * o.d + o.v * self.d,
            h: self.v * o.h + self.d * o.d * 2.0 + o.v * self.h,
        }
    }
}

impl<const N: usize, S: Real> Div for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    // x / y as x · (1/y): the quotient's derivatives are the product rule's on the reciprocal.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn div(self, o: Self) -> Self {
        self * o.recip()
    }
}

impl<const N: usize, S: Real> Add<f64> for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn add(self, c: f64) -> Self {
        Jet { v: self.v + c, ..self }
    }
}

impl<const N: usize, S: Real> Sub<f64> for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, c: f64) -> Self {
        Jet { v: self.v - c, ..self }
    }
}

impl<const N: usize, S: Real> Mul<f64> for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: f64) -> Self {
        Jet {
            v: self.v * c,
            g: self.g.map(|gi| gi * c),
            d: self.d * c,
            h: self.h * c,
        }
    }
}

impl<const N: usize, S: Real> Div<f64> for Jet<N, S> {
    type Output = Self;
    #[inline(always)]
    fn div(self, c: f64) -> Self {
        self * (1.0 / c)
    }
}

impl<const N: usize, S: Real> Real for Jet<N, S> {
    const LANES: usize = S::LANES;
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.v.lane(i)
    }
    #[inline(always)]
    fn cst(x: f64) -> Self {
        Jet {
            v: S::cst(x),
            g: [S::zero(); N],
            d: S::zero(),
            h: S::zero(),
        }
    }
    #[inline(always)]
    fn re(self) -> f64 {
        self.v.re()
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.chain(s, c, -s), self.chain(c, -s, -c))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        let f1 = S::cst(0.5) / r;
        self.chain(r, f1, -f1 / self.v * 0.5)
    }
    #[inline(always)]
    fn acos(self) -> Self {
        let w = S::cst(1.0) - self.v * self.v;
        let f1 = -(S::cst(1.0) / w.sqrt());
        self.chain(self.v.acos(), f1, f1 * self.v / w)
    }
    #[inline(always)]
    fn recip(self) -> Self {
        let r = self.v.recip();
        self.chain(r, -r * r, r * r * r * 2.0)
    }
    #[inline(always)]
    fn angle_of(sin: Self, cos: Self) -> Self {
        Jet {
            v: S::angle_of(sin.v, cos.v),
            ..Self::angle_rates_of(sin, cos)
        }
    }
    #[inline(always)]
    fn angle_rates_of(sin: Self, cos: Self) -> Self {
        // θ' = c s' − s c' and θ'' = c s'' − s c'' (the s'c' terms cancel) on the unit circle.
        let (s, c) = (sin.v, cos.v);
        let mut g = sin.g;
        for (gi, ci) in g.iter_mut().zip(cos.g) {
            *gi = c * *gi - s * ci;
        }
        Jet {
            v: S::zero(),
            g,
            d: c * sin.d - s * cos.d,
            h: c * sin.h - s * cos.h,
        }
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // f(y, x) = atan2(y, x): f_y = x/r², f_x = −y/r², f_yy = −2xy/r⁴ = −f_xx, f_xy = (y²−x²)/r⁴.
        let (y, xv) = (self.v, x.v);
        let r2 = y * y + xv * xv;
        let fy = xv / r2;
        let fx = -y / r2;
        let r4 = r2 * r2;
        let fyy = -(y * xv * 2.0) / r4;
        let fxy = (y * y - xv * xv) / r4;
        let mut g = self.g;
        for (gi, xi) in g.iter_mut().zip(x.g) {
            *gi = fy * *gi + fx * xi;
        }
        Jet {
            v: y.atan2(xv),
            g,
            d: fy * self.d + fx * x.d,
            h: fy * self.h + fx * x.h + fyy * (self.d * self.d - x.d * x.d) + fxy * self.d * x.d * 2.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type J = Jet<2, f64>;

    /// f(s) along the line a + s·u, for finite-difference checks of d and h.
    fn along(f: impl Fn(f64, f64) -> f64, a: [f64; 2], u: [f64; 2], s: f64) -> f64 {
        f(a[0] + s * u[0], a[1] + s * u[1])
    }

    fn check(fj: impl Fn(J, J) -> J, f: impl Fn(f64, f64) -> f64, a: [f64; 2]) {
        let u = [0.7, -1.3];
        let x = J::variable(a[0], 0, u[0]);
        let y = J::variable(a[1], 1, u[1]);
        let out = fj(x, y);
        let e = 1e-5;
        assert!((out.v - f(a[0], a[1])).abs() < 1e-12);
        let gx = (f(a[0] + e, a[1]) - f(a[0] - e, a[1])) / (2.0 * e);
        let gy = (f(a[0], a[1] + e) - f(a[0], a[1] - e)) / (2.0 * e);
        assert!((out.g[0] - gx).abs() < 1e-7, "{} vs {gx}", out.g[0]);
        assert!((out.g[1] - gy).abs() < 1e-7, "{} vs {gy}", out.g[1]);
        let d = (along(&f, a, u, e) - along(&f, a, u, -e)) / (2.0 * e);
        let e2 = 1e-4;
        let h = (along(&f, a, u, e2) - 2.0 * along(&f, a, u, 0.0) + along(&f, a, u, -e2)) / (e2 * e2);
        assert!((out.d - d).abs() < 1e-7, "{} vs {d}", out.d);
        assert!((out.h - h).abs() < 1e-4, "{} vs {h}", out.h);
    }

    #[test]
    fn elementary_functions_match_finite_differences() {
        let a = [0.3, 0.8];
        check(
            |x, y| x * y + x / y - y * 2.0 + 1.0,
            |x, y| x * y + x / y - 2.0 * y + 1.0,
            a,
        );
        check(|x, y| x.sin_cos().0 * y.sin_cos().1, |x, y| x.sin() * y.cos(), a);
        check(|x, y| (x * x + y).sqrt(), |x, y| (x * x + y).sqrt(), a);
        check(|x, y| (x * y).acos(), |x, y| (x * y).acos(), a);
        check(|x, y| x.atan2(y), |x, y| x.atan2(y), a);
        check(|x, y| (-x).atan2(-y), |x, y| (-x).atan2(-y), a);
        let unit = |x: J, y: J| {
            let r = (x * x + y * y).sqrt();
            J::angle_of(x / r, y / r)
        };
        check(unit, |x, y| x.atan2(y), a);
        check(unit, |x, y| x.atan2(y), [-0.4, -0.9]);
    }

    #[test]
    fn nested_jets_give_second_derivatives() {
        // d/da of the gradient of sin(a·b): the inner jet's gradient differentiated again.
        type Outer = Jet<1, f64>;
        let a = Outer::variable(0.4, 0, 0.0);
        let x = Jet::<1, Outer>::variable(a, 0, Outer::cst(0.0));
        let y = Jet::<1, Outer>::cst(1.7);
        let f = (x * y).sin_cos().0; // ∂f/∂x = b cos(a b)
        let dfdx = f.g[0];
        let expected = -1.7 * 1.7 * (0.4f64 * 1.7).sin();
        assert!((dfdx.g[0] - expected).abs() < 1e-12);
    }
}
