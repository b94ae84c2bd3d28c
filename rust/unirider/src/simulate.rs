//! Open- or closed-loop simulation of one rider with RK4, recording the saddle and pedal
//! quantities at every sample: what `Model.simulate` returns. [`metrics`] summarises a run.

pub mod metrics;

use crate::control::Controller;
use crate::error::{Error, Result};
use crate::interrupt;
use crate::physics::dynamics::NU;
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::kinematics::NQ;
use crate::physics::model::Model;
use crate::physics::pedal_rule::{Applied, PedalMode, PedalRule};
use crate::physics::saddle::Saddle;

/// The longest trajectory `simulate` records (≈ 1.5 GB of samples).
pub const MAX_SAMPLES: f64 = 1e7;

/// Where the torques come from.
pub enum Torques<'a> {
    Constant([f64; NU]),
    /// One torque per integration step.
    PerStep(&'a [[f64; NU]]),
    /// A feedback controller sampled every `period` seconds, its torques held in between.
    Controller {
        controller: &'a mut dyn Controller,
        period: f64,
    },
}

/// A recorded trajectory; sample i is at `t[i]`, with the torque applied from there on (after
/// the pedal rule, when `simulate` was given one).
#[derive(Clone, Debug, Default)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub q: Vec<[f64; NQ]>,
    pub qd: Vec<[f64; NQ]>,
    pub qdd: Vec<[f64; NQ]>,
    pub tau: Vec<[f64; NU]>,
    pub saddle: Vec<Saddle>,
    pub pedal_forces: Vec<[f64; 2]>,
    /// Why the run ended before `t_end` (the state left the model's reach), if it did.
    pub stopped: Option<String>,
}

impl Trajectory {
    fn record(&mut self, model: &Model, t: f64, s: &State, tau: [f64; NU]) -> Result<()> {
        let e = model.evaluate(s.q, s.qd, tau)?;
        self.t.push(t);
        self.q.push(s.q);
        self.qd.push(s.qd);
        self.qdd.push(e.qdd);
        self.tau.push(tau);
        self.saddle.push(e.saddle);
        self.pedal_forces.push(e.pedal_forces);
        Ok(())
    }
}

/// Integrates from (q0, q̇0) to t_end with step dt. The initial state must be valid (else an
/// error); a later state outside the model's reach ends the run early, recorded in `stopped`,
/// with every sample before it kept. A caller's interrupt hook can stop a long run.
///
/// `pedal_mode`: None applies the torques as given (constant, per step or the controller's
/// held command). `Some(mode)` applies the environment's pedal rule ([`PedalRule`]) to that
/// command at every integration step, as the environment does at every physics sub-step: the
/// trajectory's `tau` (and everything evaluated under it) is then the torque applied.
pub fn simulate(
    model: &Model,
    q0: [f64; NQ],
    qd0: [f64; NQ],
    mut torques: Torques,
    t_end: f64,
    dt: f64,
    pedal_mode: Option<PedalMode>,
) -> Result<Trajectory> {
    let steps = checked_steps(&torques, t_end, dt)?;
    let rule = pedal_mode.map(|mode| PedalRule::new(mode, &model.params));
    let mut s = State::new(q0, qd0);
    model.dynamics(q0, qd0)?;
    if let Torques::Controller { controller, .. } = &mut torques {
        controller.reset(q0);
    }
    let mut commands = Commands {
        torques,
        steps,
        held: [0.0; NU],
        next_control: 0.0,
    };
    let mut traj = Trajectory::default();
    for i in 0..=steps {
        let t = i as f64 * dt;
        let tau = commands.at(model, &s, i, t, dt)?;
        crate::error::check_finite("tau", &tau)?;
        // The pedal rule turns the command into the applied torque, with q̈ under it (RK4's
        // first stage); without a rule the command is applied as given.
        let applied = rule
            .as_ref()
            .map(|rule| model.dynamics(s.q, s.qd).map(|dy| rule.apply(&dy, &model.params, &tau)))
            .transpose();
        // A state the last RK4 step reached may still be one the model cannot evaluate (a leg
        // out of reach): the samples so far are the result, and `stopped` says why it ended.
        let recorded = applied.and_then(|a| traj.record(model, t, &s, a.map_or(tau, |a| a.tau)).map(|()| a));
        let applied = match recorded {
            Ok(a) => a,
            Err(e) => {
                if i == 0 {
                    return Err(e);
                }
                traj.stopped = Some(format!("t = {t:.4} s: {e}"));
                break;
            }
        };
        if i == steps {
            break;
        }
        interrupt::poll()?;
        match next_state(model, &s, tau, applied.as_ref(), dt) {
            Ok(next) => s = next,
            Err(e) => {
                traj.stopped = Some(format!("t = {:.4} s: {e}", t + dt));
                break;
            }
        }
    }
    Ok(traj)
}

/// The integration steps from 0 to t_end, once the run's arguments are checked.
fn checked_steps(torques: &Torques, t_end: f64, dt: f64) -> Result<usize> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::Input(format!("dt = {dt} must be a positive finite time step")));
    }
    if !(t_end.is_finite() && t_end >= 0.0) {
        return Err(Error::Input(format!("t_end = {t_end} must be finite and >= 0")));
    }
    let steps = (t_end / dt).round();
    if steps > MAX_SAMPLES {
        return Err(Error::Input(format!(
            "t_end/dt = {steps:.0} steps: at most {MAX_SAMPLES:.0} samples fit in one trajectory"
        )));
    }
    let steps = steps as usize;
    match torques {
        Torques::PerStep(list) if list.len() != steps => {
            return Err(Error::Input(format!(
                "tau has {} rows but t_end/dt = {steps} steps need one torque each",
                list.len()
            )))
        }
        Torques::Controller { period, .. } if !(period.is_finite() && *period >= dt) => {
            return Err(Error::Input(format!("control period {period} must be >= dt = {dt}")))
        }
        _ => {}
    }
    Ok(steps)
}

/// The torques of a run of `steps` integration steps, a controller's command held between
/// its samples.
struct Commands<'a> {
    torques: Torques<'a>,
    steps: usize,
    held: [f64; NU],
    next_control: f64,
}

impl Commands<'_> {
    /// The command at sample i (time t, integration step dt), the state being `s`.
    fn at(&mut self, model: &Model, s: &State, i: usize, t: f64, dt: f64) -> Result<[f64; NU]> {
        Ok(match &mut self.torques {
            Torques::Constant(tau) => *tau,
            // The last sample has no step after it: it shows the last torque applied.
            Torques::PerStep(list) => list
                .get(i.min(self.steps.saturating_sub(1)))
                .copied()
                .unwrap_or([0.0; NU]),
            Torques::Controller { controller, period } => {
                // Sample on the control grid; the small slack absorbs round-off in i·dt.
                if t + 1e-9 * dt >= self.next_control {
                    self.held = controller.act(model, s.q, s.qd, t)?;
                    self.next_control += *period;
                }
                self.held
            }
        })
    }
}

/// The RK4 step from `s` under the command `tau`, or under what the pedal rule made of it
/// (`applied`, with q̈ at `s`).
fn next_state(model: &Model, s: &State, tau: [f64; NU], applied: Option<&Applied>, dt: f64) -> Result<State> {
    match applied {
        None => model.step(s, tau, dt),
        Some(a) => rk4_step_from(model, s, a.qdd, &a.tau, dt).and_then(|next| {
            if next.is_finite() {
                Ok(next)
            } else {
                Err(Error::State(format!("the step from {s:?} produced a non-finite state")))
            }
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::params::Params;

    /// Deterministic uniform numbers in [lo, hi) (xorshift64*).
    struct Draw(u64);
    impl Draw {
        fn next(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
            lo + (hi - lo) * u
        }
    }

    #[test]
    fn a_run_that_leaves_the_models_reach_keeps_its_samples() {
        let model = Model::new(Params::default()).unwrap();
        let mut draw = Draw(0x9E37_79B9_7F4A_7C15);
        let (mut valid_starts, mut stopped) = (0, 0);
        for _ in 0..2000 {
            let q0 = [
                draw.next(-3.2, 3.2),
                draw.next(-0.6, 0.6),
                draw.next(-0.6, 0.6),
                draw.next(-0.9, 0.9),
            ];
            let qd0 = [
                draw.next(-60.0, 60.0),
                draw.next(-60.0, 60.0),
                draw.next(-60.0, 60.0),
                draw.next(-60.0, 60.0),
            ];
            let tau = [
                draw.next(-150.0, 150.0),
                draw.next(-150.0, 150.0),
                draw.next(-150.0, 150.0),
            ];
            if model.evaluate(q0, qd0, tau).is_err() {
                // An invalid start is the caller's error, not a trajectory.
                assert!(simulate(&model, q0, qd0, Torques::Constant(tau), 0.01, 0.001, None).is_err());
                continue;
            }
            valid_starts += 1;
            let traj = simulate(&model, q0, qd0, Torques::Constant(tau), 0.01, 0.001, None)
                .unwrap_or_else(|e| panic!("from a valid start, {q0:?} {qd0:?} {tau:?}: {e}"));
            assert!(!traj.t.is_empty());
            assert_eq!(traj.t.len(), traj.saddle.len());
            if let Some(why) = &traj.stopped {
                stopped += 1;
                assert!(traj.t.len() < 11, "stopped ({why}) yet complete");
            } else {
                assert_eq!(traj.t.len(), 11);
            }
        }
        assert!(valid_starts > 100, "{valid_starts}");
        // Fast, random motion leaves the legs' reach within 10 ms in some of these runs.
        assert!(stopped > 0, "no run left the model's reach: the test proves nothing");
    }

    /// Both thighs pulling back hard from a trim at 4 rad/s: the feet would have to pull.
    fn pulling_run(mode: Option<PedalMode>) -> Trajectory {
        let model = Model::new(Params::default()).unwrap();
        let t = crate::control::trim::solve_trim(&model, 4.0, 1.2).unwrap();
        let tau = [t.tau[0], t.tau[1] - 60.0, t.tau[2] - 60.0];
        simulate(&model, t.q, t.qd, Torques::Constant(tau), 0.02, 0.001, mode).unwrap()
    }

    fn least_pedal_force(traj: &Trajectory) -> f64 {
        traj.pedal_forces
            .iter()
            .flatten()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn the_pedal_rule_acts_at_every_step_when_asked_for() {
        let given = pulling_run(None);
        assert!(given.stopped.is_none());
        assert!(least_pedal_force(&given) < -1.0, "the test needs a command that pulls");
        assert!(
            given.tau.iter().all(|t| *t == given.tau[0]),
            "None applies the torques as given"
        );
        // "free" applies them as given too (the same physics, q̈ through the pedal rule's path).
        let free = pulling_run(Some(PedalMode::Free));
        assert_eq!(free.tau, given.tau);
        for (a, b) in free.q.iter().zip(&given.q) {
            for k in 0..NQ {
                assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} {b:?}");
            }
        }
        // "clip" zeroes the pulling thigh torques, "project" keeps both feet pushing.
        let clip = pulling_run(Some(PedalMode::Clip));
        assert!(clip
            .tau
            .iter()
            .all(|t| t[0] == given.tau[0][0] && t[1] == 0.0 && t[2] == 0.0));
        let project = pulling_run(Some(PedalMode::Project));
        assert!(least_pedal_force(&project) > -1e-6, "{}", least_pedal_force(&project));
        assert!(project.tau.iter().any(|t| t != &given.tau[0]));
        assert_eq!(project.t.len(), given.t.len());
    }
}
