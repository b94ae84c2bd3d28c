//! A rider's parameters from a height and a mass ([`Params::from_body`]): the rider's segments
//! from standard anthropometric fractions, the unicycle sized for the rider by the rule of spec
//! §7, the saddle and the friction the paper's Table I.
//!
//! The fractions are those of D. A. Winter, *Biomechanics and Motor Control of Human Movement*,
//! 4th ed., Wiley, 2009, Table 4.1 (segment mass / body mass, centre of mass along the segment,
//! radius of gyration about it; Dempster's cadaver data) and Fig. 4.1 (segment length / height;
//! Drillis and Contini). They are the fractions the spec's default rider (§7: 1.70 m, 60 kg) is
//! built from, so [`Params::from_body`]`(1.70, 60.0)` gives the defaults up to their rounding.
//! The hip's rolling arc, the hip's and the upper body's centres of mass and inertias are
//! shapes of this model's own (an arc rolling on a saddle, one rigid link for the trunk, head
//! and arms) with no column in the table: they scale from the spec's adult by geometric
//! similarity (lengths ∝ height, inertias ∝ segment mass · height²).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::params::{MbpForce, Params};

/// A rider's height [m] and mass [kg].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body {
    pub height: f64,
    pub mass: f64,
}

/// Heights accepted [m]. Below 1.15 m the paper's saddle (its centre of mass r_s = 0.40 m above
/// the axle, Table I) would sit above the seat of a unicycle sized for the rider (l_s < r_s at
/// 1.11 m); above 2.10 m lies beyond the adults whose proportions the table describes.
pub const HEIGHT_RANGE: [f64; 2] = [1.15, 2.10];
/// Masses accepted [kg]: a 20 kg child to a 150 kg adult. The fractions were measured on
/// adults of ordinary build; far from it (a 1.2 m child of 100 kg) they are an extrapolation.
pub const MASS_RANGE: [f64; 2] = [20.0, 150.0];

/// Segment fractions of Winter (2009), Table 4.1 and Fig. 4.1.
pub mod winter {
    /// Pelvis mass / body mass: the model's hip.
    pub const PELVIS_MASS: f64 = 0.142;
    /// Thorax 0.216 + abdomen 0.139 + head and neck 0.081 + two arms 2 × 0.050: the model's
    /// upper body, everything of HAT (0.678) above the pelvis.
    pub const UPPER_BODY_MASS: f64 = 0.216 + 0.139 + 0.081 + 2.0 * 0.050;
    /// Thigh mass / body mass (one leg).
    pub const THIGH_MASS: f64 = 0.100;
    /// Leg (shank) mass / body mass.
    pub const SHANK_MASS: f64 = 0.0465;
    /// Foot mass / body mass.
    pub const FOOT_MASS: f64 = 0.0145;
    /// Thigh length (hip joint to knee) / height (Fig. 4.1).
    pub const THIGH_LENGTH: f64 = 0.245;
    /// Leg length (knee to ankle) / height (Fig. 4.1).
    pub const SHANK_LENGTH: f64 = 0.246;
    /// Foot length / height (Fig. 4.1).
    pub const FOOT_LENGTH: f64 = 0.152;
    /// Thigh centre of mass from its distal end (the knee) / thigh length.
    pub const THIGH_COM_FROM_KNEE: f64 = 0.567;
    /// Leg centre of mass from its distal end (the ankle) / leg length.
    pub const SHANK_COM_FROM_ANKLE: f64 = 0.567;
    /// Radii of gyration about the centre of mass / segment length.
    pub const THIGH_GYRATION: f64 = 0.323;
    pub const SHANK_GYRATION: f64 = 0.302;
    pub const FOOT_GYRATION: f64 = 0.475;
}

/// The spec's default rider (§7), the reference of the similarity rules.
pub const SPEC_ADULT: Body = Body {
    height: 1.70,
    mass: 60.0,
};

/// The pedal's own mass [kg], on the crank pin with the foot (spec §7).
pub const PEDAL_MASS: f64 = 0.15;

/// Share of the leg's length that the straight-down leg spans on the spec §7 unicycle.
pub const LEG_REACH: f64 = 0.95;

impl Body {
    /// A body of this height and mass, or an error naming the value and the limit it breaks.
    pub fn new(height: f64, mass: f64) -> Result<Body> {
        check("height", height, "m", HEIGHT_RANGE)?;
        check("mass", mass, "kg", MASS_RANGE)?;
        Ok(Body { height, mass })
    }
}

fn check(name: &str, value: f64, unit: &str, [lo, hi]: [f64; 2]) -> Result<()> {
    let bad = |why: String| Err(Error::Params(format!("body {name} = {value} {unit} {why}")));
    if !value.is_finite() {
        return bad("is not finite".into());
    }
    if value <= 0.0 {
        return bad("must be positive".into());
    }
    if value < lo {
        return bad(format!("is below the smallest supported, {lo} {unit}"));
    }
    if value > hi {
        return bad(format!("is above the largest supported, {hi} {unit}"));
    }
    Ok(())
}

/// Parameters given by name: the numeric ones and `mbp_force`.
struct Given {
    numbers: Vec<(String, f64)>,
    mbp_force: Option<MbpForce>,
}

/// The overrides of `given`, checked: parameter names, numbers for the numeric ones, a string
/// for `mbp_force`.
fn given_values(given: &serde_json::Value) -> Result<Given> {
    Params::check_overrides(given)?;
    let mut numbers = Vec::new();
    let mut mbp = None;
    for (key, value) in given.as_object().into_iter().flatten() {
        if key == "mbp_force" {
            mbp = Some(serde_json::from_value(value.clone()).map_err(|e| Error::Params(format!("mbp_force: {e}")))?);
        } else {
            let v = value.as_f64().expect("check_overrides keeps numbers for numeric names");
            numbers.push((key.clone(), v));
        }
    }
    Ok(Given {
        numbers,
        mbp_force: mbp,
    })
}

impl Params {
    /// The parameters of a rider of this height [m] and mass [kg] (module doc for the rules).
    pub fn from_body(height: f64, mass: f64) -> Result<Params> {
        Self::from_body_with(height, mass, &serde_json::Value::Null)
    }

    /// The same with some parameters given (a JSON object of name: value, as for
    /// [`Params::with_overrides`]): a given symbol replaces the derived one, and the symbols
    /// derived from it follow it (a given l_t moves r_t, J_t and l_s; r_p moves l_s; r_w and
    /// m_w move J_w).
    pub fn from_body_with(height: f64, mass: f64, given: &serde_json::Value) -> Result<Params> {
        let body = Body::new(height, mass)?;
        let Given { numbers, mbp_force } = given_values(given)?;
        let pick = |name: &str, derived: f64| numbers.iter().find(|(n, _)| n == name).map_or(derived, |&(_, v)| v);
        let spec = Params::default();
        // Geometric similarity to the spec's adult (module doc).
        let length = body.height / SPEC_ADULT.height;
        let inertia = body.mass / SPEC_ADULT.mass * length * length;

        // The rider: Winter's fractions.
        let m_h = pick("m_h", winter::PELVIS_MASS * body.mass);
        let m_b = pick("m_b", winter::UPPER_BODY_MASS * body.mass);
        let m_t = pick("m_t", winter::THIGH_MASS * body.mass);
        let m_c = pick("m_c", winter::SHANK_MASS * body.mass);
        let foot = winter::FOOT_MASS * body.mass;
        let l_t = pick("l_t", winter::THIGH_LENGTH * body.height);
        let l_c = pick("l_c", winter::SHANK_LENGTH * body.height);
        let foot_length = winter::FOOT_LENGTH * body.height;
        let segment_inertia = |m: f64, gyration: f64, l: f64| m * (gyration * l).powi(2);
        // The model's own shapes: similarity.
        let l_h = pick("l_h", spec.l_h * length);

        // The unicycle: wheel and crank in proportion to the rider, the wheel's radius of
        // gyration the same share of its radius; the seat post so that the straight-down leg
        // (upright, pedal at the bottom: |J − x_p| = l_s + l_h + r_p) spans 95 % of l_t + l_c.
        let r_w = pick("r_w", spec.r_w * length);
        let m_w = pick("m_w", spec.m_w);
        let wheel_gyration = (spec.J_w / spec.m_w).sqrt() / spec.r_w;
        let r_p = pick("r_p", spec.r_p * length);
        let l_s = pick("l_s", LEG_REACH * (l_t + l_c) - l_h - r_p);

        let p = Params {
            g: pick("g", spec.g),
            r_w,
            m_w,
            J_w: pick("J_w", m_w * (wheel_gyration * r_w).powi(2)),
            // Table I.
            m_s: pick("m_s", spec.m_s),
            J_s: pick("J_s", spec.J_s),
            r_s: pick("r_s", spec.r_s),
            l_s,
            C_ws: pick("C_ws", spec.C_ws),
            R: pick("R", spec.R * length),
            r_h: pick("r_h", spec.r_h * length),
            l_h,
            m_h,
            J_h: pick("J_h", spec.J_h * inertia),
            r_b: pick("r_b", spec.r_b * length),
            m_b,
            J_b: pick("J_b", spec.J_b * inertia),
            l_t,
            r_t: pick("r_t", winter::THIGH_COM_FROM_KNEE * l_t),
            m_t,
            J_t: pick("J_t", segment_inertia(m_t, winter::THIGH_GYRATION, l_t)),
            l_c,
            r_c: pick("r_c", winter::SHANK_COM_FROM_ANKLE * l_c),
            m_c,
            J_c: pick("J_c", segment_inertia(m_c, winter::SHANK_GYRATION, l_c)),
            // The foot's centre of mass sits on the crank pin (spec §6): its inertia about the
            // pin is the one about its own centre of mass; the pedal adds mass only.
            m_p: pick("m_p", foot + PEDAL_MASS),
            J_p: pick("J_p", segment_inertia(foot, winter::FOOT_GYRATION, foot_length)),
            r_p,
            // Strength by similarity: the moment of the body's own weight at its own size.
            tau_b_max: pick("tau_b_max", spec.tau_b_max * body.mass / SPEC_ADULT.mass * length),
            tau_t_max: pick("tau_t_max", spec.tau_t_max * body.mass / SPEC_ADULT.mass * length),
            saddle_half_length: pick("saddle_half_length", spec.saddle_half_length),
            mbp_force: mbp_force.unwrap_or(spec.mbp_force),
        };
        p.validate().map_err(|e| {
            Error::Params(format!(
                "the body of height {height} m and mass {mass} kg with the parameters given: {e}"
            ))
        })?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest relative difference from the defaults per symbol, at 1.70 m / 60 kg.
    fn differences() -> Vec<(&'static str, f64)> {
        let derived = Params::from_body(1.70, 60.0).unwrap();
        let spec = Params::default();
        derived
            .numeric()
            .iter()
            .zip(spec.numeric())
            .map(|(&(name, d), (_, s))| (name, (d - s).abs() / s.abs().max(f64::MIN_POSITIVE)))
            .collect()
    }

    #[test]
    fn the_spec_adult_gives_the_defaults_up_to_their_rounding() {
        for (name, rel) in differences() {
            // §7 rounds the leg lengths to 0.42 m (0.4165, 0.4182) and derives r_t, r_c, J_t,
            // J_c and l_s from the rounded lengths; every other symbol is exact.
            let bound = match name {
                "l_t" | "l_c" | "r_t" | "r_c" | "J_c" | "J_p" => 0.01,
                "J_t" | "l_s" => 0.014,
                _ => 1e-12,
            };
            assert!(rel <= bound, "{name}: relative difference {rel:.2e} > {bound}");
        }
        let p = Params::from_body(1.70, 60.0).unwrap();
        assert_eq!(p.mbp_force, MbpForce::Saddle);
        // The masses are the table's fractions exactly.
        assert!((p.m_b - 32.16).abs() < 1e-12 && (p.m_p - 1.02).abs() < 1e-12);
    }

    #[test]
    fn bodies_scale_and_stay_valid_over_the_supported_range() {
        for &h in &[HEIGHT_RANGE[0], 1.2, 1.5, 1.95, HEIGHT_RANGE[1]] {
            for &m in &[MASS_RANGE[0], 25.0, 60.0, 110.0, MASS_RANGE[1]] {
                let p = Params::from_body(h, m).unwrap();
                // The straight-down leg spans 95 % of its length.
                let span = (p.l_s + p.l_h + p.r_p) / (p.l_t + p.l_c);
                assert!((span - LEG_REACH).abs() < 1e-12, "{h} {m}: {span}");
                let rider = p.m_h + p.m_b + 2.0 * (p.m_t + p.m_c + p.m_p - PEDAL_MASS);
                assert!((rider - m).abs() < 1e-9 * m, "{h} {m}: rider mass {rider}");
                assert!(p.l_s > p.r_s, "{h} {m}: the seat below the saddle's centre of mass");
            }
        }
        let (child, adult) = (
            Params::from_body(1.2, 25.0).unwrap(),
            Params::from_body(1.95, 110.0).unwrap(),
        );
        assert!(child.r_w < 0.17 && adult.r_w > 0.25);
        assert!(child.tau_b_max < 50.0 && adult.tau_b_max > 300.0);
        assert_eq!((child.m_s, child.C_ws), (Params::default().m_s, Params::default().C_ws));
    }

    #[test]
    fn given_symbols_replace_the_derived_ones_and_move_what_follows_them() {
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        let base = Params::from_body(1.5, 45.0).unwrap();
        let p = Params::from_body_with(1.5, 45.0, &json(r#"{"r_p": 0.08, "r_w": 0.2, "mbp_force": "paper"}"#)).unwrap();
        assert_eq!((p.r_p, p.r_w, p.mbp_force), (0.08, 0.2, MbpForce::Paper));
        assert!(
            (p.l_s - (base.l_s + base.r_p - 0.08)).abs() < 1e-12,
            "the seat post follows the crank"
        );
        assert!((p.J_w / p.r_w.powi(2) - base.J_w / base.r_w.powi(2)).abs() < 1e-12);
        let long = Params::from_body_with(1.5, 45.0, &json(r#"{"l_t": 0.40}"#)).unwrap();
        assert!((long.r_t - 0.567 * 0.40).abs() < 1e-12 && long.l_s > base.l_s);
        assert_eq!(long.m_t, base.m_t);
    }

    #[test]
    fn bad_bodies_and_given_values_are_named() {
        let err = |h: f64, m: f64| Params::from_body(h, m).unwrap_err().to_string();
        assert!(
            err(f64::NAN, 60.0).contains("height = NaN m is not finite"),
            "{}",
            err(f64::NAN, 60.0)
        );
        assert!(err(1.7, f64::INFINITY).contains("mass = inf kg is not finite"));
        assert!(err(-1.7, 60.0).contains("height = -1.7 m must be positive"));
        assert!(err(1.7, 0.0).contains("mass = 0 kg must be positive"));
        assert!(err(1.0, 60.0).contains("below the smallest supported, 1.15 m"));
        assert!(err(1.7, 200.0).contains("above the largest supported, 150 kg"));
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        let given = |s: &str| Params::from_body_with(1.7, 60.0, &json(s)).unwrap_err().to_string();
        assert!(given(r#"{"r_q": 1.0}"#).contains("unknown parameter \"r_q\""));
        assert!(given(r#"{"r_p": "long"}"#).contains("r_p must be a number"));
        assert!(
            given(r#"{"l_s": 0.9}"#).contains("cannot reach"),
            "{}",
            given(r#"{"l_s": 0.9}"#)
        );
        assert!(given(r#"{"m_b": -1.0}"#).contains("m_b = -1"));
    }
}
