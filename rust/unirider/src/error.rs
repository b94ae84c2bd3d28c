//! The core's one error type; the binding turns every variant into a Python `ValueError`
//! (`Interrupted` into the exception its interrupt hook caught, such as `KeyboardInterrupt`).

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A parameter set that the model cannot use.
    #[error("invalid parameters: {0}")]
    Params(String),
    /// A rider state outside the model's reach (legs out of reach, non-finite values).
    #[error("invalid state: {0}")]
    State(String),
    /// Malformed input: wrong shape, NaN/inf, out-of-range option.
    #[error("invalid input: {0}")]
    Input(String),
    /// A long call stopped early at the caller's request (see `interrupt`).
    #[error("interrupted")]
    Interrupted,
}

impl Error {
    /// The error as an input error with `context` before its message ("body 1.5 m, 60 kg:
    /// invalid parameters: …"; an input error's own message follows the context directly, so
    /// that "invalid input" is said once); an interruption stays an interruption through every
    /// layer that adds context, so that Ctrl-C is never reported as bad input.
    pub fn within(self, context: impl std::fmt::Display) -> Error {
        match self {
            Error::Interrupted => Error::Interrupted,
            Error::Input(message) => Error::Input(format!("{context}: {message}")),
            e => Error::Input(format!("{context}: {e}")),
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Fails with a message naming `what` and the index of the first non-finite entry.
pub fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::Input(format!("{what}[{i}] = {} is not finite", values[i]))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn context_comes_first_and_each_kind_is_named_once() {
        let inner = Error::Input("no feasible orbit".into()).within("controller \"orbit_lqr\" at ω = 22.222 rad/s");
        let outer = inner.within("body 1.5 m, 60 kg");
        assert_eq!(
            outer.to_string(),
            "invalid input: body 1.5 m, 60 kg: controller \"orbit_lqr\" at ω = 22.222 rad/s: no feasible orbit"
        );
        let params = Error::Params("m_b = -1".into()).within("body 1.5 m, 60 kg");
        assert_eq!(
            params.to_string(),
            "invalid input: body 1.5 m, 60 kg: invalid parameters: m_b = -1"
        );
        assert_eq!(Error::Interrupted.within("anything"), Error::Interrupted);
    }
}
