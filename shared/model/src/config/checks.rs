//! The range checks every section uses; each error names the key and the value.

use crate::error::InputError;

/// `v` is a finite number.
pub(super) fn finite(key: &str, v: f64) -> Result<(), InputError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must be a finite number"))
    }
}

/// `v` is finite and above zero.
pub(super) fn positive(key: &str, v: f64) -> Result<(), InputError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must be positive"))
    }
}

/// `v` is finite and not below zero.
pub(super) fn non_negative(key: &str, v: f64) -> Result<(), InputError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must not be negative"))
    }
}

/// A pair of factors [lower, upper] with 0 < lower ≤ 1 ≤ upper.
pub(super) fn bounds_around_one(key: &str, b: [f64; 2]) -> Result<(), InputError> {
    positive(&format!("{key}[0]"), b[0])?;
    positive(&format!("{key}[1]"), b[1])?;
    if b[0] <= 1.0 && 1.0 <= b[1] {
        Ok(())
    } else {
        Err(InputError::invalid(
            key,
            format!("[{}, {}]", b[0], b[1]),
            "must be [lower, upper] with lower <= 1 <= upper",
        ))
    }
}

/// `v` is finite, above zero and at most `max` (a bound a lab would recognise, named in the message).
pub(super) fn positive_at_most(key: &str, v: f64, max: f64) -> Result<(), InputError> {
    positive(key, v)?;
    at_most(key, v, max)
}

/// `v` is at most `max`.
pub(super) fn at_most(key: &str, v: f64, max: f64) -> Result<(), InputError> {
    if v <= max {
        Ok(())
    } else {
        Err(InputError::invalid(
            key,
            v,
            format!("must be at most {max}"),
        ))
    }
}
