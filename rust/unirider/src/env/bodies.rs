//! Riders of different bodies in one batch (the `bodies` option of [`EnvConfig`]): each episode
//! draws its rider's height and mass uniformly on a grid of the ranges given, from the rider's
//! own random stream.
//!
//! The grid is what keeps a new body per episode cheap: every body of it is prepared once, when
//! the batch is made (its parameters and trim tables, `shared.rs`), so a reset only picks one;
//! a body's in-batch controller of a speed is built when a rider first rides that pair (an orbit
//! LQR's orbit takes a second). A finer grid costs construction time and memory, not stepping
//! time (README, "Riders as data").
//!
//! [`EnvConfig`]: crate::env::task::EnvConfig

use serde::{Deserialize, Deserializer, Serialize};

use crate::error::{Error, Result};
use crate::physics::body::{Body, HEIGHT_RANGE, MASS_RANGE};

/// Default grid steps: 5 cm and 5 kg (README, "Riders as data", for the measured trade-off).
pub const HEIGHT_STEP: f64 = 0.05;
pub const MASS_STEP: f64 = 5.0;
/// Most bodies in one grid.
pub const MAX_BODIES: usize = 2000;
/// Most trim tables (bodies × reference speeds) one batch prepares: ≈ 110 MB and ≈ 75 s of one
/// core at the default 72 crank angles.
pub const MAX_TABLES: usize = 10_000;

/// The `bodies` option: uniform ranges of height [m] and mass [kg], each `[lo, hi]` (or one
/// number for a fixed value), on a grid of the steps given.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BodyRanges {
    pub height: [f64; 2],
    pub mass: [f64; 2],
    pub height_step: f64,
    pub mass_step: f64,
}

/// `[lo, hi]` or one number (lo = hi), named in the message.
fn range(value: &serde_json::Value, name: &str) -> Result<[f64; 2]> {
    let bad = || {
        Err(Error::Input(format!(
            "bodies.{name} must be [lo, hi] (two numbers) or one number, got {value}"
        )))
    };
    if let Some(x) = value.as_f64() {
        return Ok([x, x]);
    }
    match value.as_array().map(|a| a.as_slice()) {
        Some([lo, hi]) => match (lo.as_f64(), hi.as_f64()) {
            (Some(lo), Some(hi)) => Ok([lo, hi]),
            _ => bad(),
        },
        _ => bad(),
    }
}

impl BodyRanges {
    /// From the JSON of the option, every message naming the field at fault.
    pub fn from_json(value: &serde_json::Value) -> Result<BodyRanges> {
        let Some(map) = value.as_object() else {
            return Err(Error::Input(format!(
                "bodies must be a mapping {{\"height\": [lo, hi], \"mass\": [lo, hi]}}, got {value}"
            )));
        };
        const KNOWN: [&str; 4] = ["height", "mass", "height_step", "mass_step"];
        if let Some(key) = map.keys().find(|k| !KNOWN.contains(&k.as_str())) {
            return Err(Error::Input(format!(
                "unknown bodies option {key:?} (known: {})",
                KNOWN.join(", ")
            )));
        }
        let need = |name: &str| {
            map.get(name)
                .ok_or_else(|| Error::Input(format!("bodies needs {name} (as [lo, hi] or one number)")))
        };
        let step = |name: &str, default: f64| match map.get(name) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .ok_or_else(|| Error::Input(format!("bodies.{name} must be a number, got {v}"))),
        };
        let ranges = BodyRanges {
            height: range(need("height")?, "height")?,
            mass: range(need("mass")?, "mass")?,
            height_step: step("height_step", HEIGHT_STEP)?,
            mass_step: step("mass_step", MASS_STEP)?,
        };
        ranges.validate()?;
        Ok(ranges)
    }

    /// Finite, positive, ordered ranges inside what [`Body`] supports, steps that make a grid
    /// of at most [`MAX_BODIES`].
    pub fn validate(&self) -> Result<()> {
        let bad = |msg: String| Err(Error::Input(msg));
        for (name, [lo, hi], [min, max], unit) in [
            ("height", self.height, HEIGHT_RANGE, "m"),
            ("mass", self.mass, MASS_RANGE, "kg"),
        ] {
            if !(lo.is_finite() && hi.is_finite()) {
                return bad(format!("bodies.{name} = [{lo}, {hi}] must be finite"));
            }
            if lo <= 0.0 || hi <= 0.0 {
                return bad(format!("bodies.{name} = [{lo}, {hi}] must be positive"));
            }
            if lo > hi {
                return bad(format!("bodies.{name} = [{lo}, {hi}] is empty: lo > hi"));
            }
            if lo < min || hi > max {
                return bad(format!(
                    "bodies.{name} = [{lo}, {hi}] {unit} leaves the supported [{min}, {max}] {unit}"
                ));
            }
        }
        for (name, step, [lo, hi]) in [
            ("height_step", self.height_step, self.height),
            ("mass_step", self.mass_step, self.mass),
        ] {
            if !(step.is_finite() && step > 0.0) && hi > lo {
                return bad(format!("bodies.{name} = {step} must be a positive number"));
            }
        }
        let (heights, masses) = (self.heights().len(), self.masses().len());
        if heights * masses > MAX_BODIES {
            return bad(format!(
                "bodies: {heights} heights × {masses} masses = {} bodies, at most {MAX_BODIES}: raise \
                 height_step or mass_step",
                heights * masses
            ));
        }
        Ok(())
    }

    /// The grid's heights [m], ascending: lo, lo + step, … up to hi.
    pub fn heights(&self) -> Vec<f64> {
        grid(self.height, self.height_step)
    }

    /// The grid's masses [kg], ascending.
    pub fn masses(&self) -> Vec<f64> {
        grid(self.mass, self.mass_step)
    }

    /// Every body of the grid, height-major: body k is (heights[k / masses], masses[k % masses]).
    pub fn bodies(&self) -> Result<Vec<Body>> {
        let masses = self.masses();
        let mut out = Vec::new();
        for h in self.heights() {
            for &m in &masses {
                out.push(Body::new(h, m)?);
            }
        }
        Ok(out)
    }
}

/// lo + i·step for i = 0 … ⌊(hi − lo)/step⌋, kept at most hi (rounding must not step past a
/// supported limit); only lo where lo = hi.
fn grid([lo, hi]: [f64; 2], step: f64) -> Vec<f64> {
    if hi <= lo || step.is_nan() || step <= 0.0 {
        return vec![lo];
    }
    let n = ((hi - lo) / step + 1e-9).floor().min(MAX_BODIES as f64) as usize;
    (0..=n).map(|i| (lo + i as f64 * step).min(hi)).collect()
}

/// The config field: null, or the mapping checked by [`BodyRanges::from_json`].
pub fn optional_ranges<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<Option<BodyRanges>, D::Error> {
    let value = serde_json::Value::deserialize(d)?;
    if value.is_null() {
        return Ok(None);
    }
    // The message alone: the config's own error adds "invalid input: environment option".
    BodyRanges::from_json(&value).map(Some).map_err(|e| match e {
        Error::Input(message) => serde::de::Error::custom(message),
        other => serde::de::Error::custom(other),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn json(s: &str) -> serde_json::Value {
        serde_json::from_str(s).unwrap()
    }

    #[test]
    fn ranges_make_a_grid_within_them() {
        let r = BodyRanges::from_json(&json(r#"{"height": [1.5, 1.9], "mass": [45, 95]}"#)).unwrap();
        assert_eq!(r.heights().len(), 9);
        assert_eq!(r.masses().len(), 11);
        assert!(r.heights().iter().all(|&h| (1.5..=1.9).contains(&h)));
        let bodies = r.bodies().unwrap();
        assert_eq!(bodies.len(), 99);
        assert_eq!((bodies[12].height, bodies[12].mass), (r.heights()[1], 50.0));
        // A range that ends on a supported limit stays inside it.
        let top = BodyRanges::from_json(&json(r#"{"height": [1.8, 2.1], "mass": 60, "height_step": 0.1}"#)).unwrap();
        assert_eq!(*top.heights().last().unwrap(), 2.1);
        top.bodies().unwrap();
        let one = BodyRanges::from_json(&json(r#"{"height": 1.3, "mass": [30, 30]}"#)).unwrap();
        assert_eq!(
            one.bodies().unwrap(),
            vec![Body {
                height: 1.3,
                mass: 30.0
            }]
        );
    }

    #[test]
    fn bad_ranges_are_named() {
        let err = |s: &str| BodyRanges::from_json(&json(s)).unwrap_err().to_string();
        assert!(err(r#"{"height": [1.9, 1.5], "mass": 60}"#).contains("bodies.height = [1.9, 1.5] is empty: lo > hi"));
        assert!(err(r#"{"height": [], "mass": 60}"#).contains("bodies.height must be [lo, hi]"));
        assert!(err(r#"{"height": [1.5, 1.6, 1.7], "mass": 60}"#).contains("bodies.height must be [lo, hi]"));
        assert!(err(r#"{"height": 1.7, "mass": [-5, 60]}"#).contains("bodies.mass = [-5, 60] must be positive"));
        assert!(err(r#"{"height": 1.7, "mass": [50, 500]}"#).contains("leaves the supported [20, 150] kg"));
        assert!(err(r#"{"height": [1.0, 1.7], "mass": 60}"#).contains("leaves the supported [1.15, 2.1] m"));
        assert!(err(r#"{"height": "tall", "mass": 60}"#).contains("bodies.height"));
        assert!(err(r#"{"height": 1.7}"#).contains("bodies needs mass"));
        assert!(err(r#"{"height": 1.7, "mass": 60, "weight": 3}"#).contains("unknown bodies option \"weight\""));
        assert!(err(r#"{"height": [1.5, 1.9], "mass": 60, "height_step": 0}"#).contains("bodies.height_step = 0"));
        assert!(err(r#"{"height": [1.2, 2.0], "mass": [20, 150], "height_step": 0.001}"#).contains("at most 2000"));
        assert!(err("[1.7, 60]").contains("bodies must be a mapping"));
    }
}
