//! The one error type of the core. Every variant names what was wrong, the offending value and
//! what is allowed, so that the Python layer can raise it unchanged as a `ValueError`.

use thiserror::Error;

/// Errors raised by validation anywhere in the core.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A numeric value outside its validated range.
    #[error(
        "{name} = {} is out of range: allowed {} <= {name} <= {}",
        Num(*value),
        Num(*min),
        Num(*max)
    )]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    /// A NaN or infinite value where a finite number is required.
    #[error("{name} must be finite, got {value}")]
    NotFinite { name: String, value: f64 },
    /// A non-integer value for an integer quantity.
    #[error("{name} must be a whole number, got {}", Num(*value))]
    NotInteger { name: String, value: f64 },
    /// A value of the wrong type (`expected` in words, `got` the type's name).
    #[error("{name} must be {expected}, got {got}")]
    WrongType {
        name: String,
        expected: String,
        got: &'static str,
    },
    /// A name that is not one of the known ones (parameter, reference, option).
    #[error("unknown {kind} `{name}`; allowed: {allowed}")]
    Unknown {
        kind: &'static str,
        name: String,
        allowed: String,
    },
    /// Any other invalid input, with a sentence saying what is allowed.
    #[error("{name}: {message}")]
    Invalid { name: String, message: String },
    /// An operation that needs state the object does not have yet (for example `step` before `reset`).
    #[error("{0}")]
    State(String),
    /// A long call stopped by the embedding program's interrupt hook (see [`crate::interrupt`]).
    #[error("interrupted")]
    Interrupted,
    /// An allocation whose size comes from the caller failed.
    #[error("{what} needs {bytes} bytes, which could not be allocated")]
    OutOfMemory { what: String, bytes: usize },
}

/// A number as an error message shows it: as Rust writes it (the shortest that reads back
/// exactly), but in exponent form where that would run to many digits (|x| ≥ 10¹⁶ or below
/// 10⁻⁹), so that `1e308` is not three hundred digits long.
struct Num(f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && (a >= 1e16 || (a > 0.0 && a < 1e-9)) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// Result alias for the core.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn invalid(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            name: name.into(),
            message: message.into(),
        }
    }
}

/// Checks that `value` is finite and inside `[min, max]`.
pub fn check_range(name: &str, value: f64, min: f64, max: f64) -> Result<f64> {
    if !value.is_finite() {
        return Err(Error::NotFinite {
            name: name.to_string(),
            value,
        });
    }
    if value < min || value > max {
        return Err(Error::OutOfRange {
            name: name.to_string(),
            value,
            min,
            max,
        });
    }
    Ok(value)
}

/// Checks that `value` is a whole number inside `[min, max]` and returns it as an integer.
pub fn check_integer(name: &str, value: f64, min: f64, max: f64) -> Result<u64> {
    check_range(name, value, min, max)?;
    if value.fract() != 0.0 {
        return Err(Error::NotInteger {
            name: name.to_string(),
            value,
        });
    }
    Ok(value as u64)
}

/// The message a panic was raised with, when it carries one (`panic!` with a literal or a
/// formatted string).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> Option<String> {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_messages_stay_short_at_any_magnitude() {
        let e = |value: f64| Error::OutOfRange {
            name: "mu_theta".into(),
            value,
            min: 0.0,
            max: 3.0,
        };
        assert_eq!(
            e(1e308).to_string(),
            "mu_theta = 1e308 is out of range: allowed 0 <= mu_theta <= 3"
        );
        assert_eq!(e(-2.5e-12).to_string().split(' ').nth(2), Some("-2.5e-12"));
        // Ordinary values as before: the shortest form that reads back exactly.
        assert_eq!(e(3.5).to_string().split(' ').nth(2), Some("3.5"));
        assert_eq!(e(0.000001).to_string().split(' ').nth(2), Some("0.000001"));
        assert_eq!(
            e(123456789.0).to_string().split(' ').nth(2),
            Some("123456789")
        );
        let whole = Error::NotInteger {
            name: "n".into(),
            value: 1.5e20,
        };
        assert_eq!(whole.to_string(), "n must be a whole number, got 1.5e20");
    }
}
