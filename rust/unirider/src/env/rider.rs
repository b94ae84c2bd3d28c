//! One rider: reset from a trim posture, then control steps in named phases — the command
//! (action, controller, limits), the sub-steps (RK4 with the pedal rule at each), the step's
//! end (readout, termination, crossing), the reward, and the outputs (observation, done flags,
//! info row, episode statistics). Allocation-free per step.

use std::f64::consts::TAU;

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::control::pedal_rule::Applied;
use crate::control::Controller;
use crate::dynamics::{Dynamics, NU};
use crate::env::actuator::Muscles;
use crate::env::push::Push;
use crate::env::reward::{Crossings, RewardTerms, StepSummary};
use crate::env::shared::{BodyCell, Shared};
use crate::env::speed_profile::SpeedChange;
use crate::env::step_info::{actuator_angles, EpisodeAccumulator, EpisodeStats, StepInfo, Termination};
use crate::env::task::{EnvConfig, Start};
use crate::episode_end::{leg_reach, termination};
use crate::error::Result;
use crate::integrate::{rk4_step_from, State};
use crate::kinematics::{idx, NQ};
use crate::observation as ob;
use crate::saddle::Saddle;

/// One rider's outputs for one step, as slices of the batch buffers.
pub struct Slot<'a> {
    pub obs: &'a mut [f32],
    pub info: &'a mut [f64],
    pub reward: &'a mut f64,
    pub terminated: &'a mut bool,
    pub truncated: &'a mut bool,
}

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
fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform on 0 … n − 1 (Lemire's multiply-shift: one draw, no modulo bias worth the name).
fn index_below(rng: &mut Xoshiro256PlusPlus, n: usize) -> usize {
    ((rng.next_u64() as u128 * n as u128) >> 64) as usize
}

/// Uniform in [−h, h].
fn symmetric(rng: &mut Xoshiro256PlusPlus, h: f64) -> f64 {
    h * (2.0 * uniform(rng) - 1.0)
}

/// A rider that needs a reset without having taken a step was never reset.
fn never_reset(needs_reset: bool, steps: u64) -> bool {
    needs_reset && steps == 0
}

/// What one evaluation at the end of a step gives the observation, reward and info.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Readout {
    pub(crate) saddle: Saddle,
    pub(crate) pedal_forces: [f64; 2],
    pub(crate) reach: f64,
}

/// The evaluation at a step's end state: the actuator angles there (the last sub-step's work)
/// and the readout under the body's torque. By [`Rider::evaluate_end`], or in lanes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EndEval {
    pub(crate) psi: [f64; NU],
    pub(crate) readout: Readout,
}

/// The torque commanded for a control step, from the action and the in-batch controller.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Command {
    /// The action clipped into [−1, 1]³, and whether it had to be.
    action: [f64; NU],
    clipped: bool,
    /// controller + action · τmax within the actuator limits (0 where not finite).
    pub(crate) tau: [f64; NU],
    /// The limits changed controller + action · τmax.
    altered: bool,
}

/// The step's end (phase 3): what the readout, termination and crossing rule found.
#[derive(Clone, Copy, Debug)]
struct StepEnd {
    readout: Readout,
    reason: Termination,
    /// mbp − cp crossed the ±ε band, and the crossing earned the bonus.
    crossed: bool,
    paid: bool,
    /// A sub-step failed: no readout (the state is the last valid one).
    failed: bool,
}

/// What the sub-steps of one control step did.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SubSteps {
    /// A sub-step left the model's reach: the state is the last valid one.
    failed: bool,
    /// The pedal rule changed the command in some sub-step.
    altered: bool,
    /// Sub-step means of Σ_k (τ_k/τ_k,max)² / 3 and of the applied torque.
    effort: f64,
    tau_mean: [f64; NU],
    /// The largest pedal violation of a sub-step (N) and how many sub-steps had one.
    violation: f64,
    violation_steps: u32,
    /// Sub-step mean of Σ_k abs(τ_k,body − τ_k,applied) / τ_k,max / 3: the part of the body's
    /// torque the pedal rule removed (a foot asked to pull).
    removed: f64,
    /// The last sub-step's torque and actuator angles before it: its work is counted with the
    /// angles at the step's end.
    last: Option<([f64; NU], [f64; NU])>,
    /// The push force held over the step (N, +x forward).
    push: f64,
}

/// The sub-steps of one control step so far.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SubStepRun {
    sub: SubSteps,
    done: usize,
    /// The last completed sub-step's torque and actuator angles before it, for its work.
    pending: Option<([f64; NU], [f64; NU])>,
}

impl SubSteps {
    /// A sub-step failed: there is no end state to evaluate.
    pub(crate) fn failed(&self) -> bool {
        self.failed
    }

    /// The push held over the step (N).
    pub(crate) fn push(&self) -> f64 {
        self.push
    }
}

impl SubStepRun {
    /// The sub-steps of a control step under a push of `push` N (0: none) held over it.
    pub(crate) fn under_push(push: f64) -> SubStepRun {
        let mut run = SubStepRun::default();
        run.sub.push = push;
        run
    }

    /// The push held over the step (N).
    pub(crate) fn push(&self) -> f64 {
        self.sub.push
    }

    pub(crate) fn finish(self) -> SubSteps {
        let mut sub = self.sub;
        sub.last = self.pending.filter(|_| !sub.failed);
        let done = self.done.max(1) as f64;
        sub.effort /= done;
        sub.removed /= done;
        sub.tau_mean = sub.tau_mean.map(|v| v / done);
        sub
    }
}

/// A rider's evolving state, serialisable (the controller is rebuilt from q0 and ω_ref).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RiderSnapshot {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    pub steps: u64,
    pub omega_ref: f64,
    pub theta_w0: f64,
    pub q0: [f64; NQ],
    pub grid: usize,
    /// The episode's body (its cell of the batch's body grid); absent in snapshots from
    /// before bodies existed, whose riders all had cell 0.
    #[serde(default)]
    pub body: usize,
    pub prev_action: [f64; NU],
    pub crossings: Crossings,
    pub rng: Xoshiro256PlusPlus,
    pub needs_reset: bool,
    pub obs: Vec<f32>,
    /// Absent in snapshots from before the statistics existed: they restart from zero.
    #[serde(default)]
    pub episode: EpisodeAccumulator,
    /// The muscles' activations (`actuator = "muscle"`; zero otherwise).
    #[serde(default)]
    pub muscles: Muscles,
    /// The episode's current or next push (`env/push.rs`); absent without pushes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub push: Option<Push>,
    /// The reference speed's change under way or next (`env/speed_profile.rs`); absent without.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_change: Option<SpeedChange>,
    /// The batch's guard, on every rider of its snapshot: a step or reset of the batch was
    /// interrupted part-way, so its riders are at different times (`Batch::snapshot`). Written
    /// only when set.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interrupted: bool,
}

pub struct Rider {
    pub state: State,
    /// Control steps since reset; t = steps · control_period.
    pub steps: u64,
    pub omega_ref: f64,
    /// θw at reset: the wheel-angle reference is θw0 + ω_ref t.
    pub theta_w0: f64,
    /// The start posture (the controller's reset point).
    q0: [f64; NQ],
    grid: usize,
    /// The episode's body: its cell in `Shared::cells` (0 without bodies).
    body: usize,
    prev_action: [f64; NU],
    crossings: Crossings,
    rng: Xoshiro256PlusPlus,
    controller: Option<Box<dyn Controller>>,
    /// Done at the last step, not reset since (for next-step autoreset).
    pub needs_reset: bool,
    /// The last observation; its first `layout.size` entries are used.
    obs: [f32; ob::MAX_SIZE],
    episode: EpisodeAccumulator,
    muscles: Muscles,
    /// The current or next push of the episode (None without pushes, or after the last).
    push: Option<Push>,
    /// The reference speed's change under way or next (None without speed changes).
    speed_change: Option<SpeedChange>,
}

impl Rider {
    pub fn new(seed: u64, index: u64) -> Rider {
        Rider {
            state: State::default(),
            steps: 0,
            omega_ref: 0.0,
            theta_w0: 0.0,
            q0: [0.0; NQ],
            grid: 0,
            body: 0,
            prev_action: [0.0; NU],
            crossings: Crossings::default(),
            rng: rider_rng(seed, index),
            controller: None,
            needs_reset: true,
            obs: [0.0; ob::MAX_SIZE],
            episode: EpisodeAccumulator::default(),
            muscles: Muscles::default(),
            push: None,
            speed_change: None,
        }
    }

    pub fn reseed(&mut self, seed: u64, index: u64) {
        self.rng = rider_rng(seed, index);
    }

    pub fn rng(&self) -> &Xoshiro256PlusPlus {
        &self.rng
    }

    pub fn set_rng(&mut self, rng: Xoshiro256PlusPlus) {
        self.rng = rng;
    }

    /// Never reset since it was made (a reset clears `needs_reset`; an ended episode has steps).
    pub fn never_reset(&self) -> bool {
        never_reset(self.needs_reset, self.steps)
    }

    /// The last observation written, in the layout of `sh`.
    pub fn observation(&self, sh: &Shared) -> &[f32] {
        &self.obs[..sh.obs_box.layout.size]
    }

    /// The statistics of the current episode (of the one just ended, until the next reset).
    pub fn episode_stats(&self) -> EpisodeStats {
        self.episode.stats()
    }

    pub fn time(&self, cfg: &EnvConfig) -> f64 {
        self.steps as f64 * cfg.control_period
    }

    /// The episode's body: its model, trims, actuation, weight and controllers.
    pub fn cell<'a>(&self, sh: &'a Shared) -> &'a BodyCell {
        &sh.cells[self.body]
    }

    /// The reward's reference posture at crank angle θw for this episode's body and speed: the
    /// speed's orbit with the "orbit" start, its trim otherwise.
    fn reference_posture(&self, sh: &Shared, theta_w: f64) -> [f64; NQ] {
        let grid = &self.cell(sh).grid;
        match grid.orbits.get(self.grid) {
            Some(orbit) => orbit.posture_at(theta_w),
            None => grid.trims[self.grid].posture_at(theta_w),
        }
    }

    /// Draws a start: with bodies, the episode's body (uniform on the grid, one draw before
    /// everything else, so that a batch without bodies draws as it always did); then the trim of
    /// a grid speed at a random crank angle plus uniform noise, redrawn (at most 64 times) until
    /// it is a valid, non-terminal state.
    fn draw_start(&mut self, sh: &Shared) -> (State, [f64; NU]) {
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

    /// Starts an episode; writes the observation (and the info when given).
    pub fn reset(&mut self, sh: &Shared, obs: &mut [f32], info: Option<&mut [f64]>) {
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
        self.start_controller(sh);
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
    }

    /// The push after `previous` (the episode's first when None), three uniforms from the
    /// rider's stream; nothing is drawn without pushes, so such episodes draw as they always did.
    fn draw_push(&mut self, sh: &Shared, previous: Option<Push>) -> Option<Push> {
        if !sh.cfg.pushes() {
            return None;
        }
        let u = [0; 3].map(|_| uniform(&mut self.rng));
        Push::draw(&sh.cfg, previous.as_ref(), u)
    }

    /// The speed change after now (the episode's first at reset), three uniforms from the
    /// rider's stream; nothing is drawn without speed changes.
    fn draw_speed_change(&mut self, sh: &Shared) -> Option<SpeedChange> {
        let n = self.cell(sh).grid.omegas.len();
        if sh.cfg.speed_profile == crate::env::task::SpeedProfile::None || n < 2 {
            return None;
        }
        let u = [0; 3].map(|_| uniform(&mut self.rng));
        SpeedChange::draw(&sh.cfg, self.steps, self.grid, n, u)
    }

    /// At the end of a step, the reference speed's next move if one is due (and the next
    /// change drawn once this one is complete).
    fn advance_speed(&mut self, sh: &Shared) {
        let Some(mut change) = self.speed_change else {
            return;
        };
        let (to, done) = change.advance(self.steps, self.grid);
        if let Some(grid) = to {
            self.change_speed(sh, grid);
        }
        self.speed_change = if done { self.draw_speed_change(sh) } else { Some(change) };
    }

    /// Moves the reference to grid speed `grid`: the wheel-angle reference θw0 + ω_ref t stays
    /// continuous (θw0 is shifted), and the in-batch controller becomes the new speed's,
    /// restarted with that reference (the trim LQR so follows its schedule along the reference).
    fn change_speed(&mut self, sh: &Shared, grid: usize) {
        let t = self.time(&sh.cfg);
        let reference = self.theta_w0 + self.omega_ref * t;
        self.grid = grid;
        self.omega_ref = self.cell(sh).grid.omegas[grid];
        self.theta_w0 = reference - self.omega_ref * t;
        self.q0[idx::TH_W] = self.theta_w0;
        self.start_controller(sh);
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
            return Err(crate::error::Error::Input(format!(
                "speed = {speed} m/s is not on the task's speed grid ({} m/s)",
                speeds.join(", ")
            )));
        };
        self.change_speed(sh, grid);
        Ok(())
    }

    /// The push force over the control step that starts now (N).
    pub(crate) fn push_force(&self) -> f64 {
        self.push.map_or(0.0, |p| p.force_at(self.steps))
    }

    fn start_controller(&mut self, sh: &Shared) {
        self.controller = self.cell(sh).controllers.get(self.grid).map(|c| c.boxed_clone());
        if let Some(c) = self.controller.as_mut() {
            c.reset(self.q0);
        }
    }

    /// Everything that evolves, for pickling and checkpoints.
    pub fn snapshot(&self, sh: &Shared) -> RiderSnapshot {
        RiderSnapshot {
            q: self.state.q,
            qd: self.state.qd,
            steps: self.steps,
            omega_ref: self.omega_ref,
            theta_w0: self.theta_w0,
            q0: self.q0,
            grid: self.grid,
            body: self.body,
            prev_action: self.prev_action,
            crossings: self.crossings,
            rng: self.rng.clone(),
            needs_reset: self.needs_reset,
            obs: self.obs[..sh.obs_box.layout.size].to_vec(),
            episode: self.episode,
            muscles: self.muscles,
            push: self.push,
            speed_change: self.speed_change,
            interrupted: false,
        }
    }

    /// Whether a snapshot fits this environment and could have come from [`Rider::snapshot`]:
    /// a restored clock, speed or state outside the episode's reach would misreport silently.
    pub fn check_snapshot(sh: &Shared, s: &RiderSnapshot) -> Result<()> {
        let bad = |what: String| Err(crate::error::Error::Input(format!("invalid rider snapshot: {what}")));
        if s.body >= sh.cells.len()
            || s.grid >= sh.cells[s.body].grid.omegas.len()
            || s.obs.len() != sh.obs_box.layout.size
        {
            return bad(
                "it does not fit this environment's configuration (body grid, speed grid, observation size)".into(),
            );
        }
        let cell = &sh.cells[s.body];
        // A rider never reset has no speed of its own yet.
        if !never_reset(s.needs_reset, s.steps) && s.omega_ref.to_bits() != cell.grid.omegas[s.grid].to_bits() {
            return bad(format!(
                "omega_ref = {} is not the speed of its grid point ({})",
                s.omega_ref, cell.grid.omegas[s.grid]
            ));
        }
        if s.steps > sh.cfg.max_steps() {
            return bad(format!(
                "steps = {} is past the episode's end ({} control steps)",
                s.steps,
                sh.cfg.max_steps()
            ));
        }
        let numbers =
            s.q.iter()
                .chain(&s.qd)
                .chain(&s.q0)
                .chain(&s.prev_action)
                .chain([&s.theta_w0]);
        if !numbers.clone().all(|v| v.is_finite()) || !s.obs.iter().all(|v| v.is_finite()) {
            return bad("it holds a non-finite number".into());
        }
        if s.prev_action.iter().any(|a| a.abs() > 1.0) || !s.crossings.is_valid(&sh.cfg, s.steps) {
            return bad("its previous action or crossing counter is out of range".into());
        }
        if !s.muscles.is_valid() || (cell.actuation.muscle.is_none() && s.muscles != Muscles::default()) {
            return bad(format!(
                "its muscle activations {:?} are not in [0, 1] (or not zero for direct actuation)",
                s.muscles.0
            ));
        }
        let ramp = sh.cfg.ramp_steps();
        if s.speed_change
            .is_some_and(|c| c.target >= cell.grid.omegas.len() || (c.every != 0 && c.every != ramp))
        {
            return bad(format!(
                "its speed change {:?} does not fit the speed grid or ramp",
                s.speed_change
            ));
        }
        if s.push.is_some_and(|p| !p.is_valid(&sh.cfg)) {
            return bad(format!("its push {:?} does not fit the push fields", s.push));
        }
        if !s.needs_reset && cell.model.dynamics(s.q, s.qd).is_err() {
            return bad(format!("its state q = {:?} is outside the model's reach", s.q));
        }
        Ok(())
    }

    /// Restores a snapshot taken from a batch with the same configuration.
    pub fn restore(&mut self, sh: &Shared, s: &RiderSnapshot) -> Result<()> {
        Self::check_snapshot(sh, s)?;
        self.state = State::new(s.q, s.qd);
        self.steps = s.steps;
        self.omega_ref = s.omega_ref;
        self.theta_w0 = s.theta_w0;
        self.q0 = s.q0;
        self.grid = s.grid;
        self.body = s.body;
        self.prev_action = s.prev_action;
        self.crossings = s.crossings;
        self.rng = s.rng.clone();
        self.needs_reset = s.needs_reset;
        self.obs[..s.obs.len()].copy_from_slice(&s.obs);
        self.episode = s.episode;
        self.muscles = s.muscles;
        self.push = s.push;
        self.speed_change = s.speed_change;
        self.start_controller(sh);
        Ok(())
    }

    /// The saddle and pedal quantities at a state for a command held there, and the torque
    /// the pedal rule makes of it.
    fn read(&self, sh: &Shared, dy: &Dynamics<f64>, cmd: &[f64; NU]) -> (Readout, Applied) {
        let cell = self.cell(sh);
        let applied = cell.actuation.pedal_rule.apply(dy, &cell.model.params, cmd);
        let saddle = Saddle::new(dy, &cell.model.params, cell.model.mass(), &applied.qdd, &applied.tau);
        (
            Readout {
                saddle,
                pedal_forces: applied.pedals,
                reach: leg_reach(&cell.model, dy),
            },
            applied,
        )
    }

    /// The torque the body produces at the step's end for a command: the command itself, or
    /// the muscles' net activation.
    pub(crate) fn body_torque(&self, sh: &Shared, cmd: &[f64; NU]) -> [f64; NU] {
        let actuation = &self.cell(sh).actuation;
        match actuation.muscle {
            Some(_) => {
                let net = self.muscles.net();
                std::array::from_fn(|k| net[k] * actuation.tau_max[k])
            }
            None => *cmd,
        }
    }

    fn termination(&self, sh: &Shared, s: &State, r: &Readout) -> Termination {
        termination(&self.cell(sh).model, &sh.cfg.limits(), s, &r.saddle, r.reach)
    }

    /// One control step with action a ∈ ℝ³ (finite; clipped into [−1, 1]³ here). Fails only
    /// when the in-batch controller is interrupted, before anything of the rider has changed.
    pub fn step(&mut self, sh: &Shared, action: &[f64], out: &mut Slot<'_>) -> Result<()> {
        let command = self.command(sh, action)?;
        let sub = self.integrate(sh, &command.tau);
        let end = self.evaluate_end(sh, &command.tau, &sub);
        self.finish_step(sh, &command, &sub, end.as_ref(), out);
        Ok(())
    }

    /// Phases 3 to 5 after the sub-steps and the evaluation at the end state (None: a
    /// sub-step or that evaluation failed); `env::lanes` runs both for four riders at once.
    pub(crate) fn finish_step(
        &mut self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        eval: Option<&EndEval>,
        out: &mut Slot<'_>,
    ) {
        self.steps += 1;
        let end = self.step_end(sh, sub, eval);
        let terms = self.reward(sh, command, sub, end.paid);
        self.prev_action = command.action;
        // The step was rewarded against the reference it was taken under; the observation
        // shows the next one's.
        self.advance_speed(sh);
        self.write_outputs(sh, command, sub, &end, &terms, out);
        if let Some(p) = self.push.filter(|p| p.is_over(self.steps)) {
            self.push = self.draw_push(sh, Some(p));
        }
    }

    /// Phase 1, the command: the action clipped into [−1, 1]³, added (times τmax) to the
    /// in-batch controller's torque, within the actuator limits.
    pub(crate) fn command(&mut self, sh: &Shared, action: &[f64]) -> Result<Command> {
        let cell = &sh.cells[self.body];
        let tau_max = &cell.actuation.tau_max;
        let raw: [f64; NU] = std::array::from_fn(|u| action[u]);
        let a = raw.map(|v| v.clamp(-1.0, 1.0));
        let base = match self.controller.as_mut() {
            Some(c) => c.act(
                &cell.model,
                self.state.q,
                self.state.qd,
                self.steps as f64 * sh.cfg.control_period,
            )?,
            None => [0.0; NU],
        };
        let tau: [f64; NU] = std::array::from_fn(|u| {
            let c = base[u] + a[u] * tau_max[u];
            if c.is_finite() {
                c.clamp(-tau_max[u], tau_max[u])
            } else {
                0.0
            }
        });
        let altered = (0..NU).any(|u| tau[u] != base[u] + a[u] * tau_max[u]);
        Ok(Command {
            action: a,
            clipped: a != raw,
            tau,
            altered,
        })
    }

    /// Phase 2, the sub-steps: RK4 over the control period with the command and any push held,
    /// through the muscles' activation dynamics when there are muscles, and the pedal rule
    /// applied at every sub-step; the episode statistics gather work, peaks, violations.
    fn integrate(&mut self, sh: &Shared, cmd: &[f64; NU]) -> SubSteps {
        let mut run = SubStepRun::under_push(self.push_force());
        for _ in 0..sh.cfg.substeps() {
            if !self.substep(sh, cmd, &mut run) {
                break;
            }
        }
        run.finish()
    }

    /// One sub-step on this rider alone; false when it failed (the state is the last valid one).
    pub(crate) fn substep(&mut self, sh: &Shared, cmd: &[f64; NU], run: &mut SubStepRun) -> bool {
        let cell = &sh.cells[self.body];
        let model = &cell.model;
        let push = run.sub.push;
        let Ok(dy) = model.dynamics_pushed(self.state.q, self.state.qd, push) else {
            run.sub.failed = true;
            return false;
        };
        let psi = actuator_angles(&dy);
        let (muscles, body) = self.substep_torque(sh, cmd);
        let applied = cell.actuation.pedal_rule.apply(&dy, &model.params, &body);
        let next = rk4_step_from(
            &model.pushed(push),
            &self.state,
            applied.qdd,
            &applied.tau,
            sh.cfg.physics_dt,
        )
        .ok()
        .filter(State::is_finite);
        self.commit_substep(sh, run, &psi, muscles, &body, &applied, next)
    }

    /// The muscles after a sub-step under a command, and the torque the body produces in it
    /// (before the pedal rule); nothing of the rider changes.
    pub(crate) fn substep_torque(&self, sh: &Shared, cmd: &[f64; NU]) -> (Muscles, [f64; NU]) {
        let actuation = &self.cell(sh).actuation;
        let tau_max = &actuation.tau_max;
        let mut muscles = self.muscles;
        let body = match &actuation.muscle {
            Some(m) => {
                let u = std::array::from_fn(|k| cmd[k] / tau_max[k]);
                let net = m.advance(&mut muscles, &u);
                std::array::from_fn(|k| net[k] * tau_max[k])
            }
            None => *cmd,
        };
        (muscles, body)
    }

    /// Takes a sub-step's results: actuator angles ψ at its start, the muscles after it, the
    /// body's torque, the pedal rule's torque, and the state after it (None: RK4 left the
    /// model's reach, the sub-step failed). False when it failed.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn commit_substep(
        &mut self,
        sh: &Shared,
        run: &mut SubStepRun,
        psi: &[f64; NU],
        muscles: Muscles,
        body: &[f64; NU],
        applied: &Applied,
        next: Option<State>,
    ) -> bool {
        let tau_max = &self.cell(sh).actuation.tau_max;
        let sub = &mut run.sub;
        if let Some((tau, before)) = run.pending.take() {
            self.episode.work(&tau, &before, psi);
        }
        self.muscles = muscles;
        sub.altered |= applied.altered;
        if applied.violation > 0.0 {
            sub.violation = sub.violation.max(applied.violation);
            sub.violation_steps += 1;
        }
        if applied.altered {
            sub.removed += (0..NU)
                .map(|k| (body[k] - applied.tau[k]).abs() / tau_max[k])
                .sum::<f64>()
                / NU as f64;
        }
        let Some(next) = next else {
            sub.failed = true;
            return false;
        };
        self.state = next;
        run.done += 1;
        self.episode.substep(&applied.tau, applied.violation);
        run.pending = Some((applied.tau, *psi));
        for ((mean, &tau), &max) in sub.tau_mean.iter_mut().zip(&applied.tau).zip(tau_max) {
            sub.effort += (tau / max).powi(2) / NU as f64;
            *mean += tau;
        }
        true
    }

    /// The evaluation at the end state of a step under command torque `cmd`: none after a
    /// failed sub-step (the state is then the last valid one) or where the model refuses it.
    pub(crate) fn evaluate_end(&self, sh: &Shared, cmd: &[f64; NU], sub: &SubSteps) -> Option<EndEval> {
        if sub.failed {
            return None;
        }
        // Under the step's push, as under its command.
        let dy = self
            .cell(sh)
            .model
            .dynamics_pushed(self.state.q, self.state.qd, sub.push)
            .ok()?;
        Some(EndEval {
            psi: actuator_angles(&dy),
            readout: self.read(sh, &dy, &self.body_torque(sh, cmd)).0,
        })
    }

    /// Phase 3, the step's end: the readout's termination and crossing, and the last sub-step's
    /// work; none without an evaluation at the end state.
    fn step_end(&mut self, sh: &Shared, sub: &SubSteps, eval: Option<&EndEval>) -> StepEnd {
        let Some(&EndEval { psi, readout }) = eval else {
            return StepEnd {
                readout: Readout::default(),
                reason: Termination::ModelFailure,
                crossed: false,
                paid: false,
                failed: true,
            };
        };
        if let Some((tau, before)) = sub.last {
            self.episode.work(&tau, &before, &psi);
        }
        let reason = self.termination(sh, &self.state, &readout);
        let (crossed, paid) = self
            .crossings
            .update(&sh.cfg, readout.saddle.mbp - readout.saddle.cp, self.steps);
        StepEnd {
            readout,
            reason,
            crossed,
            paid,
            failed: false,
        }
    }

    /// Phase 4, the reward of the step (the state is already the step's end).
    fn reward(&mut self, sh: &Shared, command: &Command, sub: &SubSteps, paid_crossing: bool) -> RewardTerms {
        let cell = &sh.cells[self.body];
        let q = &self.state.q;
        let reference = self.reference_posture(sh, q[idx::TH_W]);
        self.episode.sample(q, reference[idx::TH_S]);
        RewardTerms::new(
            &sh.cfg,
            &StepSummary {
                theta_s: q[idx::TH_S],
                theta_b: q[idx::TH_B],
                theta_s_trim: reference[idx::TH_S],
                theta_b_trim: reference[idx::TH_B],
                speed_error: self.state.qd[idx::TH_W] - self.omega_ref,
                paid_crossing,
                effort: sub.effort,
                action: command.action,
                prev_action: self.prev_action,
                violation: sub.violation,
                removed: sub.removed,
                weight: cell.weight,
                r_w: cell.model.params.r_w,
            },
        )
    }

    /// Phase 5, the outputs: the observation, the done flags, the reward, the episode
    /// statistics and the info row.
    fn write_outputs(
        &mut self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        end: &StepEnd,
        terms: &RewardTerms,
        out: &mut Slot<'_>,
    ) {
        // After a failed sub-step the saddle entries stay those of the last valid observation.
        let mut last_saddle = [0.0f32; 4];
        last_saddle.copy_from_slice(&self.obs[ob::MBP_MINUS_CP..=ob::F_SADDLE]);
        self.write_observation(sh, &end.readout);
        if end.failed {
            self.obs[ob::MBP_MINUS_CP..=ob::F_SADDLE].copy_from_slice(&last_saddle);
        }
        out.obs.copy_from_slice(self.observation(sh));

        let terminated = end.reason != Termination::None;
        let truncated = !terminated && self.steps >= sh.cfg.max_steps();
        *out.terminated = terminated;
        *out.truncated = truncated;
        *out.reward = terms.total();
        self.needs_reset = terminated || truncated;
        self.episode.step(*out.reward, end.crossed, end.paid);
        self.step_info(sh, command, sub, end, terms).write(out.info);
    }

    /// The info row of a step: the state's entries and the step's events.
    fn step_info(
        &self,
        sh: &Shared,
        command: &Command,
        sub: &SubSteps,
        end: &StepEnd,
        terms: &RewardTerms,
    ) -> StepInfo {
        StepInfo {
            crossing: end.crossed,
            action_clipped: command.clipped,
            action_altered: command.altered || sub.altered,
            pedal_violation: sub.violation,
            violation_steps: sub.violation_steps,
            tau_b: sub.tau_mean[0],
            tau_tL: sub.tau_mean[1],
            tau_tR: sub.tau_mean[2],
            tau_cmd_b: command.tau[0],
            tau_cmd_tL: command.tau[1],
            tau_cmd_tR: command.tau[2],
            termination: end.reason,
            r_upright: terms.upright,
            r_speed: terms.speed,
            r_crossing: terms.crossing,
            r_effort: terms.effort,
            r_action_rate: terms.action_rate,
            r_violation: terms.violation,
            push_force: sub.push,
            ..self.state_info(sh, &end.readout)
        }
    }

    /// The info entries that describe the current state (the step's events left at zero).
    fn state_info(&self, sh: &Shared, r: &Readout) -> StepInfo {
        let s = &r.saddle;
        let cell = self.cell(sh);
        // NaN only where no body describes the parameters (given directly, not the defaults).
        let body = cell.body.map_or((f64::NAN, f64::NAN), |b| (b.height, b.mass));
        StepInfo {
            cp: s.cp,
            mbp: s.mbp,
            mbp_w: s.mbp_w,
            mbp_h: s.mbp_h,
            mbp_b: s.mbp_b,
            mbp_q: s.mbp_q,
            tau_s: s.tau_s,
            f_saddle: s.f_saddle,
            f_saddle_t: s.f_saddle_t,
            f_paper: s.f_paper,
            pedal_force_L: r.pedal_forces[0],
            pedal_force_R: r.pedal_forces[1],
            omega_ref: self.omega_ref,
            speed: self.state.qd[idx::TH_W] * cell.model.params.r_w,
            leg_reach: r.reach,
            time: self.time(&sh.cfg),
            crossings: self.crossings.count,
            height: body.0,
            mass: body.1,
            ..StepInfo::default()
        }
    }

    /// The observation (layout in `observation.rs`), clipped into its box, never NaN.
    fn write_observation(&mut self, sh: &Shared, r: &Readout) {
        let cfg = &sh.cfg;
        let (q, qd) = (&self.state.q, &self.state.qd);
        let t = self.time(cfg);
        let mut o = [0.0f64; ob::MAX_SIZE];
        o[ob::SIN_THETA_W] = q[idx::TH_W].sin();
        o[ob::COS_THETA_W] = q[idx::TH_W].cos();
        o[ob::THETA_S] = q[idx::TH_S];
        o[ob::PHI] = q[idx::TH_H] - q[idx::TH_S];
        o[ob::THETA_B] = q[idx::TH_B];
        o[ob::THETA_W_DOT] = qd[idx::TH_W];
        o[ob::THETA_S_DOT] = qd[idx::TH_S];
        o[ob::PHI_DOT] = qd[idx::TH_H] - qd[idx::TH_S];
        o[ob::THETA_B_DOT] = qd[idx::TH_B];
        o[ob::OMEGA_REF] = self.omega_ref;
        o[ob::SPEED_ERROR] = qd[idx::TH_W] - self.omega_ref;
        o[ob::WHEEL_ERROR] = q[idx::TH_W] - (self.theta_w0 + self.omega_ref * t);
        o[ob::TIME_FRACTION] = t / cfg.time_limit;
        let d = r.saddle.mbp - r.saddle.cp;
        o[ob::MBP_MINUS_CP] = if d.is_finite() { d } else { 0.0 };
        let weight = self.cell(sh).weight;
        o[ob::PEDAL_L] = r.pedal_forces[0] / weight;
        o[ob::PEDAL_R] = r.pedal_forces[1] / weight;
        o[ob::F_SADDLE] = r.saddle.f_saddle / weight;
        o[ob::PREV_ACTION..ob::PREV_ACTION + NU].copy_from_slice(&self.prev_action);
        let layout = &sh.obs_box.layout;
        if let Some(start) = layout.activation {
            o[start..start + ob::activation::SIZE].copy_from_slice(&self.muscles.flat());
        }
        if let (Some(start), Some(body)) = (layout.body, self.cell(sh).body) {
            o[start + ob::body::HEIGHT] = body.height;
            o[start + ob::body::MASS] = body.mass;
        }
        let bounds = &sh.obs_box;
        for (((obs, &v), &low), &high) in self.obs.iter_mut().zip(&o).zip(&bounds.low).zip(&bounds.high) {
            let v = (v as f32).clamp(low, high);
            *obs = if v.is_finite() { v } else { 0.0 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn riders_of_one_seed_draw_unrelated_first_numbers() {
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
