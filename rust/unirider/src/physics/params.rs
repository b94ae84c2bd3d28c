//! Model parameters: every symbol of spec §7 under its spec name, with the spec defaults,
//! loaded by serde from TOML/JSON and validated before any model is built.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{Error, Result};

/// Which force divides τs in the MBP (spec §5). A definition of a model output, not a rule of
/// how the rider acts: it changes no trajectory, only what the MBP reports (`saddle.rs`), so it
/// stays with the model, whose `evaluate`/`saddle` compute the MBP without any environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MbpForce {
    /// The physical normal force of the saddle on the hip (what a pressure mat measures).
    Saddle,
    /// The paper's eq. 32: the hip's own constraint force on the saddle normal.
    Paper,
}

/// Every parameter of the Iwase-Åström rider (spec §7). SI units throughout.
#[allow(non_snake_case)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Gravitational acceleration g [m/s²]. Default 9.81: the paper's Table I (spec §7).
    pub g: f64,
    /// Wheel radius r_w [m]: the axle height, and ground travel per radian of θw. Default 0.225:
    /// the paper's Table I (spec §7).
    pub r_w: f64,
    /// Wheel mass m_w (tyre, rim, hub and cranks) [kg]. Default 2.0: spec §7 (the paper gives none).
    pub m_w: f64,
    /// Wheel moment of inertia about the axle J_w [kg·m²]. Default 0.060: spec §7.
    pub J_w: f64,
    /// Saddle mass m_s (frame and seat: every part that turns with θs) [kg]. Default 1.643: the
    /// paper's Table I (spec §7).
    pub m_s: f64,
    /// Saddle moment of inertia about its centre of mass J_s [kg·m²]. Default 0.0519: the paper's
    /// Table I (spec §7).
    pub J_s: f64,
    /// Distance from the axle to the saddle's centre of mass r_s [m]. Default 0.40: the paper's
    /// Table I (spec §7).
    pub r_s: f64,
    /// Distance from the axle to the saddle surface (the seat-post top, CP's origin) l_s [m].
    /// Default 0.62: spec §7, chosen so that the straight-down leg spans 95 % of its length.
    pub l_s: f64,
    /// Viscous friction between wheel and saddle C_ws [N·m·s/rad], acting on θ̇w − θ̇s; may be 0
    /// (passive motion then conserves energy). Default 0.0677: the paper's Table I (spec §7).
    pub C_ws: f64,
    /// Radius of the hip's rolling arc R [m]: the arc rolls without slip on the flat saddle, so
    /// CP = R (θh − θs) (eq. 30). Default 0.15: spec §7 (the paper's Table III is missing).
    pub R: f64,
    /// Height of the hip's centre of mass above the saddle surface at φ = θh − θs = 0, r_h [m];
    /// must be < R. Default 0.11: spec §7.
    pub r_h: f64,
    /// Height of the hip joint above the saddle surface at φ = 0, l_h [m]; must be < R. Default
    /// 0.08: spec §7.
    pub l_h: f64,
    /// Hip (pelvis) mass m_h [kg]. Default 8.52: spec §7, 0.142 of a 60 kg rider (anthropometric
    /// segment fraction).
    pub m_h: f64,
    /// Hip moment of inertia about its centre of mass J_h [kg·m²]. Default 0.085: spec §7.
    pub J_h: f64,
    /// Distance from the hip joint to the upper body's centre of mass r_b [m]. Default 0.32:
    /// spec §7.
    pub r_b: f64,
    /// Upper-body mass m_b (trunk above the pelvis, head and arms) [kg]. Default 32.16: spec §7,
    /// 0.536 of a 60 kg rider.
    pub m_b: f64,
    /// Upper-body moment of inertia about its centre of mass J_b [kg·m²]. Default 1.40: spec §7.
    pub J_b: f64,
    /// Thigh length l_t (hip joint to knee) [m]. Default 0.42: spec §7 (a 1.70 m adult).
    pub l_t: f64,
    /// Distance from the knee to the thigh's centre of mass r_t [m]. Default 0.238: spec §7.
    pub r_t: f64,
    /// Mass of one thigh m_t [kg]. Default 6.00: spec §7, 0.100 of a 60 kg rider.
    pub m_t: f64,
    /// Thigh moment of inertia about its centre of mass J_t [kg·m²]. Default 0.110: spec §7.
    pub J_t: f64,
    /// Shank (cnemis) length l_c (pedal/ankle to knee) [m]. Default 0.42: spec §7.
    pub l_c: f64,
    /// Distance from the pedal (ankle) to the shank's centre of mass r_c [m]. Default 0.238:
    /// spec §7.
    pub r_c: f64,
    /// Mass of one shank m_c [kg]. Default 2.79: spec §7, 0.0465 of a 60 kg rider.
    pub m_c: f64,
    /// Shank moment of inertia about its centre of mass J_c [kg·m²]. Default 0.0449: spec §7.
    pub J_c: f64,
    /// Mass of one pedal+foot body m_p (centre of mass on the crank pin) [kg]. Default 1.02:
    /// spec §7, the foot (0.0145 of 60 kg) plus a 0.15 kg pedal.
    pub m_p: f64,
    /// Pedal+foot moment of inertia about the crank pin J_p [kg·m²]. Default 0.013: spec §7.
    pub J_p: f64,
    /// Crank length r_p (axle to pedal pin) [m]. Default 0.10: spec §7.
    pub r_p: f64,
    /// Limit on |τb|, the torque of the hip on the upper body [N·m]. Default 150: spec §7.
    pub tau_b_max: f64,
    /// Limit on |τtL| and |τtR|, the torques of the hip on the thighs [N·m]. Default 150: spec §7.
    pub tau_t_max: f64,
    /// Half length of the saddle [m]: the rider slides off when |cp| exceeds it. Default
    /// 0.12: spec §7.
    pub saddle_half_length: f64,
    /// Which force divides τs in the MBP (spec §5): "saddle" (default, the physical saddle
    /// force) or "paper" (eq. 32's F). How "feet only push" is enforced (`pedal_mode`) is no
    /// parameter: it is the environment's rule (`EnvConfig::pedal_mode`) and `simulate`'s option.
    pub mbp_force: MbpForce,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            g: 9.81,
            r_w: 0.225,
            m_w: 2.0,
            J_w: 0.060,
            m_s: 1.643,
            J_s: 0.0519,
            r_s: 0.40,
            l_s: 0.62,
            C_ws: 0.0677,
            R: 0.15,
            r_h: 0.11,
            l_h: 0.08,
            m_h: 8.52,
            J_h: 0.085,
            r_b: 0.32,
            m_b: 32.16,
            J_b: 1.40,
            l_t: 0.42,
            r_t: 0.238,
            m_t: 6.00,
            J_t: 0.110,
            l_c: 0.42,
            r_c: 0.238,
            m_c: 2.79,
            J_c: 0.0449,
            m_p: 1.02,
            J_p: 0.013,
            r_p: 0.10,
            tau_b_max: 150.0,
            tau_t_max: 150.0,
            saddle_half_length: 0.12,
            mbp_force: MbpForce::Saddle,
        }
    }
}

/// Largest parameter file read (bytes): a parameter set is a few hundred bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 20;
/// Largest magnitude of any parameter (SI units): far beyond any rider or unicycle, and small
/// enough that energies and forces stay finite.
pub const MAX_MAGNITUDE: f64 = 1e6;

/// The text of a regular file of at most [`MAX_FILE_BYTES`] (a FIFO would block, `/dev/zero`
/// would never end).
fn read_small_file(path: &Path) -> Result<String> {
    use std::io::Read;
    let cannot = |e: std::io::Error| Error::Params(format!("cannot read {}: {e}", path.display()));
    let meta = std::fs::metadata(path).map_err(cannot)?;
    if !meta.is_file() {
        return Err(Error::Params(format!("{} is not a regular file", path.display())));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(Error::Params(format!(
            "{} has {} bytes: a parameter file holds at most {MAX_FILE_BYTES}",
            path.display(),
            meta.len()
        )));
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(cannot)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(cannot)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(Error::Params(format!(
            "{} grew past {MAX_FILE_BYTES} bytes while read",
            path.display()
        )));
    }
    Ok(text)
}

/// Why a parameter set naming `pedal_mode` is refused: it moved to the environment.
pub const PEDAL_MODE_MOVED: &str = "pedal_mode is not a model parameter: it is the environment's rule of how a \
     commanded torque becomes the applied one; set it in the environment's config (config={\"pedal_mode\": ...}, \
     or the environments' pedal_mode= argument) or pass it to Model.simulate(..., pedal_mode=...)";

/// Refuses a parameter set that names an option which is no parameter (any more).
fn refuse_moved<'a>(mut keys: impl Iterator<Item = &'a str>) -> Result<()> {
    if keys.any(|k| k == "pedal_mode") {
        return Err(Error::Params(PEDAL_MODE_MOVED.into()));
    }
    Ok(())
}

fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

impl Params {
    /// Parameters from a TOML (`.toml`) or JSON (`.json`) file of overrides; validated.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Params> {
        let path = path.as_ref();
        let text = read_small_file(path)?;
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext.to_ascii_lowercase().as_str() {
            "toml" => Self::from_toml(&text),
            "json" => Self::from_json(&text),
            _ => Err(Error::Params(format!(
                "{}: unknown parameter file type {ext:?} (use .toml or .json)",
                path.display()
            ))),
        }
    }

    pub fn from_toml(text: &str) -> Result<Params> {
        if let Ok(table) = toml::from_str::<toml::Table>(text) {
            refuse_moved(table.keys().map(String::as_str))?;
        }
        let p: Params = toml::from_str(text).map_err(|e| Error::Params(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    pub fn from_json(text: &str) -> Result<Params> {
        // serde would also fill the struct from an array, field by field in order.
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| Error::Params(e.to_string()))?;
        if !value.is_object() {
            return Err(Error::Params(format!(
                "a JSON parameter file must hold an object of name: value pairs, got {}",
                json_kind(&value)
            )));
        }
        refuse_moved(value.as_object().into_iter().flat_map(|m| m.keys().map(String::as_str)))?;
        let p: Params = serde_json::from_value(value).map_err(|e| Error::Params(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// The defaults with the overrides of a JSON object applied (the Python dict path).
    pub fn with_overrides(overrides: &serde_json::Value) -> Result<Params> {
        Self::check_overrides(overrides)?;
        let p: Params = serde_json::from_value(overrides.clone()).map_err(|e| Error::Params(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }

    /// Checks a JSON object of overrides key by key (known names, a number for a numeric
    /// parameter, a string for `mbp_force`), so that every message names the parameter at fault.
    pub fn check_overrides(overrides: &serde_json::Value) -> Result<()> {
        if !(overrides.is_object() || overrides.is_null()) {
            return Err(Error::Params(format!(
                "parameter overrides must be an object of name: value pairs, got {}",
                json_kind(overrides)
            )));
        }
        if let Some(map) = overrides.as_object() {
            refuse_moved(map.keys().map(String::as_str))?;
            let defaults = Params::default().to_json();
            for (key, value) in map {
                let Some(default) = defaults.get(key) else {
                    let known: Vec<&str> = Params::default().numeric().iter().map(|(n, _)| *n).collect();
                    return Err(Error::Params(format!(
                        "unknown parameter {key:?} (known: {}, mbp_force)",
                        known.join(", ")
                    )));
                };
                if default.is_number() != value.is_number() {
                    let kind = if default.is_number() { "a number" } else { "a string" };
                    return Err(Error::Params(format!("{key} must be {kind}, got {value}")));
                }
            }
        }
        Ok(())
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("Params serialise to JSON")
    }

    /// The actuator limits in the order of τ = (τb, τtL, τtR).
    pub fn tau_max(&self) -> [f64; 3] {
        [self.tau_b_max, self.tau_t_max, self.tau_t_max]
    }

    /// The numeric parameters with their names, in spec order.
    pub fn numeric(&self) -> [(&'static str, f64); 31] {
        [
            ("g", self.g),
            ("r_w", self.r_w),
            ("m_w", self.m_w),
            ("J_w", self.J_w),
            ("m_s", self.m_s),
            ("J_s", self.J_s),
            ("r_s", self.r_s),
            ("l_s", self.l_s),
            ("C_ws", self.C_ws),
            ("R", self.R),
            ("r_h", self.r_h),
            ("l_h", self.l_h),
            ("m_h", self.m_h),
            ("J_h", self.J_h),
            ("r_b", self.r_b),
            ("m_b", self.m_b),
            ("J_b", self.J_b),
            ("l_t", self.l_t),
            ("r_t", self.r_t),
            ("m_t", self.m_t),
            ("J_t", self.J_t),
            ("l_c", self.l_c),
            ("r_c", self.r_c),
            ("m_c", self.m_c),
            ("J_c", self.J_c),
            ("m_p", self.m_p),
            ("J_p", self.J_p),
            ("r_p", self.r_p),
            ("tau_b_max", self.tau_b_max),
            ("tau_t_max", self.tau_t_max),
            ("saddle_half_length", self.saddle_half_length),
        ]
    }

    /// Checks what the model needs to be well defined; the message names the value.
    pub fn validate(&self) -> Result<()> {
        for (name, value) in self.numeric() {
            if !value.is_finite() {
                return Err(Error::Params(format!("{name} = {value} is not finite")));
            }
            if value.abs() > MAX_MAGNITUDE {
                return Err(Error::Params(format!(
                    "{name} = {value:e} must be at most {MAX_MAGNITUDE:e}"
                )));
            }
            // Friction may be zero (passive, energy-conserving motion); everything else is a
            // mass, inertia, length, limit or g, which must be strictly positive.
            let ok = if name == "C_ws" { value >= 0.0 } else { value > 0.0 };
            if !ok {
                let need = if name == "C_ws" { ">= 0" } else { "> 0" };
                return Err(Error::Params(format!("{name} = {value} must be {need}")));
            }
        }
        if self.R <= self.r_h {
            return Err(Error::Params(format!(
                "R = {} must exceed r_h = {} (the hip CoG lies inside its rolling arc)",
                self.R, self.r_h
            )));
        }
        if self.R <= self.l_h {
            return Err(Error::Params(format!(
                "R = {} must exceed l_h = {} (the hip joint lies inside its rolling arc)",
                self.R, self.l_h
            )));
        }
        // Upright posture: the hip joint is straight above the axle at l_s + l_h, the pedals
        // circle the axle at r_p, so the hip-to-pedal distance spans l_s + l_h ± r_p.
        let hip_height = self.l_s + self.l_h;
        let longest = hip_height + self.r_p;
        let shortest = hip_height - self.r_p;
        let reach = self.l_c + self.l_t;
        if longest >= reach {
            return Err(Error::Params(format!(
                "legs cannot reach the pedals: upright, with the pedal at the bottom (θw = π rad \
                 for the left leg) |J − x_p| = {longest:.3} m >= l_c + l_t = {reach:.3} m"
            )));
        }
        let fold = (self.l_c - self.l_t).abs();
        if shortest <= fold {
            return Err(Error::Params(format!(
                "legs cannot fold enough: upright, with the pedal at the top (θw = 0 for the left \
                 leg) |J − x_p| = {shortest:.3} m <= |l_c − l_t| = {fold:.3} m"
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let p = Params::default();
        p.validate().unwrap();
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(Params::from_json(&json).unwrap(), p);
        let toml_text = toml::to_string(&p).unwrap();
        assert_eq!(Params::from_toml(&toml_text).unwrap(), p);
    }

    #[test]
    fn overrides_keep_the_other_defaults() {
        let p = Params::from_toml("m_b = 25.0\nmbp_force = \"paper\"\n").unwrap();
        assert_eq!(p.m_b, 25.0);
        assert_eq!(p.mbp_force, MbpForce::Paper);
        assert_eq!(p.m_h, Params::default().m_h);
    }

    #[test]
    fn pedal_mode_is_refused_with_where_it_went() {
        let json = |s: &str| serde_json::from_str::<serde_json::Value>(s).unwrap();
        for e in [
            Params::from_toml("m_b = 25.0\npedal_mode = \"clip\"\n").unwrap_err(),
            Params::from_json(r#"{"pedal_mode": "project"}"#).unwrap_err(),
            Params::with_overrides(&json(r#"{"m_b": 30.0, "pedal_mode": "free"}"#)).unwrap_err(),
        ] {
            let e = e.to_string();
            assert!(
                e.contains("pedal_mode is not a model parameter") && e.contains("config="),
                "{e}"
            );
        }
        assert!(Params::default().to_json().get("pedal_mode").is_none());
    }

    fn err(text: &str) -> String {
        Params::from_toml(text).unwrap_err().to_string()
    }

    #[test]
    fn invalid_parameters_are_named() {
        assert!(err("m_q = 1.0").contains("m_q"), "{}", err("m_q = 1.0"));
        assert!(err("m_b = -3.0").contains("m_b = -3"));
        assert!(err("J_h = 0.0").contains("J_h"));
        assert!(err("C_ws = -0.1").contains("C_ws"));
        assert!(err("R = 0.1").contains("r_h"));
        assert!(err("R = 0.075\nr_h = 0.05").contains("l_h"));
        assert!(err("l_s = 0.9").contains("cannot reach"));
        assert!(err("mbp_force = \"glue\"").contains("glue"));
        assert!(err("pedal_mode = \"glue\"").contains("pedal_mode is not a model parameter"));
        let nan = Params {
            l_t: f64::NAN,
            ..Params::default()
        };
        assert!(nan.validate().unwrap_err().to_string().contains("l_t"));
    }
}
