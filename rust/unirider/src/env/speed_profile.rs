//! Changes of the reference speed during an episode (task `track`): at random times the
//! reference moves to another speed of the grid, at once (a step) or one grid step at a time
//! at `speed_ramp_rate` (a ramp). The trims and controllers stay the grid's: a change is a move
//! of the rider's grid index, and the in-batch controller is the one of the new grid speed,
//! restarted so that its wheel-angle reference stays continuous (`Rider::change_speed`).
//!
//! One change is drawn at a time, when the previous one is complete (three uniforms: its start,
//! its target, its kind), from the rider's own stream; episodes without changes draw nothing.

use serde::{Deserialize, Serialize};

use crate::env::task::{EnvConfig, SpeedProfile};

/// The change under way or next: the reference moves toward grid index `target`, its next
/// move at control step `next` (the clock reaching it), then every `every` steps (0: all at
/// once, a step change).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SpeedChange {
    pub next: u64,
    pub target: usize,
    pub every: u64,
}

impl SpeedChange {
    /// The change after the one completed at control step `now` (0 at reset), from grid index
    /// `current` of `n` speeds and three uniforms in [0, 1): the delay's jitter, the target's,
    /// the kind's. None without changes (profile "none", or a grid of one speed).
    pub fn draw(cfg: &EnvConfig, now: u64, current: usize, n: usize, u: [f64; 3]) -> Option<SpeedChange> {
        if cfg.speed_profile == SpeedProfile::None || n < 2 {
            return None;
        }
        let delay = (0.5 + u[0]) * cfg.speed_change_interval;
        let next = now + ((delay / cfg.control_period).round() as u64).max(1);
        // Uniform over the other grid speeds.
        let mut target = ((u[1] * (n - 1) as f64) as usize).min(n - 2);
        if target >= current {
            target += 1;
        }
        let ramp = match cfg.speed_profile {
            SpeedProfile::Steps => false,
            SpeedProfile::Ramps => true,
            _ => u[2] < 0.5,
        };
        let every = if ramp { cfg.ramp_steps() } else { 0 };
        Some(SpeedChange { next, target, every })
    }

    /// At control step `step`: the grid index the reference moves to now (None: no move now),
    /// and whether the change is then complete.
    pub fn advance(&mut self, step: u64, current: usize) -> (Option<usize>, bool) {
        if step < self.next || current == self.target {
            return (None, current == self.target);
        }
        let to = if self.every == 0 {
            self.target
        } else if self.target > current {
            current + 1
        } else {
            current - 1
        };
        self.next = step + self.every;
        (Some(to), to == self.target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::task::Task;
    use crate::physics::params::Params;

    fn config(overrides: serde_json::Value) -> EnvConfig {
        EnvConfig::with_overrides(Task::Track, &Params::default(), &overrides).unwrap()
    }

    #[test]
    fn a_step_moves_at_once_and_a_ramp_one_grid_step_at_its_rate() {
        let cfg = config(serde_json::json!({"speed_profile": "steps"}));
        let n = cfg.speed_grid().len();
        assert_eq!(n, 31);
        let mut step = SpeedChange::draw(&cfg, 0, 10, n, [0.5, 0.99, 0.0]).unwrap();
        assert_eq!((step.next, step.target, step.every), (300, 30, 0));
        assert_eq!(step.advance(299, 10), (None, false));
        assert_eq!(step.advance(300, 10), (Some(30), true));
        let cfg = config(serde_json::json!({"speed_profile": "ramps", "speed_ramp_rate": 0.5}));
        let mut ramp = SpeedChange::draw(&cfg, 0, 10, n, [0.0, 0.0, 0.9]).unwrap();
        assert_eq!((ramp.next, ramp.target, ramp.every), (150, 0, 10));
        let mut grid = 10;
        let mut moves = vec![];
        for k in 150..300 {
            if let (Some(to), _) = ramp.advance(k, grid) {
                grid = to;
                moves.push(k);
            }
        }
        assert_eq!(grid, 0);
        assert_eq!(moves, (0..10).map(|i| 150 + 10 * i).collect::<Vec<_>>());
    }

    #[test]
    fn targets_are_the_other_speeds_and_no_profile_draws_none() {
        let cfg = config(serde_json::json!({}));
        for (u, target) in [(0.0, 0), (0.5, 16), (0.999, 30)] {
            assert_eq!(
                SpeedChange::draw(&cfg, 0, 15, 31, [0.0, u, 0.0]).unwrap().target,
                target
            );
        }
        let ride = EnvConfig::preset(Task::Ride, &Params::default());
        assert_eq!(SpeedChange::draw(&ride, 0, 3, 21, [0.0; 3]), None);
    }
}
