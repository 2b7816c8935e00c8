//! Range checks for `validate()`: each error names the key and the range it must be in.
//!
//! The ranges are where the programs work, not where the types end: a count past
//! [`MAX_COUNT`] would reserve memory or a semaphore the process cannot hold, and a duration
//! outside [`MIN_SECONDS`]..=[`MAX_SECONDS`] would make a timer that never fires or fires
//! without pause.

use crate::{Error, Result};

/// The shortest duration a timer of the programs may be set to (1 ms).
pub const MIN_SECONDS: f64 = 1e-3;
/// The longest (a year): longer means "never", which a key says with 0 where it may.
pub const MAX_SECONDS: f64 = 365.0 * 86_400.0;
/// The largest count of anything the programs allocate per item (sessions, tracks, rows).
pub const MAX_COUNT: u64 = 1 << 24;

/// `v` in `min..=max`.
pub fn count(key: &str, v: u64, min: u64, max: u64) -> Result<()> {
    if (min..=max).contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{v} must be in {min}..={max}")))
    }
}

/// A finite number of seconds in `MIN_SECONDS..=MAX_SECONDS`.
pub fn seconds(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && (MIN_SECONDS..=MAX_SECONDS).contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(
            key,
            format!("{v} must be a number of seconds in {MIN_SECONDS}..={MAX_SECONDS}"),
        ))
    }
}

/// 0 (off) or a number of seconds as [`seconds`] takes.
pub fn seconds_or_off(key: &str, v: f64) -> Result<()> {
    if v == 0.0 {
        return Ok(());
    }
    seconds(key, v).map_err(|_| {
        Error::invalid(
            key,
            format!("{v} must be 0 (off) or a number of seconds in {MIN_SECONDS}..={MAX_SECONDS}"),
        )
    })
}

/// A finite number in `min..=max`.
pub fn number(key: &str, v: f64, min: f64, max: f64) -> Result<()> {
    if v.is_finite() && (min..=max).contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(key, format!("{v} must be in {min}..={max}")))
    }
}

/// One of `allowed`.
pub fn one_of(key: &str, v: &str, allowed: &[&str]) -> Result<()> {
    if allowed.contains(&v) {
        Ok(())
    } else {
        Err(Error::invalid(
            key,
            format!("`{v}` must be one of {}", allowed.join(", ")),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_what_a_timer_or_an_allocation_cannot_take() {
        assert!(seconds("a", 1.0).is_ok());
        for v in [0.0, -1.0, 1e-12, f64::NAN, f64::INFINITY, 1e300] {
            let e = seconds("a.b", v).unwrap_err().to_string();
            assert!(e.contains("a.b"), "{e}");
        }
        assert!(seconds_or_off("w", 0.0).is_ok());
        assert!(seconds_or_off("w", -0.5).is_err());
        assert!(count("n", 0, 1, MAX_COUNT).is_err());
        assert!(count("n", u64::MAX, 1, MAX_COUNT).is_err());
        assert!(count("n", 5, 1, MAX_COUNT).is_ok());
    }
}
