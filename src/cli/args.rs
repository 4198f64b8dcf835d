//! Value parsers: every bad value names the flag (clap adds it), the value
//! and the allowed range, and exits with status 2.

fn number(s: &str) -> Result<f64, String> {
    s.trim().parse::<f64>().map_err(|_| format!("'{s}' is not a number"))
}

/// A finite number > 0.
pub fn positive(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(format!("must be a finite number > 0, got {s}")) }
}

/// A finite number ≥ 0.
pub fn non_negative(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && v >= 0.0 { Ok(v) } else { Err(format!("must be a finite number ≥ 0, got {s}")) }
}

/// Any finite number.
pub fn finite(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() { Ok(v) } else { Err(format!("must be a finite number, got {s}")) }
}

/// An eccentricity of a closed orbit, 0 ≤ e < 1.
pub fn eccentricity(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be an eccentricity in [0, 1) (a closed orbit), got {s}"))
    }
}

/// A Sun angle in [0°, 90°).
pub fn sun_angle_deg(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && (0.0..90.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a Sun angle in [0, 90) degrees, got {s}"))
    }
}

/// A sweep step in (0°, 360°].
pub fn sweep_step_deg(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && v > 0.0 && v <= 360.0 {
        Ok(v)
    } else {
        Err(format!("must be a step in (0, 360] degrees, got {s}"))
    }
}

/// A number of sails, 1 ..= 1000.
pub fn sails(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if (1..=1000).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of sails from 1 to 1000, got {s}")),
    }
}

/// A number of worker threads, 1 ..= 256.
pub fn jobs(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=256).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of threads from 1 to 256, got {s}")),
    }
}
