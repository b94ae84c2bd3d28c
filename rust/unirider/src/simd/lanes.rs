//! Four riders per instruction: [`F64x4`], a [`Real`] whose value is four f64 lanes, carries
//! the model's generic code (kinematics, q̈, pedal forces, RK4) for four riders at once.
//!
//! Lanes are bit-identical to the scalar path, by construction: the vector operations are the
//! exactly rounded ones (add, sub, mul, div, sqrt; Rust never contracts a product and a sum
//! into an FMA), and every transcendental (sin, cos, acos, atan2) is the scalar routine applied
//! to each lane. So a rider's numbers do not depend on its lane, its neighbours or whether it
//! went through lanes at all, and the batch's determinism contract carries over.
//!
//! The lane code runs compiled for AVX2 where the CPU has it (detected at run time,
//! [`avx2`]): its entry point is a `#[target_feature(enable = "avx2")]` function into which
//! the `#[inline(always)]` model code is inlined and vectorised (four f64 per ymm register). The representation is a plain `[f64; 4]` rather than `wide::f64x4` or pulp's
//! types: measured in `docs/performance.md`.

use std::ops::{Add, Div, Mul, Neg, Sub};

use crate::error::Result;
use crate::physics::dynamics::{accelerations, NU};
use crate::physics::jet::Real;
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;

/// Riders per lane group.
pub const LANES: usize = 4;

/// Four f64 lanes; every operation acts on each lane alone.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct F64x4(pub [f64; LANES]);

impl F64x4 {
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        F64x4([x; LANES])
    }

    /// Applies a scalar function to each lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let a = self.0;
        F64x4([f(a[0]), f(a[1]), f(a[2]), f(a[3])])
    }

    /// Gathers lane values: lane i is `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> f64) -> Self {
        F64x4([f(0), f(1), f(2), f(3)])
    }
}

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x4 {
            type Output = Self;
            #[inline(always)]
            fn $method(self, o: Self) -> Self {
                let (a, b) = (self.0, o.0);
                F64x4([a[0] $op b[0], a[1] $op b[1], a[2] $op b[2], a[3] $op b[3]])
            }
        }
        impl $trait<f64> for F64x4 {
            type Output = Self;
            #[inline(always)]
            fn $method(self, c: f64) -> Self {
                let a = self.0;
                F64x4([a[0] $op c, a[1] $op c, a[2] $op c, a[3] $op c])
            }
        }
    };
}

lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl Neg for F64x4 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let a = self.0;
        F64x4([-a[0], -a[1], -a[2], -a[3]])
    }
}

impl Real for F64x4 {
    const LANES: usize = LANES;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        F64x4::splat(x)
    }
    /// The first lane (code that reads values per rider uses [`Real::lane`]).
    #[inline(always)]
    fn re(self) -> f64 {
        self.0[0]
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let s = self.0.map(f64::sin_cos);
        (
            F64x4([s[0].0, s[1].0, s[2].0, s[3].0]),
            F64x4([s[0].1, s[1].1, s[2].1, s[3].1]),
        )
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        // Correctly rounded in both forms (vsqrtpd and sqrtsd), so equal to the scalar's.
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn acos(self) -> Self {
        self.map(f64::acos)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        F64x4::from_fn(|i| self.0[i].atan2(x.0[i]))
    }
    #[inline(always)]
    fn angle_of(sin: Self, cos: Self) -> Self {
        sin.atan2(cos)
    }
    #[inline(always)]
    fn angle_rates_of(_sin: Self, _cos: Self) -> Self {
        F64x4::splat(0.0)
    }
    #[inline(always)]
    fn recip(self) -> Self {
        F64x4::splat(1.0) / self
    }
}

/// Whether this CPU runs the lane code as AVX2 (else the batch steps riders one at a time).
pub fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// q̈ of four riders of one model (eq. 27, torques applied as given) through lanes, on AVX2
/// where the CPU has it: each rider's `Model::accelerations` bit for bit, without its checks.
pub fn accelerations_x4(
    model: &Model,
    q: [[f64; NQ]; LANES],
    qd: [[f64; NQ]; LANES],
    tau: [[f64; NU]; LANES],
) -> Result<[[f64; NQ]; LANES]> {
    #[inline(always)]
    fn run(
        model: &Model,
        q: [[f64; NQ]; LANES],
        qd: [[f64; NQ]; LANES],
        tau: [[f64; NU]; LANES],
    ) -> Result<[[f64; NQ]; LANES]> {
        let gather = |a: &[[f64; NQ]; LANES]| std::array::from_fn(|i| F64x4::from_fn(|j| a[j][i]));
        let tau: [F64x4; NU] = std::array::from_fn(|u| F64x4::from_fn(|j| tau[j][u]));
        let a = accelerations(&model.params, model.mass(), gather(&q), gather(&qd), &tau)?;
        Ok(std::array::from_fn(|j| a.map(|v| v.0[j])))
    }
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        #[target_feature(enable = "avx,avx2")]
        unsafe fn avx(
            model: &Model,
            q: [[f64; NQ]; LANES],
            qd: [[f64; NQ]; LANES],
            tau: [[f64; NU]; LANES],
        ) -> Result<[[f64; NQ]; LANES]> {
            run(model, q, qd, tau)
        }
        // SAFETY: the CPU has AVX2.
        return unsafe { avx(model, q, qd, tau) };
    }
    run(model, q, qd, tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_apply_the_scalar_operations() {
        let a = F64x4([0.3, -1.7, 2.5e-3, 4.0]);
        let b = F64x4([1.1, 0.2, -7.0, 3.0]);
        for i in 0..LANES {
            let (x, y) = (a.0[i], b.0[i]);
            assert_eq!((a * b + a / b - b).0[i].to_bits(), (x * y + x / y - y).to_bits());
            assert_eq!(a.sin_cos().1 .0[i].to_bits(), x.cos().to_bits());
            assert_eq!(a.atan2(b).0[i].to_bits(), x.atan2(y).to_bits());
            assert_eq!((a * a).sqrt().0[i].to_bits(), (x * x).sqrt().to_bits());
        }
    }
}
