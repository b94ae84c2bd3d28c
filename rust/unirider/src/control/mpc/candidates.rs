//! The candidates of a planning step: the warm start, the plain LQR (a zero plan), and the warm
//! start plus smooth Gaussian noise, linear between knots spread over the horizon.

use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{Mpc, Plan};
use crate::physics::dynamics::NU;

impl Mpc {
    /// The candidates of this step: the warm start, the plain LQR, the warm start plus noise
    /// (drawn from `rng`), `samples` plans of the warm start's length.
    pub(super) fn candidates(&self, rng: &mut Xoshiro256PlusPlus, samples: usize) -> Vec<Plan> {
        let set = self.settings;
        let h = self.plan.len();
        let mut out = Vec::with_capacity(samples);
        out.push(self.plan.clone());
        out.push(vec![[0.0; NU]; h]);
        while out.len() < samples {
            // Noise at the knots (spread over the horizon), linear in between.
            let knots: Vec<[f64; NU]> = (0..set.knots)
                .map(|_| std::array::from_fn(|_| set.sigma * normal(rng)))
                .collect();
            let plan = (0..h)
                .map(|k| {
                    let x = if set.knots == 1 {
                        0.0
                    } else {
                        k as f64 * (set.knots - 1) as f64 / (h - 1).max(1) as f64
                    };
                    let i = (x.floor() as usize).min(set.knots - 1);
                    let j = (i + 1).min(set.knots - 1);
                    let w = x - i as f64;
                    std::array::from_fn(|u| {
                        let noise = (1.0 - w) * knots[i][u] + w * knots[j][u];
                        (self.plan[k][u] + noise).clamp(-1.0, 1.0)
                    })
                })
                .collect();
            out.push(plan);
        }
        out
    }
}

/// A standard normal number (Box–Muller, from the top 53 bits of two draws).
fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u = |r: &mut Xoshiro256PlusPlus| ((r.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let (a, b) = (u(rng), u(rng));
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}
