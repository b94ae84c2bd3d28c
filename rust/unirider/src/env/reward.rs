//! The reward: every term is O(1) per control step and reported on its own in the info.
//!
//! | term | per control step | default weight |
//! |---|---|---|
//! | upright   | `w_upright · exp(−½[((θs − θs*)/σs)² + ((θb − θb*)/σb)²])`, trim posture θs*, θb* | 1.0, σs = 0.05, σb = 0.1 |
//! | speed     | `w_speed · exp(−½(r_w(θ̇w − ω_ref)/σv)²)` | 0.5, σv = 0.25 m/s |
//! | crossing  | `w_crossing` for the first MBP/CP crossing (spec §5 hysteresis) of each window of `crossing_window` s | 2.0, 0.5 s |
//! | effort    | `−w_effort · mean_k (τ_k/τ_k,max)²` (applied torque, sub-step mean) | 0.2 |
//! | action rate | `−mean_k [w_action_rate ((a_k − a_k,prev)/2)² + w_action_rate_abs abs(a_k − a_k,prev)/2]` | 0.2, 3.0 |
//! | violation | `−w_violation · (pedal violation, N) / W − w_pull · mean_k abs(τ_k − τ_k,applied)/τ_k,max` (W = total weight; the second part: what the pedal rule removed) | 1.0, 2.0 |
//!
//! Why crossings are paid per window (v1), not per crossing. The paper's skilled rider is told
//! from the beginner by *whether* MBP and CP keep crossing (Figs. 5 and 16 against Fig. 6), not
//! by how often: a rider's body sways across the saddle a few times a second, while a torque
//! twitch moves the MBP at once (it is built from accelerations, eq. 3), so a dither of a few
//! N·m makes a crossing every control step. A per-crossing bonus therefore pays dither, even
//! under a rate cap (v0's token bucket: a dither fills every gap the cap leaves). Per window, a
//! rider that crosses at least once in every half second is paid in full and no policy can be
//! paid more; dither can at most fill a window the rider left empty. The action rate's
//! absolute term makes any dither cost in proportion to its amplitude, more than such a window
//! could pay (`tests/test_reward.py` plays the adversaries; the README has the table).
//! v0's rule, `crossing_pay = "bucket"`, pays each crossing up to `crossing_cap` per second.

use serde::{Deserialize, Serialize};

pub use crate::env::task::CrossingPay;
use crate::env::task::EnvConfig;
use crate::physics::saddle::CrossingSide;

/// Counts MBP/CP crossings with hysteresis (spec §5) and decides which earn the bonus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Crossings {
    side: CrossingSide,
    /// "bucket": crossings payable now.
    tokens: f64,
    pub count: u32,
    /// "window": 1 + the index of the last window that paid (0: none yet). Absent in snapshots
    /// from before the rule existed.
    #[serde(default)]
    paid_window: u64,
}

impl Crossings {
    pub fn new(cfg: &EnvConfig, mbp_minus_cp: f64) -> Crossings {
        Crossings {
            side: CrossingSide::new(cfg.crossing_epsilon, mbp_minus_cp),
            tokens: cfg.crossing_cap,
            count: 0,
            paid_window: 0,
        }
    }

    /// The window of the step that ends at control step `steps`.
    fn window(cfg: &EnvConfig, steps: u64) -> u64 {
        // Steps end at t = steps · period; the step ending at t belongs to the window holding
        // its start, so that a window of n whole steps holds exactly those n steps.
        let start = (steps.saturating_sub(1)) as f64 * cfg.control_period;
        // Below u64::MAX, so that 1 + the index (what `paid_window` holds) cannot wrap.
        ((start / cfg.crossing_window + 1e-9).floor() as u64).min(u64::MAX - 1)
    }

    /// Whether a deserialized counter could have come from [`Crossings::update`] under `cfg`
    /// by control step `steps`.
    pub fn is_valid(&self, cfg: &EnvConfig, steps: u64) -> bool {
        self.side.is_valid()
            && self.tokens.is_finite()
            && (0.0..=cfg.crossing_cap).contains(&self.tokens)
            && self.paid_window <= Self::window(cfg, steps.max(1)) + 1
    }

    /// Advances the control step that ends at step `steps`. Returns (crossed, paid): whether
    /// mbp − cp passed from one side of the ±ε band to the other, and whether the bonus is
    /// paid for it.
    pub fn update(&mut self, cfg: &EnvConfig, mbp_minus_cp: f64, steps: u64) -> (bool, bool) {
        self.tokens = (self.tokens + cfg.crossing_cap * cfg.control_period).min(cfg.crossing_cap);
        if !self.side.update(cfg.crossing_epsilon, mbp_minus_cp) {
            return (false, false);
        }
        self.count += 1;
        let paid = match cfg.crossing_pay {
            CrossingPay::Bucket => {
                let paid = self.tokens >= 1.0;
                if paid {
                    self.tokens -= 1.0;
                }
                paid
            }
            CrossingPay::Window => {
                let window = Self::window(cfg, steps) + 1;
                let paid = window > self.paid_window;
                if paid {
                    self.paid_window = window;
                }
                paid
            }
        };
        (true, paid)
    }
}

/// The reward terms of one control step (signed: penalties are ≤ 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RewardTerms {
    pub upright: f64,
    pub speed: f64,
    pub crossing: f64,
    pub effort: f64,
    pub action_rate: f64,
    pub violation: f64,
}

/// What the reward reads from one control step.
#[derive(Clone, Copy, Debug)]
pub struct StepSummary {
    pub theta_s: f64,
    pub theta_b: f64,
    /// Trim posture at the current crank angle and reference speed.
    pub theta_s_trim: f64,
    pub theta_b_trim: f64,
    pub speed_error: f64,
    pub paid_crossing: bool,
    /// Sub-step mean of Σ_k (τ_k/τ_k,max)² / 3.
    pub effort: f64,
    pub action: [f64; 3],
    pub prev_action: [f64; 3],
    /// The largest pedal violation of the step (N, ≥ 0).
    pub violation: f64,
    /// Sub-step mean of the torque the pedal rule removed, Σ_k abs(Δτ_k)/τ_k,max / 3.
    pub removed: f64,
    pub weight: f64,
    pub r_w: f64,
}

impl RewardTerms {
    pub fn new(cfg: &EnvConfig, s: &StepSummary) -> RewardTerms {
        let zs = (s.theta_s - s.theta_s_trim) / cfg.upright_theta_s_scale;
        let zb = (s.theta_b - s.theta_b_trim) / cfg.upright_theta_b_scale;
        let zv = s.r_w * s.speed_error / cfg.speed_scale;
        let rate = (0..3)
            .map(|k| {
                let d = (s.action[k] - s.prev_action[k]).abs() / 2.0;
                cfg.w_action_rate * d * d + cfg.w_action_rate_abs * d
            })
            .sum::<f64>()
            / 3.0;
        RewardTerms {
            upright: cfg.w_upright * (-0.5 * (zs * zs + zb * zb)).exp(),
            speed: cfg.w_speed * (-0.5 * zv * zv).exp(),
            crossing: if s.paid_crossing { cfg.w_crossing } else { 0.0 },
            effort: -cfg.w_effort * s.effort,
            action_rate: -rate,
            violation: -cfg.w_violation * s.violation / s.weight - cfg.w_pull * s.removed,
        }
    }

    pub fn total(&self) -> f64 {
        self.upright + self.speed + self.crossing + self.effort + self.action_rate + self.violation
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::task::Task;
    use crate::physics::params::Params;

    #[test]
    fn crossings_need_the_whole_band_and_the_bucket_caps_them() {
        let mut cfg = EnvConfig::preset(Task::Ride, &Params::default());
        cfg.crossing_pay = CrossingPay::Bucket;
        cfg.crossing_cap = 2.0;
        let mut c = Crossings::new(&cfg, 0.0);
        let mut steps = 0;
        let mut step = |c: &mut Crossings, d: f64| {
            steps += 1;
            c.update(&cfg, d, steps)
        };
        // Chatter inside the band is never a crossing.
        for d in [0.001, -0.001, 0.0015, -0.0019] {
            assert_eq!(step(&mut c, d), (false, false));
        }
        assert_eq!(step(&mut c, 0.01), (false, false)); // first side seen
        assert_eq!(step(&mut c, -0.001), (false, false));
        assert_eq!(step(&mut c, -0.01), (true, true));
        assert_eq!(step(&mut c, 0.01), (true, true));
        // The bucket (2 per second) is empty now: a third crossing within the second is unpaid.
        assert_eq!(step(&mut c, -0.01), (true, false));
        assert_eq!(c.count, 3);
        for _ in 0..60 {
            step(&mut c, -0.01);
        }
        assert_eq!(step(&mut c, 0.01), (true, true));
    }

    #[test]
    fn a_window_pays_its_first_crossing_only() {
        let cfg = EnvConfig::preset(Task::Ride, &Params::default());
        assert_eq!(
            (cfg.crossing_pay, cfg.crossing_window, cfg.control_period),
            (CrossingPay::Window, 0.5, 0.01)
        );
        let mut c = Crossings::new(&cfg, 0.01);
        // A crossing at every step of the first second: steps 1..=50 are window 0, 51..=100
        // window 1; one paid in each.
        let paid: Vec<u64> = (1..=100u64)
            .filter(|&s| {
                let d = if s % 2 == 0 { 0.01 } else { -0.01 };
                c.update(&cfg, d, s).1
            })
            .collect();
        assert_eq!(paid, vec![1, 51]);
        assert_eq!(c.count, 100);
        assert!(c.is_valid(&cfg, 100));
        // A window without a crossing pays nothing, and does not carry over.
        let mut c = Crossings::new(&cfg, 0.01);
        assert_eq!(c.update(&cfg, -0.01, 120), (true, true)); // window 2
        assert_eq!(c.update(&cfg, 0.01, 149), (true, false));
        assert_eq!(c.update(&cfg, -0.01, 151), (true, true)); // window 3
                                                              // A restored counter from the future is refused.
        assert!(!c.is_valid(&cfg, 100));
    }

    #[test]
    fn the_action_rate_is_first_order_in_a_dither() {
        let cfg = EnvConfig::preset(Task::Ride, &Params::default());
        let summary = |a: f64| StepSummary {
            theta_s: 0.0,
            theta_b: 0.0,
            theta_s_trim: 0.0,
            theta_b_trim: 0.0,
            speed_error: 0.0,
            paid_crossing: false,
            effort: 0.0,
            action: [a; 3],
            prev_action: [-a; 3],
            violation: 0.0,
            removed: 0.0,
            weight: 600.0,
            r_w: 0.3,
        };
        for a in [1e-3, 1e-2, 1e-1] {
            let rate = RewardTerms::new(&cfg, &summary(a)).action_rate;
            let expect = -(cfg.w_action_rate * a * a + cfg.w_action_rate_abs * a);
            assert!((rate - expect).abs() < 1e-15, "{a}: {rate} against {expect}");
        }
    }
    #[test]
    fn a_window_of_one_period_pays_every_crossing_and_no_window_index_wraps() {
        let mut cfg = EnvConfig::preset(Task::Ride, &Params::default());
        cfg.crossing_window = cfg.control_period;
        let mut c = Crossings::new(&cfg, 0.01);
        for steps in 1..=300u64 {
            let d = if steps % 2 == 0 { 0.01 } else { -0.01 };
            assert_eq!(c.update(&cfg, d, steps), (true, true), "step {steps}");
            assert!(c.is_valid(&cfg, steps));
        }
        // A window far below the control period (refused by the configuration, here built
        // directly): the index saturates instead of wrapping, and the counter stays valid.
        cfg.crossing_window = 1e-20;
        let mut c = Crossings::new(&cfg, 0.01);
        assert_eq!(c.update(&cfg, -0.01, 300), (true, true));
        assert!(c.is_valid(&cfg, 300), "{c:?}");
        assert_eq!(c.update(&cfg, 0.01, 301), (true, false));
        assert!(c.is_valid(&cfg, 301));
    }
}
