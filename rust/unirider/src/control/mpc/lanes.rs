//! Four of the planner's rollouts at once: candidates are the same instructions on different
//! numbers, so their sub-steps (dynamics, the pedal rule's first evaluation, the RK4 stages) run
//! on [`F64x4`] lanes, as do `P = P0 + Gτ` and the evaluation of the answer where the
//! "project" rule finds a foot pulling; the per-candidate decisions (the nominal's command,
//! that rule's QP, falls, episode ends, the cost, pruning) are taken per lane after each
//! vector evaluation.
//!
//! Lanes give every lane the numbers of the scalar code bit for bit (`crate::simd::lanes`), so a
//! candidate costs what [`Mpc::simulate`] makes it cost: wherever a lane evaluation fails (a leg
//! out of reach, a non-finite stage), that sub-step is done again lane by lane by the scalar
//! code, which then decides. A lane whose candidate has ended carries a copy of a live one.

use super::{Mpc, Run, FALL_COST};
use crate::control::trim_lqr::AllocationTerms;
use crate::error::Result;
use crate::interrupt;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::episode_end::{leg_reaches, most_reach, termination, Termination};
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::kinematics::{Angles, NQ, NX};
use crate::physics::model::Model;
use crate::physics::params::Params;
use crate::physics::pedals::pedal_affine_with;
use crate::physics::saddle::SaddleTerms;
use crate::simd::lanes::{avx2, F64x4, LANES};
use crate::simd::rk4::{all_finite, apply_in, gather, inputs_ok, pedal_affine_lane, rk4_in};

/// Where four candidates' rollouts stand between two control steps.
struct Rollouts4 {
    s: [State; LANES],
    /// Running costs.
    cost: [f64; LANES],
    /// A candidate's cost once it has ended (fallen, stopped at the bound, or finished by the
    /// scalar rollout); the lane then carries a copy of a live one.
    out: [Option<f64>; LANES],
    /// What the nominal's allocation reads of each lane's dynamics (no rider's dynamics are
    /// kept: a copy is kilobytes).
    terms: [AllocationTerms; LANES],
    /// The lanes' dynamics at the states that start this step, where known: the last step's
    /// end evaluated them, and its first sub-step reads them unless a lane was refilled.
    start_lanes: Option<Dynamics<F64x4>>,
    /// Control steps simulated by live candidates.
    steps: u64,
}

impl Rollouts4 {
    fn live(&self) -> impl Iterator<Item = usize> + '_ {
        (0..LANES).filter(|&j| self.out[j].is_none())
    }

    /// Counts the live lanes' step and copies lane `live` into the ended ones.
    fn refill(&mut self, live: usize) {
        for j in 0..LANES {
            if self.out[j].is_none() {
                self.steps += 1;
            } else {
                if !same_state(&self.s[j], &self.s[live]) {
                    self.start_lanes = None;
                }
                self.s[j] = self.s[live];
                self.terms[j] = self.terms[live];
            }
        }
    }
}

impl Mpc {
    /// The costs of up to four plans from one start ([`Mpc::simulate`] of each, with `bound`),
    /// in lanes; `plans` may repeat a plan (its lanes then agree).
    pub(super) fn simulate_x4(
        &self,
        model: &Model,
        start: &State,
        t0: f64,
        plans: [&[[f64; NU]]; LANES],
        bound: f64,
    ) -> Result<[f64; LANES]> {
        let h = plans[0].len();
        debug_assert!(plans.iter().all(|p| p.len() == h));
        // The dynamics at the start (the nominal's allocation reads them).
        let Ok(dy0) = model.dynamics(start.q, start.qd) else {
            return Ok([FALL_COST * h as f64; LANES]);
        };
        let mut r = Rollouts4 {
            s: [*start; LANES],
            cost: [0.0; LANES],
            out: [None; LANES],
            terms: [AllocationTerms::new(&dy0, &model.params); LANES],
            start_lanes: None,
            steps: 0,
        };
        for k in 0..h {
            for j in 0..LANES {
                if r.out[j].is_none() && r.cost[j] >= bound {
                    r.out[j] = Some(r.cost[j]);
                }
            }
            // A live lane to copy into the ended ones.
            let Some(live) = r.live().next() else {
                break;
            };
            // Two live lanes or fewer: the scalar rollout finishes them (lanes would run idle).
            if r.live().count() <= 2 {
                self.finish_scalar(model, &mut r, t0, plans, k, bound)?;
                break;
            }
            interrupt::poll()?;
            r.refill(live);
            let t = t0 + k as f64 * self.settings.control_period;
            let cmds: [[f64; NU]; LANES] = std::array::from_fn(|j| {
                let plan = if r.out[j].is_none() { j } else { live };
                self.command_with(model, &r.terms[j], &r.s[j], t, &plans[plan][k])
            });
            let fell = self.integrate_x4(model, &mut r, &cmds);
            self.end_step_x4(model, &mut r, &cmds, fell, plans, k);
        }
        self.rollout_steps.add(r.steps);
        Ok(std::array::from_fn(|j| r.out[j].unwrap_or(r.cost[j])))
    }

    /// The live candidates' rollouts from planned step k on, one by one by the scalar code.
    fn finish_scalar(
        &self,
        model: &Model,
        r: &mut Rollouts4,
        t0: f64,
        plans: [&[[f64; NU]]; LANES],
        k: usize,
        bound: f64,
    ) -> Result<()> {
        let h = plans[0].len();
        for j in 0..LANES {
            if r.out[j].is_none() {
                let run = Run {
                    cost: r.cost[j],
                    fell: None,
                    marked: None,
                    steps: 0,
                };
                // The scalar rollout starts from this state's dynamics (evaluated before, so
                // they pass the model's checks).
                let dy = model.dynamics(r.s[j].q, r.s[j].qd)?;
                r.out[j] = Some(
                    self.simulate_from(model, r.s[j], dy, t0, plans[j], k, run, bound, h, None)?
                        .cost(h),
                );
            }
        }
        Ok(())
    }

    /// One control step of the lanes under their commands, sub-step by sub-step; returns which
    /// lanes fell (a fallen lane carries a live lane's state on: its numbers are not used).
    fn integrate_x4(&self, model: &Model, r: &mut Rollouts4, cmds: &[[f64; NU]; LANES]) -> [bool; LANES] {
        let mut fell = [false; LANES];
        for i in 0..self.settings.substeps() {
            let known = if i == 0 { r.start_lanes.as_ref() } else { None };
            match self.substep_x4(model, &r.s, known, cmds) {
                Some(next) => {
                    for j in 0..LANES {
                        match next[j] {
                            Some(n) => r.s[j] = n,
                            None => fell[j] = true,
                        }
                    }
                }
                // A lane evaluation failed: each lane's scalar sub-step decides.
                None => {
                    for j in 0..LANES {
                        if fell[j] {
                            continue;
                        }
                        match self.substep_scalar(model, &r.s[j], &cmds[j]) {
                            Some(n) => r.s[j] = n,
                            None => fell[j] = true,
                        }
                    }
                }
            }
            if (0..LANES).all(|j| fell[j] || r.out[j].is_some()) {
                break;
            }
            if let Some(alive) = (0..LANES).find(|&j| !fell[j]) {
                for j in 0..LANES {
                    if fell[j] {
                        r.s[j] = r.s[alive];
                    }
                }
            }
        }
        fell
    }

    /// One lane's sub-step by the scalar code: the next state, None where it fell.
    fn substep_scalar(&self, model: &Model, s: &State, cmd: &[f64; NU]) -> Option<State> {
        model.dynamics(s.q, s.qd).ok().and_then(|dy| {
            let applied = self.rule.apply(&dy, &model.params, cmd);
            rk4_step_from(model, s, applied.qdd, &applied.tau, self.settings.physics_dt)
                .ok()
                .filter(State::is_finite)
        })
    }

    /// The end of planned step k: the episode-end rule and the cost, per live lane, on the
    /// dynamics at the state reached (which the scalar rollout computed at its last sub-step);
    /// the rule's evaluation in lanes where the lanes' dynamics pass their checks.
    fn end_step_x4(
        &self,
        model: &Model,
        r: &mut Rollouts4,
        cmds: &[[f64; NU]; LANES],
        fell: [bool; LANES],
        plans: [&[[f64; NU]]; LANES],
        k: usize,
    ) {
        let h = plans[0].len();
        let ends = self.end_x4(model, &r.s, cmds);
        for j in 0..LANES {
            if r.out[j].is_some() {
                continue;
            }
            let next = match (&ends, fell[j]) {
                (_, true) => None,
                (Some(end), false) => (!end.stop[j]).then_some(end.terms[j]),
                (None, false) => model
                    .dynamics(r.s[j].q, r.s[j].qd)
                    .ok()
                    .filter(|dy| !self.ends(model, dy, &r.s[j], &cmds[j]))
                    .map(|dy| AllocationTerms::new(&dy, &model.params)),
            };
            match next {
                Some(next) => r.terms[j] = next,
                None => {
                    r.out[j] = Some(r.cost[j] + FALL_COST * (h - k) as f64);
                    continue;
                }
            }
            r.cost[j] += self.step_cost(model, &r.s[j], &plans[j][k]);
        }
        r.start_lanes = ends.map(|end| end.dy);
    }

    /// One sub-step of four lanes under their commands: the next states (None where a lane
    /// fell: a non-finite state), or None where a lane evaluation failed (the caller then steps
    /// each lane with the scalar code). `known`: the lanes' dynamics at `s`, where already
    /// evaluated. Compiled for AVX2 where the CPU has it.
    fn substep_x4(
        &self,
        model: &Model,
        s: &[State; LANES],
        known: Option<&Dynamics<F64x4>>,
        cmds: &[[f64; NU]; LANES],
    ) -> Option<[Option<State>; LANES]> {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            #[target_feature(enable = "avx,avx2")]
            unsafe fn avx(
                mpc: &Mpc,
                model: &Model,
                s: &[State; LANES],
                known: Option<&Dynamics<F64x4>>,
                cmds: &[[f64; NU]; LANES],
            ) -> Option<[Option<State>; LANES]> {
                mpc.substep_in(model, s, known, cmds)
            }
            // SAFETY: the CPU has AVX2.
            return unsafe { avx(self, model, s, known, cmds) };
        }
        self.substep_in(model, s, known, cmds)
    }

    #[inline(always)]
    fn substep_in(
        &self,
        model: &Model,
        s: &[State; LANES],
        known: Option<&Dynamics<F64x4>>,
        cmds: &[[f64; NU]; LANES],
    ) -> Option<[Option<State>; LANES]> {
        let (p, mass) = (&model.params, model.mass());
        let q = gather(|j, i| s[j].q[i]);
        let qd = gather(|j, i| s[j].qd[i]);
        let evaluated;
        let dy = match known {
            Some(dy) => dy,
            None => {
                evaluated = dynamics_in(p, mass, q, qd)?;
                &evaluated
            }
        };
        let applied = apply_in(&self.rule, dy, p, cmds);
        let dt = self.settings.physics_dt;
        let tau = gather(|j, u| applied[j].tau[u]);
        let qdd = gather(|j, i| applied[j].qdd[i]);
        Some(match rk4_in(p, mass, q, qd, qdd, tau, dt) {
            Some((q1, qd1)) => std::array::from_fn(|j| {
                Some(State::new(q1.map(|v| v.0[j]), qd1.map(|v| v.0[j]))).filter(State::is_finite)
            }),
            // A stage out of reach in some lane: each lane's RK4 alone decides which.
            None => std::array::from_fn(|j| {
                rk4_step_from(model, &s[j], applied[j].qdd, &applied[j].tau, dt)
                    .ok()
                    .filter(State::is_finite)
            }),
        })
    }

    /// The step's end in lanes: `Model::dynamics` of four states, per lane whether the state
    /// ends the episode under the command just applied (`Mpc::ends`), and what the nominal's
    /// next allocation reads; None where a lane fails the dynamics' checks. Compiled for AVX2
    /// where the CPU has it.
    fn end_x4(&self, model: &Model, s: &[State; LANES], cmds: &[[f64; NU]; LANES]) -> Option<LaneEnd> {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            #[target_feature(enable = "avx,avx2")]
            unsafe fn avx(mpc: &Mpc, model: &Model, s: &[State; LANES], cmds: &[[f64; NU]; LANES]) -> Option<LaneEnd> {
                mpc.end_in(model, s, cmds)
            }
            // SAFETY: the CPU has AVX2.
            return unsafe { avx(self, model, s, cmds) };
        }
        self.end_in(model, s, cmds)
    }

    /// `Mpc::ends` of four lanes: the pedal rule, the saddle and the legs' reach in lanes, the
    /// episode-end rule per lane.
    #[inline(always)]
    fn end_in(&self, model: &Model, s: &[State; LANES], cmds: &[[f64; NU]; LANES]) -> Option<LaneEnd> {
        let (p, mass) = (&model.params, model.mass());
        let dy = dynamics_in(p, mass, gather(|j, i| s[j].q[i]), gather(|j, i| s[j].qd[i]))?;
        let applied = apply_in(&self.rule, &dy, p, cmds);
        let tau = gather(|j, u| applied[j].tau[u]);
        let qdd = gather(|j, i| applied[j].qdd[i]);
        let saddle = SaddleTerms::new(&dy, p, mass, &qdd, &tau);
        let reaches = leg_reaches(p, &dy);
        let stop = std::array::from_fn(|j| {
            let reach = most_reach(reaches.map(|v| v.0[j]));
            termination(model, &self.settings.limits, &s[j], &saddle.lane(j).saddle(p), reach) != Termination::None
        });
        // `AllocationTerms::new` of each lane.
        let per_torque = dy.qdd_per_torque();
        let (p0, g) = pedal_affine_with(&dy, p, &per_torque);
        let terms = std::array::from_fn(|j| AllocationTerms {
            per_torque: per_torque.map(|row| row.map(|v| v.0[j])),
            pedals: pedal_affine_lane(&p0, &g, j),
        });
        Some(LaneEnd { dy, stop, terms })
    }
}

/// What a step's end found in four lanes (`Mpc::end_x4`).
struct LaneEnd {
    /// The dynamics at the lanes' states.
    dy: Dynamics<F64x4>,
    /// Whether each lane's state ends the episode.
    stop: [bool; LANES],
    /// What each lane's next allocation reads of `dy`.
    terms: [AllocationTerms; LANES],
}

/// `Model::dynamics` in lanes, with its checks in every lane; None where a lane fails them.
/// Without θc's values (two `atan2` per lane), as the batch's lanes: nothing here reads θc or
/// x, so these dynamics are not a rider's whole `Model::dynamics`.
#[inline(always)]
fn dynamics_in(p: &Params, mass: &[f64; NX], q: [F64x4; NQ], qd: [F64x4; NQ]) -> Option<Dynamics<F64x4>> {
    if !inputs_ok(&q, &qd) {
        return None;
    }
    let dy = Dynamics::with_angles(p, mass, q, qd, Angles::ThighValues).ok()?;
    (all_finite(dy.mq.as_flattened()) && all_finite(&dy.bias)).then_some(dy)
}

/// Bit for bit the same state (a NaN equals itself; 0.0 and -0.0 differ).
fn same_state(a: &State, b: &State) -> bool {
    a.q.iter()
        .chain(&a.qd)
        .zip(b.q.iter().chain(&b.qd))
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::mpc::MpcSettings;
    use rand::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn uniform(rng: &mut Xoshiro256PlusPlus, h: f64) -> f64 {
        h * (2.0 * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) - 1.0)
    }

    fn bits(a: &[f64]) -> Vec<u64> {
        a.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn a_steps_end_in_lanes_is_each_candidates_scalar_end() {
        let model = Model::new(Params::default()).unwrap();
        let mpc = Mpc::new(&model, 1.0 / model.params.r_w, MpcSettings::default()).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (mut compared, mut stopped, mut projected) = (0, 0, 0);
        for _ in 0..600 {
            let s: [State; LANES] = std::array::from_fn(|_| {
                let q = [
                    uniform(&mut rng, 40.0),
                    uniform(&mut rng, 0.3),
                    uniform(&mut rng, 0.4),
                    uniform(&mut rng, 0.5),
                ];
                State::new(q, std::array::from_fn(|_| uniform(&mut rng, 6.0)))
            });
            let cmds: [[f64; NU]; LANES] = std::array::from_fn(|_| std::array::from_fn(|_| uniform(&mut rng, 80.0)));
            let Some(end) = mpc.end_x4(&model, &s, &cmds) else {
                continue;
            };
            for j in 0..LANES {
                let dy = model.dynamics(s[j].q, s[j].qd).unwrap();
                assert_eq!(end.stop[j], mpc.ends(&model, &dy, &s[j], &cmds[j]), "lane {j}");
                let (lanes, scalar) = (&end.terms[j], AllocationTerms::new(&dy, &model.params));
                assert_eq!(
                    bits(lanes.per_torque.as_flattened()),
                    bits(scalar.per_torque.as_flattened())
                );
                assert_eq!(bits(&lanes.pedals.p0), bits(&scalar.pedals.p0));
                assert_eq!(
                    bits(lanes.pedals.g.as_flattened()),
                    bits(scalar.pedals.g.as_flattened())
                );
                compared += 1;
                stopped += usize::from(end.stop[j]);
                projected += usize::from(mpc.rule.apply(&dy, &model.params, &cmds[j]).tau != cmds[j]);
            }
        }
        // Both outcomes of the episode-end rule, and feet that pull, are among the compared.
        assert!(compared > 1000, "{compared}");
        assert!(stopped > 50 && compared - stopped > 50, "{stopped} of {compared} ended");
        assert!(projected > 50, "{projected} projected");
    }
}
