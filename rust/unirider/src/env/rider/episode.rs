//! The episode's course: its start (body, speed, posture and noise, drawn from the rider's
//! stream), its pushes and its reference speed's changes, and the in-batch controller that
//! follows the reference.

use std::f64::consts::TAU;

use super::foresight::next_speed_change;
use super::random::{index_below, symmetric, uniform};
use super::Rider;
use crate::env::actuator::Muscles;
use crate::env::push::Push;
use crate::env::reward::Crossings;
use crate::env::shared::Shared;
use crate::env::speed_profile::SpeedChange;
use crate::env::step_info::{EpisodeAccumulator, Termination};
use crate::env::task::Start;
use crate::error::{Error, Result};
use crate::physics::dynamics::NU;
use crate::physics::integrate::State;
use crate::physics::kinematics::{idx, NQ};

impl Rider {
    /// Draws a start: with bodies, the episode's body (uniform on the grid, one draw before
    /// everything else, so that a batch without bodies draws as it always did); then the trim of
    /// a grid speed at a random crank angle plus uniform noise, redrawn (at most 64 times) until
    /// it is a valid, non-terminal state.
    pub(super) fn draw_start(&mut self, sh: &Shared) -> (State, [f64; NU]) {
        let cfg = &sh.cfg;
        if sh.has_bodies() {
            self.body = index_below(&mut self.rng, sh.cells.len());
        }
        let cell = &sh.cells[self.body];
        self.grid = index_below(&mut self.rng, cell.grid.omegas.len());
        let omega = cell.grid.omegas[self.grid];
        self.omega_ref = omega;
        let mut fallback = None;
        for _ in 0..64 {
            let (q, qd, tau) = match cfg.start {
                Start::Trim => {
                    let trim = cell.grid.trims[self.grid].at(TAU * uniform(&mut self.rng));
                    (trim.q, trim.qd, trim.tau)
                }
                Start::Upright => ([0.0; NQ], [omega, 0.0, 0.0, 0.0], [0.0; NU]),
                Start::Orbit => {
                    let orbit = &cell.grid.orbits[self.grid];
                    let k = index_below(&mut self.rng, orbit.n);
                    (orbit.q[k], orbit.qd[k], orbit.tau[k])
                }
            };
            fallback.get_or_insert((State::new(q, qd), tau));
            let r = &mut self.rng;
            let d_theta_s = symmetric(r, cfg.noise_theta_s);
            let d_phi = symmetric(r, cfg.noise_phi);
            let d_theta_b = symmetric(r, cfg.noise_theta_b);
            let d_theta_w_dot = symmetric(r, cfg.noise_theta_w_dot);
            let d_theta_s_dot = symmetric(r, cfg.noise_theta_s_dot);
            let d_phi_dot = symmetric(r, cfg.noise_phi_dot);
            let d_theta_b_dot = symmetric(r, cfg.noise_theta_b_dot);
            let q = [q[0], q[1] + d_theta_s, q[2] + d_theta_s + d_phi, q[3] + d_theta_b];
            let qd = [
                qd[0] + d_theta_w_dot,
                qd[1] + d_theta_s_dot,
                qd[2] + d_theta_s_dot + d_phi_dot,
                qd[3] + d_theta_b_dot,
            ];
            let s = State::new(q, qd);
            if let Ok(dy) = cell.model.dynamics(q, qd) {
                let (readout, _) = self.read(sh, &dy, &tau);
                if self.termination(sh, &s, &readout) == Termination::None {
                    return (s, tau);
                }
            }
        }
        fallback.expect("at least one draw")
    }

    /// Starts an episode; writes the observation (and the info when given). Fails only where
    /// the in-batch controller of its speed cannot be built (or is interrupted building).
    pub fn reset(&mut self, sh: &Shared, obs: &mut [f32], info: Option<&mut [f64]>) -> Result<()> {
        let (s, tau0) = self.draw_start(sh);
        self.state = s;
        self.steps = 0;
        self.theta_w0 = s.q[idx::TH_W];
        self.q0 = s.q;
        self.prev_action = [0.0; NU];
        self.needs_reset = false;
        self.push = self.draw_push(sh, None);
        self.speed_change = self.draw_speed_change(sh);
        // The muscles start at rest under the start posture's trim torques.
        let tau_max = &self.cell(sh).actuation.tau_max;
        self.muscles = match self.cell(sh).actuation.muscle {
            Some(_) => Muscles::steady(&std::array::from_fn(|k| (tau0[k] / tau_max[k]).clamp(-1.0, 1.0))),
            None => Muscles::default(),
        };
        self.start_controller(sh)?;
        self.episode = EpisodeAccumulator::default();
        self.episode
            .sample(&s.q, self.reference_posture(sh, s.q[idx::TH_W])[idx::TH_S]);
        // The start is observed under the start posture's trim torques.
        let readout = self
            .cell(sh)
            .model
            .dynamics(s.q, s.qd)
            .map(|dy| self.read(sh, &dy, &tau0).0)
            .unwrap_or_default();
        self.crossings = Crossings::new(&sh.cfg, readout.saddle.mbp - readout.saddle.cp);
        self.write_observation(sh, &readout);
        obs.copy_from_slice(self.observation(sh));
        if let Some(info) = info {
            let mut row = self.state_info(sh, &readout);
            [row.tau_b, row.tau_tL, row.tau_tR] = tau0;
            [row.tau_cmd_b, row.tau_cmd_tL, row.tau_cmd_tR] = tau0;
            row.write(info);
        }
        Ok(())
    }

    /// The push after `previous` (the episode's first when None), three uniforms from the
    /// rider's stream; nothing is drawn without pushes, so such episodes draw as they always did.
    pub(super) fn draw_push(&mut self, sh: &Shared, previous: Option<Push>) -> Option<Push> {
        Push::draw(&sh.cfg, previous.as_ref(), || uniform(&mut self.rng))
    }

    /// The speed change after now (the episode's first at reset), three uniforms from the
    /// rider's stream; nothing is drawn without speed changes.
    pub(super) fn draw_speed_change(&mut self, sh: &Shared) -> Option<SpeedChange> {
        let n = self.cell(sh).grid.omegas.len();
        next_speed_change(&sh.cfg, self.steps, self.grid, n, &mut self.rng)
    }

    /// At the end of a step, the reference speed's next move if one is due (and the next
    /// change drawn once this one is complete).
    pub(super) fn advance_speed(&mut self, sh: &Shared) -> Result<()> {
        let Some(mut change) = self.speed_change else {
            return Ok(());
        };
        let (to, done) = change.advance(self.steps, self.grid);
        if let Some(grid) = to {
            self.change_speed(sh, grid)?;
        }
        self.speed_change = if done { self.draw_speed_change(sh) } else { Some(change) };
        Ok(())
    }

    /// Moves the reference to grid speed `grid`: the wheel-angle reference θw0 + ω_ref t stays
    /// continuous (θw0 is shifted), and the in-batch controller becomes the new speed's,
    /// restarted with that reference (the trim LQR so follows its schedule along the reference).
    pub(super) fn change_speed(&mut self, sh: &Shared, grid: usize) -> Result<()> {
        let t = self.time(&sh.cfg);
        let reference = self.theta_w0 + self.omega_ref * t;
        self.grid = grid;
        self.omega_ref = self.cell(sh).grid.omegas[grid];
        self.theta_w0 = reference - self.omega_ref * t;
        self.q0[idx::TH_W] = self.theta_w0;
        self.start_controller(sh)
    }

    /// A push of `impulse` N·s (+ forward) on the upper body from the next step on, held over
    /// `push_duration`, in place of any push under way or due (the episode's draws go on from
    /// it once it is over). For a user's push on a riding rider (the live page).
    pub fn push_now(&mut self, sh: &Shared, impulse: f64) -> Result<()> {
        self.push = Some(Push::given(&sh.cfg, self.steps, impulse)?);
        Ok(())
    }

    /// Moves the reference speed to the grid's ground speed `speed` (m/s) now, as the speed
    /// profile does (`change_speed`): the in-batch controller becomes that speed's. The
    /// observation shows the new reference from the next step on. Refuses a speed off the grid.
    pub fn set_speed(&mut self, sh: &Shared, speed: f64) -> Result<()> {
        let cell = self.cell(sh);
        let r_w = cell.model.params.r_w;
        let grid = cell.grid.omegas.iter().position(|w| (w * r_w - speed).abs() < 1e-6);
        let Some(grid) = grid else {
            let speeds: Vec<String> = cell.grid.omegas.iter().map(|w| format!("{:.3}", w * r_w)).collect();
            return Err(Error::Input(format!(
                "speed = {speed} m/s is not on the task's speed grid ({} m/s)",
                speeds.join(", ")
            )));
        };
        self.change_speed(sh, grid)
    }

    /// The in-batch controller of the rider's speed, restarted from its start (none where the
    /// cell's cannot be built: the error says why).
    pub(super) fn start_controller(&mut self, sh: &Shared) -> Result<()> {
        self.controller = None;
        self.controller = self.cell(sh).controller(&sh.cfg, self.grid)?.map(|c| c.boxed_clone());
        if let Some(c) = self.controller.as_mut() {
            c.reset(self.q0);
        }
        Ok(())
    }
}
