//! A rider's random stream: every draw of an episode (its body, speed, start, pushes, speed
//! changes) comes from it, so a rider's draws depend on nothing else.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The per-rider random stream: xoshiro256++ seeded from (seed, rider index), so a rider's
/// draws depend on nothing else (thread count, batch split). Both go through SplitMix64's
/// finaliser before seeding: riders with neighbouring indices then start from unrelated states
/// (xoring the index into the state directly left the first draws of all riders nearly equal).
pub fn rider_rng(seed: u64, index: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(splitmix64(seed ^ splitmix64(index)))
}

/// SplitMix64's output function of one step from state x.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from the top 53 bits (exact and portable).
pub(super) fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform on 0 … n − 1 (Lemire's multiply-shift: one draw, no modulo bias worth the name).
pub(super) fn index_below(rng: &mut Xoshiro256PlusPlus, n: usize) -> usize {
    ((rng.next_u64() as u128 * n as u128) >> 64) as usize
}

/// Uniform in [−h, h].
pub(super) fn symmetric(rng: &mut Xoshiro256PlusPlus, h: f64) -> f64 {
    h * (2.0 * uniform(rng) - 1.0)
}

/// A rider that needs a reset without having taken a step was never reset.
pub(super) fn never_reset(needs_reset: bool, steps: u64) -> bool {
    needs_reset && steps == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    pub(super) fn riders_of_one_seed_draw_unrelated_first_numbers() {
        // The first draw picks an episode's reference speed: neighbouring riders must not agree.
        let firsts: Vec<f64> = (0..64).map(|i| uniform(&mut rider_rng(3, i))).collect();
        let (lo, hi) = firsts
            .iter()
            .fold((1.0f64, 0.0f64), |(lo, hi), &u| (lo.min(u), hi.max(u)));
        assert!(hi - lo > 0.8, "first draws span only [{lo}, {hi}]");
        let below_half = firsts.iter().filter(|&&u| u < 0.5).count();
        assert!((16..=48).contains(&below_half), "{below_half} of 64 below 0.5");
        // Same (seed, index), same stream: determinism is untouched.
        assert_eq!(rider_rng(3, 5).next_u64(), rider_rng(3, 5).next_u64());
        assert_ne!(rider_rng(3, 5).next_u64(), rider_rng(4, 5).next_u64());
    }
}
