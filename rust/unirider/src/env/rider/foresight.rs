//! The episode's next control steps as the environment will draw them, for a controller that
//! asks (`Controller::foresight`: the clairvoyant planner): the pushes and the reference speed's
//! changes, drawn on copies of the rider's stream, push and speed change in the order a step's
//! end draws them (`Rider::finish_step`), so that the rider's own draws are left as they were.

use super::random::uniform;
use super::Rider;
use crate::control::Foresight;
use crate::env::push::Push;
use crate::env::shared::Shared;
use crate::env::speed_profile::SpeedChange;
use crate::env::task::{EnvConfig, SpeedProfile};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The speed change after control step `now` from grid index `grid` of `n` speeds: three
/// uniforms from `rng`, none drawn without speed changes (`Rider::draw_speed_change`).
pub(super) fn next_speed_change(
    cfg: &EnvConfig,
    now: u64,
    grid: usize,
    n: usize,
    rng: &mut Xoshiro256PlusPlus,
) -> Option<SpeedChange> {
    if cfg.speed_profile == SpeedProfile::None || n < 2 {
        return None;
    }
    let u = [0; 3].map(|_| uniform(rng));
    SpeedChange::draw(cfg, now, grid, n, u)
}

impl Rider {
    /// Fills `out` with the push force and reference speed of the next `out.steps()` control
    /// steps, the first the one about to be taken (user's pushes and speeds, given later on
    /// the live page, are no part of it).
    pub fn foresee(&self, sh: &Shared, out: &mut Foresight) {
        let omegas = &self.cell(sh).grid.omegas;
        let mut rng = self.rng.clone();
        let (mut push, mut change, mut grid) = (self.push, self.speed_change, self.grid);
        for j in 0..out.steps() {
            let step = self.steps + j as u64;
            out.force[j] = push.map_or(0.0, |p| p.force_at(step));
            out.omega[j] = omegas[grid];
            // The step's end: the reference's move, then the next push (`finish_step`).
            let now = step + 1;
            if let Some(mut c) = change {
                let (to, done) = c.advance(now, grid);
                grid = to.unwrap_or(grid);
                change = if done {
                    next_speed_change(&sh.cfg, now, grid, omegas.len(), &mut rng)
                } else {
                    Some(c)
                };
            }
            if let Some(p) = push.filter(|p| p.is_over(now)) {
                push = Push::draw(&sh.cfg, Some(&p), || uniform(&mut rng));
            }
        }
    }

    /// Tells the in-batch controller the next steps where it asks ([`Controller::foresight`]);
    /// nothing is computed for one that does not.
    ///
    /// [`Controller::foresight`]: crate::control::Controller::foresight
    pub(super) fn tell_foresight(&mut self, sh: &Shared) {
        let Some(mut controller) = self.controller.take() else {
            return;
        };
        if let Some(out) = controller.foresight() {
            self.foresee(sh, out);
        }
        self.controller = Some(controller);
    }
}
