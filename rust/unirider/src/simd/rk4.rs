//! The RK4 sub-step of four riders in SIMD lanes (`lanes.rs`), with the checks of
//! `Model::accelerations` in every lane: the same operations in the same order as
//! `integrate::rk4_step_from`, so each lane's numbers are its scalar numbers bit for bit; and the
//! pedal rule in lanes ([`apply_in`]), each lane's `PedalRule::apply`. The batch
//! (`env/lanes.rs`) and the planner's rollouts (`control/mpc/lanes.rs`) step through both.

use crate::physics::dynamics::{accelerations, Dynamics, NU};
use crate::physics::kinematics::{NQ, NX};
use crate::physics::model::MAX_ANGLE;
use crate::physics::params::Params;
use crate::physics::pedal_rule::{Applied, PedalRule};
use crate::physics::pedals::{pedal_affine, pedal_forces, PedalAffine};
use crate::simd::lanes::{F64x4, LANES};

/// Every lane of every entry is finite.
#[inline(always)]
pub(crate) fn all_finite(a: &[F64x4]) -> bool {
    let mut finite = true;
    for v in a {
        for x in v.0 {
            finite &= x.is_finite();
        }
    }
    finite
}

/// Lanes from per-rider (or per-plan) values: entry i of lane j is `f(j, i)`.
#[inline(always)]
pub(crate) fn gather<const M: usize>(f: impl Fn(usize, usize) -> f64) -> [F64x4; M] {
    std::array::from_fn(|i| F64x4::from_fn(|j| f(j, i)))
}

/// The pedal rule in lanes under the commands `cmds`: each lane's `PedalRule::apply` bit for
/// bit (its first evaluation in lanes, then [`project_in`] where a foot pulls).
#[inline(always)]
pub(crate) fn apply_in(
    rule: &PedalRule,
    dy: &Dynamics<F64x4>,
    p: &Params,
    cmds: &[[f64; NU]; LANES],
) -> [Applied; LANES] {
    let first: [([f64; NU], bool); LANES] = std::array::from_fn(|j| rule.first_torque(&cmds[j]));
    let tau = gather(|j, u| first[j].0[u]);
    let qdd = dy.qdd(&tau);
    let pedals = pedal_forces(dy, p, &qdd, &tau);
    let mut applied: [Applied; LANES] =
        std::array::from_fn(|j| Applied::first(first[j].0, qdd.map(|v| v.0[j]), pedals.map(|v| v.0[j]), first[j].1));
    project_in(rule, dy, p, cmds, &mut applied);
    applied
}

/// "project" past its first evaluation for the lanes where a foot pulls (`PedalRule::project`
/// rider by rider): `P0 + Gτ` in lanes, each such rider's QP on its own, the answers'
/// q̈ and pedal forces in lanes. `cmds` are the commands, `applied` the first evaluations:
/// each lane's `PedalRule::apply` bit for bit, without a copy of its dynamics.
#[inline(always)]
fn project_in(
    rule: &PedalRule,
    dy: &Dynamics<F64x4>,
    p: &Params,
    cmds: &[[f64; NU]; LANES],
    applied: &mut [Applied; LANES],
) {
    let pulling: [bool; LANES] = std::array::from_fn(|j| rule.needs_projection(&applied[j]));
    if !pulling.contains(&true) {
        return;
    }
    let (p0, g) = pedal_affine(dy, p);
    let projections = std::array::from_fn::<_, LANES, _>(|j| {
        pulling[j].then(|| rule.projected_torque(&pedal_affine_lane(&p0, &g, j), &cmds[j]))
    });
    // The lanes without a projection carry their first torque along, unused.
    let tau = gather(|j, u| projections[j].map_or(applied[j].tau[u], |pr| pr.tau[u]));
    let qdd = dy.qdd(&tau);
    let pedals = pedal_forces(dy, p, &qdd, &tau);
    for (j, pr) in projections.into_iter().enumerate() {
        if let Some(pr) = pr {
            applied[j] = pr.applied(qdd.map(|v| v.0[j]), pedals.map(|v| v.0[j]));
        }
    }
}

/// Lane j of `pedal_affine`'s `(P0, G)` in lanes, as `PedalAffine::new` of that rider gives it.
#[inline(always)]
pub(crate) fn pedal_affine_lane(p0: &[F64x4; 2], g: &[[F64x4; NU]; 2], j: usize) -> PedalAffine {
    PedalAffine {
        p0: p0.map(|v| v.0[j]),
        g: g.map(|row| row.map(|v| v.0[j])),
    }
}

/// What `Model::accelerations` and `Model::dynamics` check of a state, for every lane.
#[inline(always)]
pub(crate) fn inputs_ok(q: &[F64x4; NQ], qd: &[F64x4; NQ]) -> bool {
    let mut in_range = true;
    for v in q {
        for x in v.0 {
            in_range &= x.abs() <= MAX_ANGLE;
        }
    }
    all_finite(q) && all_finite(qd) && in_range
}

/// `rk4_step_from` in lanes, with `Model::accelerations`' checks at every stage; None where a
/// lane's stage fails them or leaves the legs' reach.
#[inline(always)]
pub(crate) fn rk4_in(
    p: &Params,
    mass: &[f64; NX],
    q: [F64x4; NQ],
    qd: [F64x4; NQ],
    qdd: [F64x4; NQ],
    tau: [F64x4; NU],
    dt: f64,
) -> Option<([F64x4; NQ], [F64x4; NQ])> {
    if !all_finite(&tau) {
        return None;
    }
    // The same operations in the same order as `State::advanced` and `rk4_step_from`.
    let s2 = advanced(&q, &qd, &qd, &qdd, dt / 2.0);
    let a2 = rate(p, mass, &s2, &tau)?;
    let s3 = advanced(&q, &qd, &s2.1, &a2, dt / 2.0);
    let a3 = rate(p, mass, &s3, &tau)?;
    let s4 = advanced(&q, &qd, &s3.1, &a3, dt);
    let a4 = rate(p, mass, &s4, &tau)?;
    let w = dt / 6.0;
    Some((
        std::array::from_fn(|i| q[i] + (qd[i] + s2.1[i] * 2.0 + s3.1[i] * 2.0 + s4.1[i]) * w),
        std::array::from_fn(|i| qd[i] + (qdd[i] + a2[i] * 2.0 + a3[i] * 2.0 + a4[i]) * w),
    ))
}

/// The state `(q, qd) + h · (rq, rqd)`.
#[inline(always)]
fn advanced(
    q: &[F64x4; NQ],
    qd: &[F64x4; NQ],
    rq: &[F64x4; NQ],
    rqd: &[F64x4; NQ],
    h: f64,
) -> ([F64x4; NQ], [F64x4; NQ]) {
    (
        [q[0] + rq[0] * h, q[1] + rq[1] * h, q[2] + rq[2] * h, q[3] + rq[3] * h],
        [
            qd[0] + rqd[0] * h,
            qd[1] + rqd[1] * h,
            qd[2] + rqd[2] * h,
            qd[3] + rqd[3] * h,
        ],
    )
}

/// q̈ at a stage under `Model::accelerations`' checks; None where a lane fails them.
#[inline(always)]
fn rate(p: &Params, mass: &[f64; NX], s: &([F64x4; NQ], [F64x4; NQ]), tau: &[F64x4; NU]) -> Option<[F64x4; NQ]> {
    if !inputs_ok(&s.0, &s.1) {
        return None;
    }
    let a = accelerations(p, mass, s.0, s.1, tau).ok()?;
    all_finite(&a).then_some(a)
}
