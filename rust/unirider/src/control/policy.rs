//! The baselines as policies on the environment's observation (what `predict` returns): the
//! same information an agent gets, read back through [`crate::physics::observation::decode`].

use super::kind::ControllerKind;
use super::muscle_lqr::MuscleLqr;
use super::orbit_lqr::OrbitLqr;
use super::split_lqr::SplitLqr;
use super::trim_lqr::TrimLqr;
use crate::error::{Error, Result};
use crate::physics::model::Model;
use crate::physics::observation::{decode, Decoded, Layout, BASE_SIZE};

/// Checks that `obs` is whole finite rows of `width` entries, an observation layout's width
/// (the controllers read the base entries, which every layout starts with).
pub fn check_observations(obs: &[f32], width: usize) -> Result<()> {
    if !Layout::is_width(width) || !obs.len().is_multiple_of(width) {
        return Err(Error::Input(format!(
            "observations must be rows of an observation's entries ({BASE_SIZE} and more), got {} values in rows of {width}",
            obs.len()
        )));
    }
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        return Err(Error::Input(format!(
            "observation entry {i} (flat index) = {} is not finite",
            obs[i]
        )));
    }
    Ok(())
}

/// The baseline's torques (N·m) for each observation row (layout [`crate::physics::observation`]),
/// with the reference speed read from the row. Rows with the same ω_ref share one controller;
/// a new ω_ref builds (or fetches) its gains. The muscle LQR reads the rows' activations (it
/// refuses rows without) and assumes the default muscles' time constants.
pub fn torques_from_observations(
    kind: ControllerKind,
    model: &Model,
    obs: &[f32],
    width: usize,
) -> Result<Vec<[f64; 3]>> {
    check_observations(obs, width)?;
    let mut split: Vec<(u64, SplitLqr)> = Vec::new();
    let mut trim: Vec<(u64, TrimLqr)> = Vec::new();
    let mut orbit: Vec<(u64, OrbitLqr)> = Vec::new();
    let mut muscle: Vec<(u64, MuscleLqr)> = Vec::new();
    obs.chunks_exact(width)
        .map(|row| {
            let d = decode(row);
            let key = d.omega_ref.to_bits();
            Ok(match kind {
                ControllerKind::SplitLqr => {
                    if !split.iter().any(|(k, _)| *k == key) {
                        split.push((key, SplitLqr::new(model, d.omega_ref)?));
                    }
                    let c = &split.iter().find(|(k, _)| *k == key).expect("just inserted").1;
                    c.act_observed(model, &d)
                }
                ControllerKind::Mpc => {
                    return Err(Error::Input(
                        "\"mpc\" keeps a plan from step to step, so it is no policy of single \
                         observations: run it in the environment (controller=\"mpc\") or as \
                         unirider.control.MPC"
                            .into(),
                    ))
                }
                ControllerKind::OrbitLqr => {
                    if !orbit.iter().any(|(k, _)| *k == key) {
                        orbit.push((key, OrbitLqr::new(model, d.omega_ref)?));
                    }
                    let c = &orbit.iter().find(|(k, _)| *k == key).expect("just inserted").1;
                    c.act_observed(model, &d)
                }
                ControllerKind::MuscleLqr => {
                    if !muscle.iter().any(|(k, _)| *k == key) {
                        muscle.push((key, MuscleLqr::new(model, d.omega_ref)?));
                    }
                    let c = &muscle.iter().find(|(k, _)| *k == key).expect("just inserted").1;
                    c.act_observed(model, &d)?
                }
                ControllerKind::TrimLqr => {
                    if !trim.iter().any(|(k, _)| *k == key) {
                        trim.push((key, TrimLqr::new(model, d.omega_ref)?));
                    }
                    let c = &trim.iter().find(|(k, _)| *k == key).expect("just inserted").1;
                    c.act_observed(model, &d)
                }
            })
        })
        .collect()
}

/// One controller's torques for each observation row: its own gains (`act`, a controller at
/// reference speed `omega`) on the row's state and wheel-angle error. Every row must carry that
/// reference speed (as the observation's float32 holds it): a row of another ω_ref measures its
/// wheel-angle error against another reference, which this controller's gains do not track;
/// [`torques_from_observations`] is the policy that follows each row's own ω_ref.
pub fn torques_at_own_reference(
    omega: f64,
    obs: &[f32],
    width: usize,
    mut act: impl FnMut(&Decoded) -> Result<[f64; 3]>,
) -> Result<Vec<[f64; 3]>> {
    check_observations(obs, width)?;
    let own = omega as f32 as f64;
    obs.chunks_exact(width)
        .enumerate()
        .map(|(i, row)| {
            let d = decode(row);
            if d.omega_ref != own {
                return Err(Error::Input(format!(
                    "observation row {i} has ω_ref = {} rad/s, but this controller tracks ω = {omega} rad/s: \
                     its predict acts on observations of its own reference speed (the baseline policies follow \
                     each row's ω_ref)",
                    d.omega_ref
                )));
            }
            act(&d)
        })
        .collect()
}

/// Actions in [-1, 1]³ from torques: τ / (τb_max, τt_max, τt_max), clipped (the
/// environment's action scaling, so that `predict` returns what `step` takes).
pub fn actions_from_torques(model: &Model, tau: &[f64; 3]) -> [f32; 3] {
    let p = &model.params;
    let scale = p.tau_max();
    std::array::from_fn(|i| (tau[i] / scale[i]).clamp(-1.0, 1.0) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::trim_lqr::TrimLqr;
    use crate::physics::observation::{OMEGA_REF, WHEEL_ERROR};
    use crate::physics::params::Params;

    fn row(omega_ref: f32, wheel_error: f32) -> Vec<f32> {
        let mut o = vec![0.0f32; BASE_SIZE];
        o[1] = 1.0; // cos θw: θw = 0
        o[OMEGA_REF] = omega_ref;
        o[WHEEL_ERROR] = wheel_error;
        o
    }

    #[test]
    fn a_controller_predicts_with_its_own_gains_at_its_own_speed_only() {
        let model = Model::new(Params::default()).unwrap();
        // 10π is not a float32: the per-row policy builds gains at float32(10π), the
        // controller keeps its own.
        let omega = 10.0 * std::f64::consts::PI;
        let c = TrimLqr::new(&model, omega).unwrap();
        let obs: Vec<f32> = [row(omega as f32, 0.01), row(omega as f32, -0.02)].concat();
        let own = torques_at_own_reference(omega, &obs, BASE_SIZE, |d| Ok(c.act_observed(&model, d))).unwrap();
        for (k, chunk) in obs.chunks_exact(BASE_SIZE).enumerate() {
            assert_eq!(own[k], c.act_observed(&model, &decode(chunk)));
        }
        let per_row = torques_from_observations(ControllerKind::TrimLqr, &model, &obs, BASE_SIZE).unwrap();
        let rounded = TrimLqr::new(&model, omega as f32 as f64).unwrap();
        assert_eq!(per_row[0], rounded.act_observed(&model, &decode(&obs[..BASE_SIZE])));
        let other = [row(omega as f32, 0.0), row(2.0, 0.0)].concat();
        let e = torques_at_own_reference(omega, &other, BASE_SIZE, |d| Ok(c.act_observed(&model, d)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 1") && e.contains("ω_ref = 2 rad/s"), "{e}");
        let bad = torques_at_own_reference(omega, &obs[..BASE_SIZE - 1], BASE_SIZE, |d| {
            Ok(c.act_observed(&model, d))
        });
        assert!(bad.unwrap_err().to_string().contains("rows of 20"));
        // Rows wider than the base (an observation with blocks) read the same base entries.
        let wide: Vec<f32> = obs
            .chunks_exact(BASE_SIZE)
            .flat_map(|r| [r, &[0.5; 6]].concat())
            .collect();
        let same = torques_at_own_reference(omega, &wide, BASE_SIZE + 6, |d| Ok(c.act_observed(&model, d))).unwrap();
        assert_eq!(same, own);
        assert!(torques_at_own_reference(omega, &wide, BASE_SIZE - 1, |d| Ok(c.act_observed(&model, d))).is_err());
    }
}
