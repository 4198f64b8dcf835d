//! Value parsers: every bad value names the flag (clap adds it), the value
//! and the allowed range, and exits with status 2.

use crate::scenario::schema::{Bound, KeyKind};

fn number(s: &str) -> Result<f64, String> {
    s.trim().parse::<f64>().map_err(|_| format!("'{s}' is not a number"))
}

/// A finite number within `lo` .. `hi`; the message says the range as the
/// scenario keys do ("a finite number in (0, 3600]").
fn ranged(s: &str, lo: Bound, hi: Bound) -> Result<f64, String> {
    let v = number(s)?;
    let kind = KeyKind::Float { lo, hi };
    if kind.admits(v) { Ok(v) } else { Err(format!("must be {}, got {s}", kind.allowed())) }
}

/// A tick rate in [1, 100000] Hz (the range of `loop.rate_hz`).
pub fn rate_hz(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Incl(1.0), Bound::Incl(100_000.0))
}

/// A wall time of a measurement in (0, 3600] s.
pub fn measure_s(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Excl(0.0), Bound::Incl(3600.0))
}

/// A deadline fraction in (0, 1] (the range of `loop.deadline_fraction`).
pub fn deadline_fraction(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Excl(0.0), Bound::Incl(1.0))
}

/// A report period in (0, 86400] s.
pub fn period_s(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Excl(0.0), Bound::Incl(86_400.0))
}

/// A time in Julian years in [0, 100].
pub fn years(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Incl(0.0), Bound::Incl(100.0))
}

/// An output spacing in (0, 36525] days (at most 100 years).
pub fn step_days(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Excl(0.0), Bound::Incl(36_525.0))
}

/// A mean anomaly in [−360°, 360°].
pub fn anomaly_deg(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Incl(-360.0), Bound::Incl(360.0))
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

/// A sweep step in [0.1°, 360°]: at most 3600 runs.
pub fn sweep_step_deg(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && (0.1..=360.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a step in [0.1, 360] degrees (at most 3600 runs), got {s}"))
    }
}

/// The paper report's sweep step in [1°, 360°]: at most 360 anomalies,
/// each a set of deflection runs (about 5 s in a release build at 1°).
pub fn paper_sweep_step_deg(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if v.is_finite() && (1.0..=360.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a step in [1, 360] degrees (at most 360 anomalies), got {s}"))
    }
}

/// A number of sails, 1 ..= 1000.
pub fn sails(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if (1..=1000).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of sails from 1 to 1000, got {s}")),
    }
}

/// A Monte Carlo case's wall-time limit in (0, 2592000] s (30 days, the
/// longest realtime run).
pub fn case_timeout_s(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Excl(0.0), Bound::Incl(2_592_000.0))
}

/// Retries of a Monte Carlo case, 0 ..= 100.
pub fn retries(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if n <= 100 => Ok(n),
        _ => Err(format!("must be a whole number of retries from 0 to 100, got {s}")),
    }
}

/// A number of worker threads, 1 ..= 256.
pub fn jobs(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=256).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of threads from 1 to 256, got {s}")),
    }
}

/// A duration: `90s`, `10m`, `1h`, `1h30m`, `0.5s`, `250ms`, or plain
/// seconds (`90`); returns seconds.
///
/// # Errors
/// A message naming the value and the forms allowed.
pub fn duration_s(s: &str) -> Result<f64, String> {
    let bad = || format!("must be a duration such as 90s, 10m, 1h, 1h30m, 0.5s or plain seconds (90), got '{s}'");
    let t = s.trim();
    if let Ok(v) = t.parse::<f64>() {
        return if v.is_finite() && v > 0.0 { Ok(v) } else { Err(bad()) };
    }
    let mut total = 0.0;
    let mut rest = t;
    if rest.is_empty() {
        return Err(bad());
    }
    while !rest.is_empty() {
        let num_len = rest.find(|c: char| !(c.is_ascii_digit() || c == '.')).ok_or_else(bad)?;
        let unit_len = rest[num_len..].find(|c: char| !c.is_ascii_alphabetic()).unwrap_or(rest.len() - num_len);
        let (num, unit) = (&rest[..num_len], &rest[num_len..num_len + unit_len]);
        let v: f64 = num.parse().map_err(|_| bad())?;
        total += v * match unit {
            "h" => 3600.0,
            "m" => 60.0,
            "s" => 1.0,
            "ms" => 1e-3,
            _ => return Err(bad()),
        };
        rest = &rest[num_len + unit_len..];
    }
    if total.is_finite() && total > 0.0 { Ok(total) } else { Err(bad()) }
}

/// A report period: a [`duration_s`] of at least 0.1 s.
///
/// # Errors
/// A message naming the value and what is allowed.
pub fn report_every_s(s: &str) -> Result<f64, String> {
    let v = duration_s(s)?;
    if (0.1..=86_400.0).contains(&v) { Ok(v) } else { Err(format!("must be from 0.1 s (100ms) to 24h, got '{s}'")) }
}

/// A fraction in [0, 1].
///
/// # Errors
/// A message naming the value and the range.
pub fn fraction(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (0.0..=1.0).contains(&v) { Ok(v) } else { Err(format!("must be a fraction from 0 to 1 (0.01 = 1 %), got {s}")) }
}

/// `--max-regression PCT`: a percentage in [0, 1000].
///
/// # Errors
/// What is allowed, naming the value.
pub fn regression_pct(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (0.0..=1000.0).contains(&v) { Ok(v) } else { Err(format!("must be a percentage from 0 to 1000, got {s}")) }
}

/// `--live ADDR`: an IP address and a port.
pub fn live_addr(s: &str) -> Result<std::net::SocketAddr, String> {
    crate::live::parse_addr(s)
}

/// `--listen` / `--connect` of the cross-host link: `tcp/ADDR:PORT`, an
/// IP address (v6 in brackets) and a port other than 0. A host name is
/// refused, so the link listens on exactly the address given.
pub fn link_endpoint(s: &str) -> Result<String, String> {
    let Some(addr) = s.strip_prefix("tcp/") else {
        return Err(format!("'{s}': an endpoint is tcp/ADDR:PORT, e.g. tcp/192.168.1.10:7447 (only TCP is built in)"));
    };
    let sa: std::net::SocketAddr = addr.parse().map_err(|_| {
        format!("'{s}': after tcp/ comes an IP address and a port, e.g. tcp/192.168.1.10:7447 or tcp/[fe80::1]:7447")
    })?;
    if sa.port() == 0 {
        return Err(format!("'{s}': port 0 is not allowed: the other host must know the port"));
    }
    Ok(format!("tcp/{sa}"))
}

/// `--live-wait-s`: in [0, 600] s.
pub fn live_wait_s(s: &str) -> Result<f64, String> {
    ranged(s, Bound::Incl(0.0), Bound::Incl(600.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_endpoints_are_tcp_ip_and_port_only() {
        assert_eq!(link_endpoint("tcp/169.254.77.1:7447").unwrap(), "tcp/169.254.77.1:7447");
        assert_eq!(link_endpoint("tcp/[fe80::1]:7447").unwrap(), "tcp/[fe80::1]:7447");
        assert!(link_endpoint("udp/1.2.3.4:1").unwrap_err().contains("only TCP"));
        assert!(link_endpoint("tcp/localhost:7447").unwrap_err().contains("IP address"));
        assert!(link_endpoint("tcp/1.2.3.4:0").unwrap_err().contains("port 0"));
        assert!(link_endpoint("tcp/1.2.3.4").unwrap_err().contains("IP address and a port"));
    }

    #[test]
    fn durations_in_seconds_minutes_hours_and_plain_seconds() {
        for (text, want) in [
            ("90s", 90.0),
            ("10m", 600.0),
            ("1h", 3600.0),
            ("1h30m", 5400.0),
            ("1h0m30s", 3630.0),
            ("0.5s", 0.5),
            ("250ms", 0.25),
            ("90", 90.0),
            ("2.5", 2.5),
            (" 2m ", 120.0),
        ] {
            assert_eq!(duration_s(text), Ok(want), "{text}");
        }
        for bad in ["", "xyz", "0", "0s", "-5", "1d", "h", "1 h", "1h30", "inf", "NaN", "1..5s", "s1"] {
            let e = duration_s(bad).unwrap_err();
            assert!(e.contains("90s, 10m, 1h, 1h30m") && e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
        assert!(report_every_s("0.05s").unwrap_err().contains("from 0.1 s"));
        assert!(report_every_s("25h").is_err());
        assert_eq!(report_every_s("0.5s"), Ok(0.5));
        assert_eq!(fraction("1"), Ok(1.0));
        assert!(fraction("1.5").is_err() && fraction("-0.1").is_err());
    }

    /// Every bounded parser: its ends in, just outside out, NaN, ±inf and
    /// garbage out, and the message names the range and the value.
    #[test]
    fn bounded_parsers_take_their_range_and_name_it() {
        type P = fn(&str) -> Result<f64, String>;
        let cases: [(P, &str, &str, &[&str], &str); 9] = [
            (rate_hz, "1", "100000", &["0.99", "100001", "0"], "[1, 100000]"),
            (measure_s, "1e-9", "3600", &["0", "3600.5", "-1"], "(0, 3600]"),
            (deadline_fraction, "1e-9", "1", &["0", "1.01"], "(0, 1]"),
            (years, "0", "100", &["-1e-9", "100.1"], "[0, 100]"),
            (step_days, "1e-9", "36525", &["0", "36526"], "(0, 36525]"),
            (anomaly_deg, "-360", "360", &["-361", "360.1"], "[-360, 360]"),
            (period_s, "1e-9", "86400", &["0", "86401"], "(0, 86400]"),
            (sweep_step_deg, "0.1", "360", &["0.09", "361"], "[0.1, 360]"),
            (paper_sweep_step_deg, "1", "360", &["0.5", "361"], "[1, 360]"),
        ];
        for (parse, lo, hi, outside, range) in cases {
            assert!(parse(lo).is_ok() && parse(hi).is_ok(), "{range}: {lo} and {hi} are in");
            for bad in outside.iter().chain(&["nan", "inf", "-inf", "1e300", "", "x"]) {
                let e = parse(bad).expect_err(bad);
                assert!(e.contains(bad), "{range}: {bad}: {e}");
                if bad.parse::<f64>().is_ok() {
                    assert!(e.contains(range), "{range}: {bad}: {e}");
                }
            }
        }
    }
}
