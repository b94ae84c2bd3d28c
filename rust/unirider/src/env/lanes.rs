//! Phase 2 of a control step (the sub-steps, `Rider::substep`) for up to four riders at once:
//! their dynamics, first pedal-rule evaluation and RK4 stages in [`F64x4`] lanes, the per-rider
//! decisions (the pedal rule's projection, a sub-step's failure) after each vector evaluation;
//! then the evaluation at the step's end state (`Rider::evaluate_end`: dynamics, the pedal
//! rule, the saddle quantities and the legs' reach) in lanes too. Where "project" finds a foot
//! pulling, its `P = P0 + Gτ` and the evaluation of its answer are lane work as well; only
//! the QP itself is each rider's alone.
//!
//! Lanes give every rider the numbers of its scalar sub-step bit for bit (`crate::simd::lanes`), so
//! the batch may group riders as it likes: wherever a lane evaluation fails (a rider out of
//! its legs' reach, a non-finite state), the sub-step is done again rider by rider by the scalar
//! code, which then decides, and a rider that fails stops as it would alone.

use crate::env::actuator::Muscles;
use crate::env::rider::{EndEval, Readout, Rider, SubStepRun, SubSteps};
use crate::env::shared::Shared;
use crate::env::step_info::actuator_angles;
use crate::error::Result;
use crate::physics::dynamics::{Dynamics, NU};
use crate::physics::episode_end::{leg_reaches, most_reach};
use crate::physics::integrate::{rk4_step_from, State};
use crate::physics::kinematics::{Angles, NQ, NX};
use crate::physics::params::Params;
use crate::physics::pedal_rule::{Applied, PedalRule};
use crate::physics::pedals::{cranks, Cranks};
use crate::physics::saddle::SaddleTerms;
use crate::simd::lanes::{avx2, F64x4, LANES};
use crate::simd::rk4::{all_finite, apply_in, gather, inputs_ok, rk4_in};

/// One rider's sub-step, evaluated and not yet committed.
struct Planned {
    psi: [f64; NU],
    muscles: Muscles,
    body: [f64; NU],
    applied: Applied,
    next: Option<State>,
}

/// What the sub-steps of a control step did and the evaluation at its end state
/// (`Rider::evaluate_end`).
pub(crate) type Stepped = (SubSteps, Option<EndEval>);

/// The sub-steps of one control step for `riders[k]` under `cmds[k]` (None: not stepped), in
/// lanes while at least two riders of one body are still stepping, and the evaluation at the
/// end states, in lanes where two or more riders of one body got there unpushed.
pub(crate) fn integrate(sh: &Shared, riders: &mut [Rider], cmds: &[Option<[f64; NU]>]) -> [Option<Stepped>; LANES] {
    debug_assert!(riders.len() <= LANES && cmds.len() == riders.len());
    let mut runs: [SubStepRun; LANES] =
        std::array::from_fn(|k| SubStepRun::under_push(riders.get(k).map_or(0.0, Rider::push_force)));
    let mut live: [bool; LANES] = std::array::from_fn(|k| cmds.get(k).is_some_and(Option::is_some));
    let use_lanes = avx2();
    for _ in 0..sh.cfg.substeps() {
        // A pushed rider steps alone (the lanes carry no push).
        for k in 0..LANES {
            if live[k] && runs[k].push() != 0.0 {
                let cmd = cmds[k].expect("a live rider has a command");
                live[k] = riders[k].substep(sh, &cmd, &mut runs[k]);
            }
        }
        let mut group = [0usize; LANES];
        let mut n = 0;
        for k in (0..LANES).filter(|&k| live[k] && runs[k].push() == 0.0) {
            group[n] = k;
            n += 1;
        }
        if n == 0 {
            if live.iter().any(|&l| l) {
                continue;
            }
            break;
        }
        let group = &group[..n];
        let one_body = group
            .iter()
            .all(|&k| std::ptr::eq(riders[k].cell(sh), riders[group[0]].cell(sh)));
        if use_lanes && n >= 2 && one_body {
            if let Some(plans) = plan(sh, riders, group, cmds) {
                for (p, &k) in plans.into_iter().zip(group) {
                    live[k] =
                        riders[k].commit_substep(sh, &mut runs[k], &p.psi, p.muscles, &p.body, &p.applied, p.next);
                }
                continue;
            }
        }
        for &k in group {
            let cmd = cmds[k].expect("a live rider has a command");
            live[k] = riders[k].substep(sh, &cmd, &mut runs[k]);
        }
    }
    let subs: [Option<SubSteps>; LANES] =
        std::array::from_fn(|k| cmds.get(k).copied().flatten().map(|_| runs[k].finish()));
    let ends = evaluate_ends(sh, riders, cmds, &subs, use_lanes);
    std::array::from_fn(|k| subs[k].map(|sub| (sub, ends[k])))
}

/// `Rider::evaluate_end` of every stepped rider: in lanes for the unpushed riders that
/// completed their sub-steps where at least two of one body did, else rider by rider.
fn evaluate_ends(
    sh: &Shared,
    riders: &[Rider],
    cmds: &[Option<[f64; NU]>],
    subs: &[Option<SubSteps>; LANES],
    use_lanes: bool,
) -> [Option<EndEval>; LANES] {
    let mut ends = [None; LANES];
    let mut group = [0usize; LANES];
    let mut n = 0;
    for k in 0..LANES {
        let (Some(sub), Some(cmd)) = (&subs[k], cmds.get(k).copied().flatten()) else {
            continue;
        };
        if sub.failed() {
            continue;
        }
        if sub.push() == 0.0 {
            group[n] = k;
            n += 1;
        } else {
            ends[k] = riders[k].evaluate_end(sh, &cmd, sub);
        }
    }
    let group = &group[..n];
    let one_body = group
        .iter()
        .all(|&k| std::ptr::eq(riders[k].cell(sh), riders[group[0]].cell(sh)));
    if use_lanes && n >= 2 && one_body {
        let body: [[f64; NU]; LANES] = std::array::from_fn(|j| {
            let k = group[j.min(n - 1)];
            riders[k].body_torque(sh, &cmds[k].expect("a stepped rider has a command"))
        });
        if let Some(evals) = end(sh, riders, group, &body) {
            for (e, &k) in evals.into_iter().zip(group) {
                ends[k] = Some(e);
            }
            return ends;
        }
    }
    for &k in group {
        let cmd = cmds[k].expect("a stepped rider has a command");
        ends[k] = riders[k].evaluate_end(sh, &cmd, subs[k].as_ref().expect("a stepped rider"));
    }
    ends
}

/// The evaluation at the end states of the riders of `group` (2 to 4, of one body, unpushed)
/// under their body torques `body` (lane j: rider `group[j]`, unused lanes repeating the last)
/// through lanes; None where the lane dynamics fail (the caller then evaluates rider by rider,
/// and the model's refusal decides). Compiled for AVX2 where the CPU has it.
fn end(sh: &Shared, riders: &[Rider], group: &[usize], body: &[[f64; NU]; LANES]) -> Option<[EndEval; LANES]> {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        #[target_feature(enable = "avx,avx2")]
        unsafe fn avx(
            sh: &Shared,
            riders: &[Rider],
            group: &[usize],
            body: &[[f64; NU]; LANES],
        ) -> Option<[EndEval; LANES]> {
            end_in(sh, riders, group, body)
        }
        // SAFETY: the CPU has AVX2.
        return unsafe { avx(sh, riders, group, body) };
    }
    end_in(sh, riders, group, body)
}

#[inline(always)]
fn end_in(sh: &Shared, riders: &[Rider], group: &[usize], body: &[[f64; NU]; LANES]) -> Option<[EndEval; LANES]> {
    let cell = riders[group[0]].cell(sh);
    let (params, mass) = (&cell.model.params, cell.model.mass());
    let rider = |j: usize| group[j.min(group.len() - 1)];
    let q = gather(|j, i| riders[rider(j)].state.q[i]);
    let qd = gather(|j, i| riders[rider(j)].state.qd[i]);
    evaluate_end_in(&cell.actuation.pedal_rule, params, mass, q, qd, body)
}

/// `Rider::evaluate_end` (unpushed) of four states in lanes under the pedal rule and body
/// torques; None where a lane fails `Model::dynamics`' checks or the legs' reach.
#[inline(always)]
fn evaluate_end_in(
    rule: &PedalRule,
    params: &Params,
    mass: &[f64; NX],
    q: [F64x4; NQ],
    qd: [F64x4; NQ],
    body: &[[f64; NU]; LANES],
) -> Option<[EndEval; LANES]> {
    if !inputs_ok(&q, &qd) {
        return None;
    }
    let dy = lane_dynamics(params, mass, q, qd);
    let Ok(dy) = &dy else {
        return None;
    };
    // Model::dynamics refuses a state whose Mq or generalized forces are not finite.
    if !(all_finite(dy.mq.as_flattened()) && all_finite(&dy.bias)) {
        return None;
    }
    // `PedalRule::apply` under the body's torque, then `Saddle::new` under what it applied.
    let applied = apply_in(rule, dy, params, body);
    let tau = gather(|j, u| applied[j].tau[u]);
    let qdd = gather(|j, i| applied[j].qdd[i]);
    let saddle = SaddleTerms::new(dy, params, mass, &qdd, &tau);
    let crank = cranks(dy, params, &qdd, &tau);
    let reaches = leg_reaches(params, dy);
    let psi = actuator_angles(dy);
    Some(std::array::from_fn(|j| EndEval {
        psi: psi.map(|v| v.0[j]),
        readout: Readout {
            saddle: saddle.lane(j).saddle(params),
            pedal_forces: applied[j].pedals,
            cranks: Cranks {
                torque: crank.torque.map(|v| v.0[j]),
                force: crank.force.map(|v| v.0[j]),
            },
            reach: most_reach(reaches.map(|v| v.0[j])),
        },
    }))
}

/// One sub-step of the riders of `group` (2 to 4, of one body) through lanes; None where a
/// lane evaluation failed (the caller then steps them one by one). Unused lanes repeat the
/// group's last rider and are dropped. Compiled for AVX2 where the CPU has it, as one
/// function: the lanes' dynamics stay in its frame.
fn plan(sh: &Shared, riders: &[Rider], group: &[usize], cmds: &[Option<[f64; NU]>]) -> Option<[Planned; LANES]> {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        #[target_feature(enable = "avx,avx2")]
        unsafe fn avx(
            sh: &Shared,
            riders: &[Rider],
            group: &[usize],
            cmds: &[Option<[f64; NU]>],
        ) -> Option<[Planned; LANES]> {
            plan_in(sh, riders, group, cmds)
        }
        // SAFETY: the CPU has AVX2.
        return unsafe { avx(sh, riders, group, cmds) };
    }
    plan_in(sh, riders, group, cmds)
}

#[inline(always)]
fn plan_in(sh: &Shared, riders: &[Rider], group: &[usize], cmds: &[Option<[f64; NU]>]) -> Option<[Planned; LANES]> {
    let cell = riders[group[0]].cell(sh);
    let (params, mass) = (&cell.model.params, cell.model.mass());
    let rider = |j: usize| group[j.min(group.len() - 1)];
    let states: [State; LANES] = std::array::from_fn(|j| riders[rider(j)].state);
    let q = gather(|j, i| states[j].q[i]);
    let qd = gather(|j, i| states[j].qd[i]);
    if !inputs_ok(&q, &qd) {
        return None;
    }
    let torques: [(Muscles, [f64; NU]); LANES] = std::array::from_fn(|j| {
        let cmd = cmds[rider(j)].expect("a live rider has a command");
        riders[rider(j)].substep_torque(sh, &cmd)
    });
    let rule = &cell.actuation.pedal_rule;
    // Read in place (a move of the lanes' dynamics is a copy of kilobytes).
    let dy = lane_dynamics(params, mass, q, qd);
    let Ok(dy) = &dy else {
        return None;
    };
    // Model::dynamics refuses a state whose Mq or generalized forces are not finite.
    if !(all_finite(dy.mq.as_flattened()) && all_finite(&dy.bias)) {
        return None;
    }
    let psi = actuator_angles(dy);
    let body: [[f64; NU]; LANES] = std::array::from_fn(|j| torques[j].1);
    let applied = apply_in(rule, dy, params, &body);
    let dt = sh.cfg.physics_dt;
    let tau = gather(|j, u| applied[j].tau[u]);
    let qdd = gather(|j, i| applied[j].qdd[i]);
    let next: [Option<State>; LANES] = match rk4_in(params, mass, q, qd, qdd, tau, dt) {
        Some((q1, qd1)) => {
            std::array::from_fn(|j| Some(State::new(q1.map(|v| v.0[j]), qd1.map(|v| v.0[j]))).filter(State::is_finite))
        }
        // A stage out of reach in some lane: each rider's RK4 alone decides which.
        None => std::array::from_fn(|j| {
            rk4_step_from(&cell.model, &states[j], applied[j].qdd, &applied[j].tau, dt)
                .ok()
                .filter(State::is_finite)
        }),
    };
    Some(std::array::from_fn(|j| Planned {
        psi: psi.map(|v| v.0[j]),
        muscles: torques[j].0,
        body: torques[j].1,
        applied: applied[j],
        next: next[j],
    }))
}

/// `Dynamics::new` in lanes without θc's values (two `atan2` per rider): nothing here reads
/// θc or x, only D, Ḋq̇, the positions and θt (the actuator angles).
#[inline(always)]
fn lane_dynamics(p: &Params, mass: &[f64; NX], q: [F64x4; NQ], qd: [F64x4; NQ]) -> Result<Dynamics<F64x4>> {
    Dynamics::with_angles(p, mass, q, qd, Angles::ThighValues)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::episode_end::leg_reach;
    use crate::physics::model::Model;
    use crate::physics::pedal_rule::PedalMode;
    use crate::physics::pedals::pedal_forces;
    use crate::physics::saddle::Saddle;
    use rand::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn uniform(rng: &mut Xoshiro256PlusPlus, h: f64) -> f64 {
        h * (2.0 * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) - 1.0)
    }

    /// Random groups of four states and commands, large enough that feet pull.
    /// Four riders' (q, q̇, τ).
    type Group = ([[f64; NQ]; LANES], [[f64; NQ]; LANES], [[f64; NU]; LANES]);

    fn groups(seed: u64) -> impl Iterator<Item = Group> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..600).map(move |_| {
            let q = std::array::from_fn(|_| {
                [
                    uniform(&mut rng, 40.0),
                    uniform(&mut rng, 0.3),
                    uniform(&mut rng, 0.4),
                    uniform(&mut rng, 0.5),
                ]
            });
            let qd = std::array::from_fn(|_| std::array::from_fn(|_| uniform(&mut rng, 6.0)));
            let tau = std::array::from_fn(|_| std::array::from_fn(|_| uniform(&mut rng, 80.0)));
            (q, qd, tau)
        })
    }

    fn lanes_of(a: &[[f64; NQ]; LANES]) -> [F64x4; NQ] {
        gather(|j, i| a[j][i])
    }

    fn bits<const M: usize>(a: [f64; M]) -> [u64; M] {
        a.map(f64::to_bits)
    }

    #[test]
    fn the_pedal_rule_in_lanes_is_each_riders_own() {
        let model = Model::new(Params::default()).unwrap();
        let (p, mass) = (&model.params, model.mass());
        for mode in [PedalMode::Project, PedalMode::Clip, PedalMode::Free] {
            let rule = PedalRule::new(mode, p);
            let (mut compared, mut projected) = (0, 0);
            for (q, qd, cmd) in groups(7) {
                let Ok(dy) = lane_dynamics(p, mass, lanes_of(&q), lanes_of(&qd)) else {
                    continue;
                };
                // As `plan_in`: the first evaluation in lanes, then the projection.
                let first: [([f64; NU], bool); LANES] = std::array::from_fn(|j| rule.first_torque(&cmd[j]));
                let tau = gather(|j, u| first[j].0[u]);
                let qdd = dy.qdd(&tau);
                let pedals = pedal_forces(&dy, p, &qdd, &tau);
                projected += (0..LANES)
                    .filter(|&j| {
                        let a = Applied::first(first[j].0, qdd.map(|v| v.0[j]), pedals.map(|v| v.0[j]), first[j].1);
                        rule.needs_projection(&a)
                    })
                    .count();
                let applied = apply_in(&rule, &dy, p, &cmd);
                for j in 0..LANES {
                    let scalar = rule.apply(&model.dynamics(q[j], qd[j]).unwrap(), p, &cmd[j]);
                    let a = &applied[j];
                    assert_eq!(bits(a.tau), bits(scalar.tau), "{mode:?} rider {j}");
                    assert_eq!(bits(a.qdd), bits(scalar.qdd), "{mode:?} rider {j}");
                    assert_eq!(bits(a.pedals), bits(scalar.pedals), "{mode:?} rider {j}");
                    assert_eq!(a.violation.to_bits(), scalar.violation.to_bits());
                    assert_eq!(a.altered, scalar.altered);
                }
                compared += 1;
            }
            assert!(compared > 300, "{mode:?}: only {compared} groups within reach");
            if mode == PedalMode::Project {
                assert!(projected > 300, "only {projected} projections");
            }
        }
    }

    #[test]
    fn the_step_end_in_lanes_is_each_riders_own() {
        let model = Model::new(Params::default()).unwrap();
        let (p, mass) = (&model.params, model.mass());
        let rule = PedalRule::new(PedalMode::Project, p);
        let mut compared = 0;
        for (q, qd, body) in groups(8) {
            let scalar: Vec<_> = (0..LANES).map(|j| model.dynamics(q[j], qd[j])).collect();
            let Some(ends) = evaluate_end_in(&rule, p, mass, lanes_of(&q), lanes_of(&qd), &body) else {
                // Out of reach in some lane: so is that rider alone.
                assert!(scalar.iter().any(|s| s.is_err()));
                continue;
            };
            for (j, (end, dy)) in ends.iter().zip(&scalar).enumerate() {
                // `Rider::evaluate_end` and `Rider::read`, unpushed.
                let dy = dy.as_ref().expect("lanes succeed only where every rider does");
                let applied = rule.apply(dy, p, &body[j]);
                let saddle = Saddle::new(dy, p, mass, &applied.qdd, &applied.tau);
                let r = &end.readout;
                assert_eq!(bits(end.psi), bits(actuator_angles(dy)), "rider {j}");
                assert_eq!(bits(r.pedal_forces), bits(applied.pedals), "rider {j}");
                let crank = cranks(dy, p, &applied.qdd, &applied.tau);
                assert_eq!(bits(r.cranks.torque), bits(crank.torque), "rider {j}");
                assert_eq!(bits(r.cranks.force), bits(crank.force), "rider {j}");
                assert_eq!(r.reach.to_bits(), leg_reach(&model, dy).to_bits(), "rider {j}");
                let fields = |s: &Saddle| {
                    bits([
                        s.cp,
                        s.tau_s,
                        s.f_paper,
                        s.f_saddle,
                        s.f_saddle_t,
                        s.mbp,
                        s.mbp_w,
                        s.mbp_h,
                        s.mbp_b,
                        s.mbp_q,
                    ])
                };
                assert_eq!(fields(&r.saddle), fields(&saddle), "rider {j}");
            }
            compared += 1;
        }
        assert!(compared > 300, "only {compared} groups within reach");
    }
}
