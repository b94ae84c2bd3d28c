//! Model-predictive control by predictive sampling around a nominal feedback, the trim LQR or
//! the orbit LQR (`MpcSettings::nominal`): what a controller could achieve from a start,
//! measured with the exact model.
//!
//! Every control step the planner rolls out `samples` candidate residual plans over `horizon`
//! control steps on copies of the rider — the exact model, RK4 at the environment's physics
//! step, the pedal rule at every sub-step, the environment's episode-end rules — each plan a
//! residual torque (in units of τmax) added to the nominal's command. The candidates are the
//! previous best plan shifted by a step (warm start), the plain LQR (a zero plan), and the warm
//! start plus smooth Gaussian noise (linear between `knots` knots). The cheapest plan wins; its
//! first step is applied, and it is shifted and relaxed toward the plain LQR for the next step.
//!
//! Predictive sampling (MuJoCo MPC's simplest planner) rather than MPPI or CEM: a fall is a
//! cliff in the cost, and keeping the best sample keeps a plan that survives, where weighted
//! averages of surviving and falling samples need not survive. Rollouts run in parallel with
//! rayon; the noise is drawn serially from the planner's own generator, so a plan depends on
//! the seed alone, never on the thread count.
//!
//! What makes a planning step cheaper without changing its plan (`tests/mpc_plans.rs` pins
//! the plans): the screen's prediction, kept and extended a step at a time while the rider
//! follows it (`mpc/screen.rs`); the warm start and the plain LQR are rolled out first (the
//! plain LQR's cost is the screen's first `horizon` steps, already simulated), and every other
//! candidate stops as soon as its running cost reaches the cheaper of the two, since each term
//! of the cost is nonnegative and a later candidate must cost strictly less to win; those
//! candidates roll out four at a time in SIMD lanes (`mpc/lanes.rs`), bit for bit the scalar
//! rollout's numbers.
//!
//! Clairvoyant (`MpcSettings::clairvoyant`, for the suite's ceiling, off by default): the
//! environment tells the planner the episode's next steps (`Controller::foresight`: pushes and
//! reference speeds) and every rollout runs under them, one at a time (`mpc/foresee.rs`).

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

pub use super::nominal::MpcNominal;
use super::nominal::Nominal;
use super::trim_lqr::AllocationTerms;
use super::{Controller, Foresight};
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::episode_end::{leg_reach, termination, Termination};
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::kinematics::{idx, NQ};
use crate::physics::model::Model;
use crate::physics::observation::Decoded;
use crate::physics::pedal_rule::PedalRule;
use crate::physics::saddle::Saddle;
use crate::simd::lanes::LANES;

mod candidates;
mod foresee;
mod lanes;
mod prediction;
mod screen;
mod settings;

use prediction::{Prediction, Trace};

pub use settings::MpcSettings;

/// A residual plan: one torque per planned control step, in units of τmax.
type Plan = Vec<[f64; NU]>;

/// What a rollout found: its running cost (up to where it fell or was stopped), the step at
/// which it fell, and its running cost at a marked step.
#[derive(Clone, Copy, Debug)]
struct Run {
    cost: f64,
    fell: Option<usize>,
    marked: Option<f64>,
    steps: u64,
}

impl Run {
    /// The plan's cost over `h` planned steps: a fall at step k adds `FALL_COST · (h − k)`.
    fn cost(&self, h: usize) -> f64 {
        match self.fell {
            Some(k) => self.cost + FALL_COST * (h - k) as f64,
            None => self.cost,
        }
    }

    /// The cost of the plan's first `mark` steps alone, where the rollout decided it: a fall
    /// before the mark, or a running cost at the mark (a rollout stopped early knows neither).
    fn prefix_cost(&self, mark: usize) -> Option<f64> {
        match (self.fell, self.marked) {
            (Some(k), _) if k < mark => Some(self.cost + FALL_COST * (mark - k) as f64),
            (_, marked) => marked,
        }
    }

    /// Adds the rollout's simulated control steps to its planner's count.
    fn counted(self, count: &StepCount) -> Run {
        count.add(self.steps);
        self
    }
}

/// Control steps simulated by one planner's rollouts since it was made (pruning is measured by
/// it: `examples/mpc_episodes.rs`). Summed over threads, so a total does not depend on their
/// count; a copy of the planner starts from its original's count.
#[derive(Debug, Default)]
struct StepCount(AtomicU64);

impl StepCount {
    fn add(&self, steps: u64) {
        self.0.fetch_add(steps, Ordering::Relaxed);
    }

    fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

impl Clone for StepCount {
    fn clone(&self) -> Self {
        StepCount(AtomicU64::new(self.get()))
    }
}

/// Cost of a fall at planned step k: more than any surviving plan can cost, and less the
/// later it comes, so that among falling plans the one that falls last wins.
const FALL_COST: f64 = 1e6;

#[derive(Clone, Debug)]
pub struct Mpc {
    lqr: Box<dyn Nominal>,
    rule: PedalRule,
    settings: MpcSettings,
    tau_max: [f64; NU],
    plan: Plan,
    rng: Xoshiro256PlusPlus,
    rollout_steps: StepCount,
    /// What the environment tells of the next steps (clairvoyant only: else empty), and the
    /// nominals of the other reference speeds it names (`mpc/foresee.rs`).
    foresight: Foresight,
    nominals: Vec<Box<dyn Nominal>>,
    /// The plain LQR's predicted states ahead, from the last screen that passed (`mpc/screen.rs`).
    prediction: Option<Prediction>,
    /// Until when it plans with the rescue budget (`MpcSettings::rescue_time`).
    rescue_until: f64,
}

impl Mpc {
    pub fn new(model: &Model, omega: f64, settings: MpcSettings) -> Result<Mpc> {
        settings.validate()?;
        let mut mpc = Mpc {
            lqr: settings.nominal.build(model, omega, settings.orbit)?,
            rule: PedalRule::new(settings.pedal_mode, &model.params),
            tau_max: model.params.tau_max(),
            plan: vec![[0.0; NU]; settings.horizon],
            rng: Xoshiro256PlusPlus::seed_from_u64(settings.seed),
            settings,
            rollout_steps: StepCount::default(),
            foresight: Foresight::default(),
            nominals: Vec::new(),
            prediction: None,
            rescue_until: f64::NEG_INFINITY,
        };
        if settings.clairvoyant {
            mpc.foresight = mpc.blank_foresight();
        }
        Ok(mpc)
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The next command from an observation of consecutive steps (`unirider.control.MPC.predict`):
    /// the wheel-angle reference is taken from the observation's wheel error, the plan is kept.
    pub fn act_observed(&mut self, model: &Model, d: &Decoded) -> Result<[f64; NU]> {
        let mut q0 = d.q;
        q0[idx::TH_W] -= d.wheel_error;
        self.lqr.reset(q0);
        self.prediction = None; // made under the reference just replaced
        self.act(model, d.q, d.qd, 0.0)
    }

    /// The LQR's command plus a residual, within the actuator limits.
    fn command(&self, model: &Model, s: &State, t: f64, residual: &[f64; NU]) -> [f64; NU] {
        let wheel_error = s.q[idx::TH_W] - (self.lqr.theta_w0() + self.lqr.omega() * t);
        self.limited(&self.lqr.torque(model, &s.q, &s.qd, wheel_error), residual)
    }

    /// [`Mpc::command`] with what the nominal's allocation reads of the dynamics at the state
    /// evaluated.
    fn command_with(
        &self,
        model: &Model,
        terms: &AllocationTerms,
        s: &State,
        t: f64,
        residual: &[f64; NU],
    ) -> [f64; NU] {
        let wheel_error = s.q[idx::TH_W] - (self.lqr.theta_w0() + self.lqr.omega() * t);
        self.limited(&self.lqr.torque_with(model, terms, &s.q, &s.qd, wheel_error), residual)
    }

    /// The nominal's torque plus a residual, within the actuator limits.
    fn limited(&self, base: &[f64; NU], residual: &[f64; NU]) -> [f64; NU] {
        std::array::from_fn(|u| {
            let c = base[u] + residual[u] * self.tau_max[u];
            if c.is_finite() {
                c.clamp(-self.tau_max[u], self.tau_max[u])
            } else {
                0.0
            }
        })
    }

    /// Whether the state ends the episode, under the environment's own rule (episode_end.rs).
    fn ends(&self, model: &Model, dy: &Dynamics<f64>, s: &State, cmd: &[f64; NU]) -> bool {
        let applied = self.rule.apply(dy, &model.params, cmd);
        let saddle = Saddle::new(dy, &model.params, model.mass(), &applied.qdd, &applied.tau);
        termination(model, &self.settings.limits, s, &saddle, leg_reach(model, dy)) != Termination::None
    }

    /// The cost of a plan from state `start` at time `t0`: squared deviations from the
    /// nominal's posture (trim or orbit) and speed (the reward's scales), a small price on the residual, and a fall.
    fn rollout(&self, model: &Model, start: &State, t0: f64, plan: &[[f64; NU]]) -> Result<f64> {
        Ok(self
            .simulate(model, start, t0, plan, f64::INFINITY, 0)?
            .cost(plan.len()))
    }

    /// A plan's rollout ([`Mpc::rollout`]), stopped early once its running cost reaches `bound`
    /// (every term of the cost is nonnegative, so the plan then costs at least `bound`), with
    /// the running cost after `mark` control steps kept aside. Polls for an interruption every
    /// planned step (a rollout can be seconds long).
    fn simulate(
        &self,
        model: &Model,
        start: &State,
        t0: f64,
        plan: &[[f64; NU]],
        bound: f64,
        mark: usize,
    ) -> Result<Run> {
        if self.settings.clairvoyant {
            return self.simulate_foreseen(model, start, t0, plan, bound, mark);
        }
        self.simulate_traced(model, start, t0, plan, bound, mark, None)
    }

    /// [`Mpc::simulate`] (not foreseen) with each step's end state and cost appended to `trace`.
    #[allow(clippy::too_many_arguments)]
    fn simulate_traced(
        &self,
        model: &Model,
        start: &State,
        t0: f64,
        plan: &[[f64; NU]],
        bound: f64,
        mark: usize,
        trace: Option<&mut Trace>,
    ) -> Result<Run> {
        let s = *start;
        let mut run = Run {
            cost: 0.0,
            fell: None,
            marked: None,
            steps: 0,
        };
        let Ok(dy) = model.dynamics(s.q, s.qd) else {
            run.fell = Some(0);
            return Ok(run.counted(&self.rollout_steps));
        };
        self.simulate_from(model, s, dy, t0, plan, 0, run, bound, mark, trace)
    }

    /// [`Mpc::simulate`] from planned step `k0` on, at state `s` with its dynamics `dy`, the
    /// running cost and steps so far in `run`; with `trace`, each step's end state and cost
    /// appended to it.
    #[allow(clippy::too_many_arguments)]
    fn simulate_from(
        &self,
        model: &Model,
        mut s: State,
        mut dy: Dynamics<f64>,
        t0: f64,
        plan: &[[f64; NU]],
        k0: usize,
        mut run: Run,
        bound: f64,
        mark: usize,
        mut trace: Option<&mut Trace>,
    ) -> Result<Run> {
        for (k, residual) in plan.iter().enumerate().skip(k0) {
            if k == mark {
                run.marked = Some(run.cost);
            }
            if run.cost >= bound {
                return Ok(run.counted(&self.rollout_steps));
            }
            interrupt::poll()?;
            run.steps += 1;
            let t = t0 + k as f64 * self.settings.control_period;
            let Some((next, next_dy)) = self.control_step(model, s, dy, t, residual) else {
                run.fell = Some(k);
                return Ok(run.counted(&self.rollout_steps));
            };
            (s, dy) = (next, next_dy);
            let cost = self.step_cost(model, &s, residual);
            run.cost += cost;
            if let Some(trace) = trace.as_deref_mut() {
                trace.push(s, cost);
            }
        }
        if plan.len() == mark {
            run.marked = Some(run.cost);
        }
        Ok(run.counted(&self.rollout_steps))
    }

    /// One planned control step from `s` (its dynamics `dy`) at time `t` under `residual`: the
    /// state at the step's end and its dynamics, or None where the rider falls in it.
    fn control_step(
        &self,
        model: &Model,
        mut s: State,
        mut dy: Dynamics<f64>,
        t: f64,
        residual: &[f64; NU],
    ) -> Option<(State, Dynamics<f64>)> {
        let set = &self.settings;
        // The dynamics at the current state: evaluated once per sub-step, the end of one
        // sub-step's being the start of the next (and the step's end, where the rule is judged).
        let cmd = self.command_with(model, &AllocationTerms::new(&dy, &model.params), &s, t, residual);
        for _ in 0..set.substeps() {
            let applied = self.rule.apply(&dy, &model.params, &cmd);
            s = rk4_step_from(model, &s, applied.qdd, &applied.tau, set.physics_dt)
                .ok()
                .filter(State::is_finite)?;
            dy = model.dynamics(s.q, s.qd).ok()?;
        }
        (!self.ends(model, &dy, &s, &cmd)).then_some((s, dy))
    }

    /// The cost of one planned step that ends at `s` under `residual`: squared deviations from
    /// the nominal's posture (trim or orbit) and speed (the reward's scales), and a small price
    /// on the residual.
    fn step_cost(&self, model: &Model, s: &State, residual: &[f64; NU]) -> f64 {
        self.step_cost_at(model, s, residual, &*self.lqr, self.lqr.omega())
    }

    /// (horizon, samples) of the step at `t`: the rescue budget for `rescue_time` after a push
    /// was felt, the plain one otherwise.
    fn budget(&self, t: f64) -> (usize, usize) {
        if t < self.rescue_until {
            self.settings.rescue_budget()
        } else {
            (self.settings.horizon, self.settings.samples)
        }
    }
}

impl Controller for Mpc {
    fn reset(&mut self, q0: [f64; NQ]) {
        self.lqr.reset(q0);
        self.plan = vec![[0.0; NU]; self.settings.horizon];
        self.prediction = None;
        self.rescue_until = f64::NEG_INFINITY;
        // A fresh stream per start: an episode's plans depend on its seed and start alone.
        let start = q0
            .iter()
            .fold(self.settings.seed, |h, v| h.rotate_left(17) ^ v.to_bits());
        self.rng = Xoshiro256PlusPlus::seed_from_u64(start);
    }

    fn act(&mut self, model: &Model, q: [f64; NQ], qd: [f64; NQ], t: f64) -> Result<[f64; NU]> {
        if self.settings.clairvoyant {
            self.prepare_nominals(model)?;
        }
        let start = State::new(q, qd);
        if self.felt_push(&start, t) && self.settings.rescue_time > 0.0 {
            self.rescue_until = t + self.settings.rescue_time;
        }
        let (h, samples) = self.budget(t);
        self.plan.resize(h, [0.0; NU]);
        // Costs known before the candidates are rolled out (indexed as the candidates).
        let mut known: [Option<f64>; 2] = [None, None];
        if self.settings.screen {
            // The plain LQR while it is predicted to ride twice the horizon: the planner
            // intervenes only to rescue, so the riders the LQR keeps are never put at risk by a
            // plan that is cheaper over the horizon and fails beyond it.
            let Some(run) = self.screen(model, &start, t, h)? else {
                self.plan.iter_mut().for_each(|r| *r = [0.0; NU]);
                return Ok(self.command(model, &start, t, &[0.0; NU]));
            };
            // The check's first `h` steps are the plain LQR's candidate, number by number (and
            // the warm start's too, where the warm start is the plain LQR).
            if let Some(lqr) = run.prefix_cost(h) {
                known[1] = Some(lqr);
                if self.plan.as_flattened().iter().all(|r| r.to_bits() == 0) {
                    known[0] = Some(lqr);
                }
            }
        }
        // The noise comes from a copy of the generator, kept once the step is planned: an
        // interrupted step leaves the planner as it was.
        let mut rng = self.rng.clone();
        let candidates = self.candidates(&mut rng, samples);
        let this = &*self;
        let costs: Vec<f64> = interrupt::install(None, |c| {
            // First the warm start and the plain LQR (where not known already), in full.
            let first: Vec<f64> = (0..2)
                .into_par_iter()
                .map(|i| match known[i] {
                    Some(cost) => Ok(cost),
                    None => c.run(|| this.rollout(model, &start, t, &candidates[i])),
                })
                .collect::<Result<Vec<f64>>>()?;
            // Then the rest, each stopped once it costs as much as the cheaper of the two: a
            // later candidate must cost strictly less to win, so a stopped one cannot, and the
            // chosen plan is the one of rolling out everything in full, on any thread count.
            let bound = first[0].min(first[1]);
            let rest = this.rest_costs(c, model, &start, t, &candidates[2..], bound)?;
            Ok(first.into_iter().chain(rest).collect())
        })?;
        self.rng = rng;
        // The cheapest; ties (and NaN, which never wins) go to the lower index.
        let best = (0..costs.len())
            .min_by(|&a, &b| costs[a].total_cmp(&costs[b]).then(a.cmp(&b)))
            .expect("at least two candidates");
        Ok(self.advance(model, &start, t, &candidates[best]))
    }

    fn boxed_clone(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }

    fn omega(&self) -> f64 {
        self.lqr.omega()
    }

    fn theta_w0(&self) -> f64 {
        self.lqr.theta_w0()
    }

    fn rollout_steps(&self) -> u64 {
        self.rollout_steps.get()
    }

    fn foresight(&mut self) -> Option<&mut Foresight> {
        self.settings.clairvoyant.then_some(&mut self.foresight)
    }
}

impl Mpc {
    /// The costs of the candidates after the first two, each stopped at `bound`: four at a time
    /// in lanes (a last group of fewer repeats its last plan), or one by one under a foresight.
    fn rest_costs(
        &self,
        c: &interrupt::Carrier,
        model: &Model,
        start: &State,
        t: f64,
        rest: &[Plan],
        bound: f64,
    ) -> Result<Vec<f64>> {
        let h = rest.first().map_or(0, Vec::len);
        if self.settings.clairvoyant {
            return rest
                .par_iter()
                .map(|p| c.run(|| self.simulate(model, start, t, p, bound, h).map(|r| r.cost(h))))
                .collect();
        }
        let groups = rest
            .par_chunks(LANES)
            .map(|group| {
                let plans = std::array::from_fn(|j| group[j.min(group.len() - 1)].as_slice());
                c.run(|| self.simulate_x4(model, start, t, plans, bound))
                    .map(|costs| costs[..group.len()].to_vec())
            })
            .collect::<Result<Vec<Vec<f64>>>>()?;
        Ok(groups.into_iter().flatten().collect())
    }

    /// Applies the first step of `plan` and keeps the rest, shifted and relaxed, as the next
    /// warm start.
    fn advance(&mut self, model: &Model, start: &State, t: f64, plan: &[[f64; NU]]) -> [f64; NU] {
        let relax = self.settings.relax;
        self.plan = (0..plan.len())
            .map(|k| plan.get(k + 1).copied().unwrap_or([0.0; NU]).map(|v| v * relax))
            .collect();
        self.command(model, start, t, &plan[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::trim::TrimTable;
    use crate::error::Error;
    use crate::physics::params::Params;

    fn rider() -> (Model, f64, State) {
        let model = Model::new(Params::default()).unwrap();
        let omega = 1.0 / model.params.r_w;
        let trim = TrimTable::new(&model, omega, 72).unwrap().at(0.4);
        (model, omega, State::new(trim.q, trim.qd))
    }

    #[test]
    fn plans_do_not_depend_on_the_thread_count() {
        let (model, omega, s) = rider();
        let settings = MpcSettings {
            samples: 8,
            horizon: 10,
            ..MpcSettings::default()
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut mpc = Mpc::new(&model, omega, settings).unwrap();
                mpc.reset(s.q);
                (0..5)
                    .map(|k| mpc.act(&model, s.q, s.qd, k as f64 * 0.01).unwrap())
                    .collect::<Vec<_>>()
            })
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn an_interrupted_plan_leaves_the_planner_as_it_was() {
        let (model, omega, s) = rider();
        let settings = MpcSettings {
            samples: 64,
            horizon: 400,
            screen: false,
            ..MpcSettings::default()
        };
        let mut mpc = Mpc::new(&model, omega, settings).unwrap();
        mpc.reset(s.q);
        let mut untouched = mpc.clone();
        // ≈ 10⁵ sub-steps of rollouts: the hook, due from the start, stops them part-way.
        let stopped = interrupt::with_hook(Box::new(|| true), || {
            std::thread::sleep(interrupt::INTERVAL);
            mpc.act(&model, s.q, s.qd, 0.0)
        });
        assert_eq!(stopped, Err(Error::Interrupted));
        // Neither its generator nor its plan moved: the next plan is the one it would have made.
        assert_eq!(
            mpc.act(&model, s.q, s.qd, 0.0).unwrap(),
            untouched.act(&model, s.q, s.qd, 0.0).unwrap()
        );
        assert_eq!(mpc.plan, untouched.plan);
    }

    #[test]
    fn a_falling_plan_costs_more_than_any_surviving_one() {
        let (model, omega, s) = rider();
        let mut mpc = Mpc::new(&model, omega, MpcSettings::default()).unwrap();
        mpc.reset(s.q);
        let lqr = mpc.rollout(&model, &s, 0.0, &vec![[0.0; NU]; 30]).unwrap();
        // Full backward torque on the body for 0.3 s throws the rider off.
        let throw = mpc.rollout(&model, &s, 0.0, &vec![[-1.0, 1.0, 1.0]; 30]).unwrap();
        assert!(lqr < FALL_COST, "the plain LQR from its trim falls: {lqr}");
        assert!(throw >= FALL_COST, "{throw}");
    }

    #[test]
    fn a_candidate_stops_once_it_costs_the_bound_and_lanes_cost_what_the_scalar_rollout_does() {
        let (model, omega, s) = rider();
        let mpc = Mpc::new(&model, omega, MpcSettings::default()).unwrap();
        let h = mpc.settings.horizon;
        let wobble: Plan = (0..h).map(|k| [0.3 * (k as f64 * 0.4).sin(), -0.2, 0.1]).collect();
        let plans: [Plan; LANES] = [
            vec![[0.0; NU]; h],
            wobble,
            vec![[-1.0, 1.0, 1.0]; h],
            vec![[0.05, 0.0, -0.05]; h],
        ];
        let full: Vec<Run> = plans
            .iter()
            .map(|p| mpc.simulate(&model, &s, 0.0, p, f64::INFINITY, h).unwrap())
            .collect();
        assert!(full[2].fell.is_some() && full[0].fell.is_none(), "{full:?}");
        // Stopped at a bound below its full cost: fewer steps, a cost between the two.
        let bound = 0.5 * full[1].cost;
        let stopped = mpc.simulate(&model, &s, 0.0, &plans[1], bound, h).unwrap();
        assert!(stopped.steps < full[1].steps && stopped.cost >= bound && stopped.cost <= full[1].cost);
        let refs: [&[[f64; NU]]; LANES] = std::array::from_fn(|j| plans[j].as_slice());
        for bound in [f64::INFINITY, bound] {
            let lanes = mpc.simulate_x4(&model, &s, 0.0, refs, bound).unwrap();
            for j in 0..LANES {
                let scalar = mpc.simulate(&model, &s, 0.0, &plans[j], bound, h).unwrap().cost(h);
                assert_eq!(lanes[j].to_bits(), scalar.to_bits(), "lane {j}, bound {bound}");
            }
        }
    }

    #[test]
    fn bad_settings_are_refused() {
        let (model, omega, _) = rider();
        for bad in [
            MpcSettings {
                samples: 1,
                ..MpcSettings::default()
            },
            MpcSettings {
                horizon: 0,
                ..MpcSettings::default()
            },
            MpcSettings {
                sigma: f64::NAN,
                ..MpcSettings::default()
            },
            MpcSettings {
                physics_dt: 0.003,
                ..MpcSettings::default()
            },
            MpcSettings {
                rescue_samples: 1,
                ..MpcSettings::default()
            },
            MpcSettings {
                rescue_horizon: 2,
                ..MpcSettings::default()
            },
            MpcSettings {
                rescue_time: f64::NAN,
                ..MpcSettings::default()
            },
        ] {
            assert!(Mpc::new(&model, omega, bad).is_err());
        }
    }
}
