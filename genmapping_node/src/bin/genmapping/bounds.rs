//! Value parsers for arguments that bound them where they enter: a number no run
//! could want (a rate of 1e-300, a timeout of 1e20 s) is refused by name instead of
//! overflowing a `Duration` deep inside a tool.

/// Parses a finite number in `[min, max]`.
fn ranged(s: &str, min: f64, max: f64, what: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() && (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!("`{s}`: {what} must be between {min} and {max}"))
    }
}

/// A playback rate, a multiple of real time in [0.01, 100].
pub fn rate(s: &str) -> Result<f64, String> {
    ranged(s, 0.01, 100.0, "the rate")
}

/// A timeout in seconds, in [0.001, 86400].
pub fn timeout(s: &str) -> Result<f64, String> {
    ranged(s, 0.001, 86_400.0, "the timeout (seconds)")
}

/// The largest turn of the ego off its heading, degrees in [0, 180].
pub fn yaw_jitter(s: &str) -> Result<f64, String> {
    ranged(s, 0.0, 180.0, "the turn (degrees)")
}

/// One `highway` value of a `--highways` list; an empty one would keep no road at all.
pub fn highway(s: &str) -> Result<String, String> {
    if s.trim().is_empty() {
        Err("an empty value (no road would be kept)".into())
    } else {
        Ok(s.to_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_numbers_are_refused_with_the_bounds() {
        assert_eq!(rate("2"), Ok(2.0));
        for bad in ["1e-300", "0", "-1", "inf", "NaN", "101", "x"] {
            assert!(rate(bad).is_err(), "{bad}");
        }
        assert!(timeout("1e20").unwrap_err().contains("86400"));
        assert_eq!(timeout("60"), Ok(60.0));
        assert_eq!(yaw_jitter("45"), Ok(45.0));
        assert!(yaw_jitter("200").unwrap_err().contains("between 0 and 180"));
        assert_eq!(highway("primary"), Ok("primary".to_string()));
        assert!(highway(" ").is_err());
    }
}
