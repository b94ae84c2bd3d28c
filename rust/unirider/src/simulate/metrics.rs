//! The measures of spec §8 item 6 for one closed-loop run, from a recorded [`Trajectory`].

use super::Trajectory;
use crate::physics::saddle::CrossingSide;

/// Survival and the saddle, pedal and torque figures of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSummary {
    /// Simulated time reached [s] (the run's length when it survived).
    pub duration: f64,
    /// Whether the run reached its end without leaving the model's reach or the saddle.
    pub survived: bool,
    /// When the rider fell: the first sample with |cp| beyond the saddle, else the time the
    /// state left the model's reach (`Trajectory::stopped` says how); None when it survived.
    pub fell_at: Option<f64>,
    pub max_abs_theta_s: f64,
    pub max_abs_cp: f64,
    /// Least pedal force over both feet and every integration step [N].
    pub min_pedal_force: f64,
    pub min_f_saddle: f64,
    /// Root mean square of (τb, τtL, τtR) over the run [N·m].
    pub torque_rms: [f64; 3],
    /// MBP/CP crossings per second (spec §5: hysteresis ε on mbp − cp, at control steps).
    pub crossings_per_second: f64,
}

/// Counts hysteresis crossings of `mbp − cp` (spec §5): a crossing is a pass from below −ε
/// to above +ε or back; NaN samples (undefined MBP) are skipped.
pub fn count_crossings(mbp_minus_cp: impl IntoIterator<Item = f64>, epsilon: f64) -> usize {
    let mut side = CrossingSide::default();
    mbp_minus_cp.into_iter().filter(|&d| side.update(epsilon, d)).count()
}

impl RunSummary {
    /// Summarises a run of planned length `t_end`, sampled every `dt`, controlled every
    /// `control_period`; it survived when it reached `t_end` with |cp| within the saddle.
    pub fn new(
        traj: &Trajectory,
        t_end: f64,
        dt: f64,
        control_period: f64,
        saddle_half_length: f64,
        epsilon: f64,
    ) -> RunSummary {
        let duration = traj.t.last().copied().unwrap_or(0.0);
        let max_abs_cp = traj.saddle.iter().map(|s| s.cp.abs()).fold(0.0, f64::max);
        let survived = traj.stopped.is_none() && duration >= t_end - 0.5 * dt && max_abs_cp <= saddle_half_length;
        let slid_off = traj
            .saddle
            .iter()
            .position(|s| s.cp.abs() > saddle_half_length)
            .map(|i| traj.t[i]);
        let fell_at = if survived { None } else { slid_off.or(Some(duration)) };
        let n = traj.tau.len().max(1) as f64;
        let torque_rms = std::array::from_fn(|u| (traj.tau.iter().map(|t| t[u] * t[u]).sum::<f64>() / n).sqrt());
        let every = ((control_period / dt).round() as usize).max(1);
        let crossings = count_crossings(traj.saddle.iter().step_by(every).map(|s| s.mbp - s.cp), epsilon);
        RunSummary {
            duration,
            survived,
            fell_at,
            max_abs_theta_s: traj.q.iter().map(|q| q[1].abs()).fold(0.0, f64::max),
            max_abs_cp,
            min_pedal_force: traj
                .pedal_forces
                .iter()
                .flatten()
                .copied()
                .fold(f64::INFINITY, f64::min),
            min_f_saddle: traj.saddle.iter().map(|s| s.f_saddle).fold(f64::INFINITY, f64::min),
            torque_rms,
            crossings_per_second: if duration > 0.0 {
                crossings as f64 / duration
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossings_need_both_sides_of_the_band() {
        let eps = 0.002;
        assert_eq!(count_crossings([0.0, 0.001, -0.001, 0.0015], eps), 0);
        assert_eq!(
            count_crossings([-0.003, 0.0, 0.003, 0.001, -0.0025, f64::NAN, 0.01], eps),
            3
        );
    }
}
