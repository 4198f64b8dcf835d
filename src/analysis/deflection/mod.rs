//! Deflection capability (MODEL.md §8, paper §2 and Fig. 2).
//!
//! The towed heliocentric orbit is integrated as its difference δ from the
//! untowed Kepler orbit through the same initial state (Encke's method):
//! δ̈ = (μs/ρ³)[(1 − q)(ρ + δ) − δ] + a_tow, q = ρ³/|ρ + δ|³ evaluated with
//! its binomial series or log1p/expm1 ([`crate::model::dynamics::tidal_accel`]), so the ~1e-6
//! relative difference is not lost in round-off.

use crate::model::constants::{G_M3_KG_S2, G0_M_S2, MU_SUN_M3_S2};
use crate::model::dynamics::tidal_accel;
use crate::model::integrate::{Gbs, GbsConfig, GbsError, GbsStats};
use crate::model::{Asteroid, KeplerOrbit, Sail};
use nalgebra::Vector3;
use serde::Serialize;
use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;

/// How strong the tow is (MODEL.md §8: the paper's figures mix readings).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TowMagnitude {
    /// Net z-pull of a uniform ring, N·G·m·z0/r0³ (the physical model).
    Zgrav,
    /// N·G·m/r0², the pull magnitude without the ring's cancellation.
    Gravmag,
    /// The transmitted SRP force N·2P(R)A cos²γ / M (varies as 1/R²).
    Srp,
    /// A fixed acceleration [m/s²] (tests and what-if studies).
    Fixed(f64),
}

/// Which way the tow acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TowDirection {
    /// Along e3 = cos γ r̂ + sin γ θ̂ (the physical model).
    Vector,
    /// Only e3's projection on the velocity direction, (e3·v̂) v̂.
    AlongProj,
    /// sin γ along v̂.
    AlongSin,
    /// The whole magnitude along v̂.
    AlongFull,
}

/// A name that is not one of the allowed values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{value}' is not allowed; expected one of: {allowed}")]
pub struct UnknownName {
    /// What was given.
    pub value: String,
    /// What is allowed, separated by " | ".
    pub allowed: &'static str,
}

impl FromStr for TowMagnitude {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "zgrav" => Ok(Self::Zgrav),
            "gravmag" => Ok(Self::Gravmag),
            "srp" => Ok(Self::Srp),
            _ => Err(UnknownName { value: s.to_string(), allowed: "zgrav | gravmag | srp" }),
        }
    }
}

impl FromStr for TowDirection {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "vector" => Ok(Self::Vector),
            "along_proj" => Ok(Self::AlongProj),
            "along_sin" => Ok(Self::AlongSin),
            "along_full" => Ok(Self::AlongFull),
            _ => Err(UnknownName { value: s.to_string(), allowed: "vector | along_proj | along_sin | along_full" }),
        }
    }
}

impl fmt::Display for TowMagnitude {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Zgrav => write!(f, "zgrav"),
            Self::Gravmag => write!(f, "gravmag"),
            Self::Srp => write!(f, "srp"),
            Self::Fixed(a) => write!(f, "fixed({a:e} m/s2)"),
        }
    }
}

impl fmt::Display for TowDirection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Vector => "vector",
            Self::AlongProj => "along_proj",
            Self::AlongSin => "along_sin",
            Self::AlongFull => "along_full",
        })
    }
}

/// The tractor formation as the asteroid feels it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tow {
    /// Number of sails N.
    pub n_sails: u32,
    /// Each sail.
    pub sail: Sail,
    /// Displaced-orbit radius ρ0 [m].
    pub rho0_m: f64,
    /// Displacement z0 [m].
    pub z0_m: f64,
    /// Magnitude reading.
    pub magnitude: TowMagnitude,
    /// Direction reading.
    pub direction: TowDirection,
}

impl Tow {
    /// Acceleration of the asteroid at heliocentric state (r, v) [m/s²].
    #[must_use]
    pub fn accel(&self, asteroid_mass_kg: f64, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        TowEval::new(self, asteroid_mass_kg).accel(r, v)
    }
}

/// [`Tow::accel`] with what does not depend on the state worked out once:
/// the magnitude (unless it varies with R) and sin γ, cos γ.
#[derive(Debug, Clone, Copy)]
struct TowEval {
    /// The magnitude when it does not depend on R [m/s²].
    mag_m_s2: Option<f64>,
    /// Number of sails N (for the SRP reading).
    n_sails: f64,
    sail: Sail,
    asteroid_mass_kg: f64,
    direction: TowDirection,
    sin_g: f64,
    cos_g: f64,
}

impl TowEval {
    fn new(tow: &Tow, asteroid_mass_kg: f64) -> Self {
        let n = f64::from(tow.n_sails);
        let r0sq = tow.rho0_m * tow.rho0_m + tow.z0_m * tow.z0_m;
        let mag_m_s2 = match tow.magnitude {
            TowMagnitude::Zgrav => Some(n * G_M3_KG_S2 * tow.sail.mass_kg * tow.z0_m / (r0sq * r0sq.sqrt())),
            TowMagnitude::Gravmag => Some(n * G_M3_KG_S2 * tow.sail.mass_kg / r0sq),
            TowMagnitude::Srp => None,
            TowMagnitude::Fixed(a) => Some(a),
        };
        let (sin_g, cos_g) = tow.sail.gamma_rad.sin_cos();
        Self { mag_m_s2, n_sails: n, sail: tow.sail, asteroid_mass_kg, direction: tow.direction, sin_g, cos_g }
    }

    fn accel(&self, r: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        let mag = match self.mag_m_s2 {
            Some(m) => m,
            None => self.n_sails * self.sail.srp_force_n(r.norm()) / self.asteroid_mass_kg,
        };
        let rhat = r.normalize();
        let vhat = v.normalize();
        let (sg, cg) = (self.sin_g, self.cos_g);
        match self.direction {
            TowDirection::Vector => {
                let that = r.cross(v).normalize().cross(&rhat);
                mag * (cg * rhat + sg * that)
            }
            TowDirection::AlongProj => {
                let that = r.cross(v).normalize().cross(&rhat);
                mag * (cg * rhat + sg * that).dot(&vhat) * vhat
            }
            TowDirection::AlongSin => mag * sg * vhat,
            TowDirection::AlongFull => mag * vhat,
        }
    }
}

/// One deflection study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeflectParams {
    /// The asteroid.
    pub asteroid: Asteroid,
    /// The tractor.
    pub tow: Tow,
    /// Mean anomaly of the asteroid at the start of the tow [rad].
    pub m0_rad: f64,
    /// Towing time [s].
    pub tow_s: f64,
    /// Coasting time after the tow [s].
    pub coast_s: f64,
    /// Specific impulse for the station-keeping propellant [s].
    pub isp_s: Option<f64>,
    /// Spacing of the output samples [s].
    pub output_step_s: f64,
}

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DeflectSample {
    /// Time since the start of the tow [s].
    pub t_s: f64,
    /// |Δr| [m].
    pub dr_m: f64,
    /// Δr along the reference orbit's radial direction r̂ [m].
    pub radial_m: f64,
    /// Δr along the reference orbit's velocity direction v̂: the
    /// along-track deflection, as deflection studies project it [m].
    pub along_m: f64,
    /// Δr along the reference orbit's transverse direction ĥ × r̂ (RTN);
    /// it differs from `along_m` by the flight-path angle, zero at
    /// perihelion and aphelion [m].
    pub transverse_m: f64,
    /// Δr along the reference orbit's normal ĥ [m].
    pub normal_m: f64,
    /// |Δv| [m/s].
    pub dv_m_s: f64,
    /// ∫ a·v̂ dt so far [m/s].
    pub int_at_m_s: f64,
    /// Along-track acceleration a·v̂ now [m/s²].
    pub at_m_s2: f64,
    /// |a_tow| now [m/s²].
    pub a_tow_m_s2: f64,
}

/// The figures of one deflection study.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DeflectSummary {
    /// Mean anomaly at the start [deg].
    pub m0_deg: f64,
    /// |Δr| at the end of the tow [m].
    pub deflection_tow_end_m: f64,
    /// |Δr| at the end of the coast [m].
    pub deflection_end_m: f64,
    /// Along-track Δr (along v̂) at the end of the tow (negative: behind) [m].
    pub along_tow_end_m: f64,
    /// Along-track Δr (along v̂) at the end [m].
    pub along_end_m: f64,
    /// Transverse Δr (along ĥ × r̂) at the end of the tow [m].
    pub transverse_tow_end_m: f64,
    /// Transverse Δr (along ĥ × r̂) at the end [m].
    pub transverse_end_m: f64,
    /// ∫ a·v̂ dt over the tow [m/s].
    pub int_at_tow_end_m_s: f64,
    /// 3∫ a·v̂ dt: the along-track drift rate of the linearised
    /// circular-orbit solution, the reading under which 2.453 mm/s matches.
    pub three_int_at_tow_end_m_s: f64,
    /// |Δv| at the end of the tow [m/s].
    pub dv_tow_end_m_s: f64,
    /// |Δv| at the end [m/s].
    pub dv_end_m_s: f64,
    /// Station-keeping impulse per sail m∫|f_c0 − a_s(t)| dt over the tow [N s].
    pub impulse_per_sail_n_s: f64,
    /// Station-keeping propellant per sail, impulse/(Isp g0) [kg].
    pub propellant_per_sail_kg: Option<f64>,
}

/// Samples, summary and integrator counters.
#[derive(Debug, Clone, PartialEq)]
pub struct DeflectResult {
    /// Samples from t = 0 to the end of the coast, including the tow end.
    pub samples: Vec<DeflectSample>,
    /// Figures.
    pub summary: DeflectSummary,
    /// Integrator counters.
    pub stats: GbsStats,
}

/// The untowed reference orbit of [`deflect`] at one instant.
#[derive(Debug, Clone, Copy)]
struct RefPoint {
    /// The instant [s] (NaN: an empty slot).
    t_s: f64,
    /// Heliocentric position on the Kepler orbit [m].
    r_m: Vector3<f64>,
    /// Heliocentric velocity on the Kepler orbit [m/s].
    v_m_s: Vector3<f64>,
}

/// Kepler solves of the reference orbit, the last [`RefOrbit::SLOTS`]
/// kept. The GBS substeps of one step fall on the same instants again and
/// again (t + h/2 for n = 2, 4, 8; t + h/4 for n = 4, 8; the step end for
/// every n), and a step's end is the next step's start and an output time:
/// about half of the solves are repeats. A memo of a pure function of t,
/// matched on the bits of t, so the figures are those of solving afresh.
#[derive(Debug, Clone)]
struct RefOrbit {
    orbit: KeplerOrbit,
    slots: [RefPoint; Self::SLOTS],
    next: usize,
}

impl RefOrbit {
    /// More than the distinct instants of one step that converges by n = 8.
    const SLOTS: usize = 16;

    fn new(orbit: KeplerOrbit) -> Self {
        let empty = RefPoint { t_s: f64::NAN, r_m: Vector3::zeros(), v_m_s: Vector3::zeros() };
        Self { orbit, slots: [empty; Self::SLOTS], next: 0 }
    }

    fn at(&mut self, t_s: f64) -> RefPoint {
        // NaN is never a hit (empty slots hold NaN).
        if let Some(hit) = self.slots.iter().find(|s| s.t_s.to_bits() == t_s.to_bits() && !t_s.is_nan()) {
            return *hit;
        }
        let (r_m, v_m_s) = self.orbit.state_at(t_s);
        let point = RefPoint { t_s, r_m, v_m_s };
        self.slots[self.next] = point;
        self.next = (self.next + 1) % Self::SLOTS;
        point
    }
}

/// ∫₀ᵀ |f_c0 − a_s(R(t))| dt in closed form (MODEL.md §8), with
/// a_s = β μs cos²γ / R² (eq 18) [m/s²].
///
/// Between the instants where a_s = f_c0, i.e. R = R* = √(β μs cos²γ / f_c0),
/// the sign is fixed, and ∫ dt/R² = Δf/h there because R² ḟ = h = √(μs p)
/// (eq 3), so each piece gives |f_c0 Δt − β μs cos²γ Δf/h|. R = R* where
/// cos E = (a − R*)/(a e); Kepler's equation gives the times. The integrand
/// has a kink at each of those instants, which an extrapolation integrator
/// steps over only to ~1e-8.
fn station_keeping_integral(orbit: &KeplerOrbit, fc0_m_s2: f64, srp_k_m3_s2: f64, tow_s: f64) -> f64 {
    if tow_s.is_nan() || tow_s <= 0.0 {
        return 0.0;
    }
    let el = orbit.elements;
    let (a, e, n) = (el.a_m, el.e, orbit.n_rad_s);
    let mut cuts = vec![0.0, tow_s];
    if e > 0.0 && fc0_m_s2 > 0.0 {
        let r_star = (srp_k_m3_s2 / fc0_m_s2).sqrt();
        let cos_e = (a - r_star) / (a * e);
        if cos_e.abs() < 1.0 {
            let e_star = cos_e.acos();
            let m_end = orbit.mean_anomaly(tow_s);
            let k0 = (orbit.m0_rad / TAU).floor() as i64 - 1;
            let k1 = (m_end / TAU).floor() as i64 + 1;
            for k in k0..=k1 {
                for ea in [e_star, TAU - e_star] {
                    let ea = ea + TAU * k as f64;
                    let t = (ea - e * ea.sin() - orbit.m0_rad) / n;
                    if t > 0.0 && t < tow_s {
                        cuts.push(t);
                    }
                }
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    let h = (orbit.mu_m3_s2 * orbit.p_m()).sqrt();
    cuts.windows(2)
        .map(|w| {
            let df = orbit.true_anomaly(w[1]) - orbit.true_anomaly(w[0]);
            (fc0_m_s2 * (w[1] - w[0]) - srp_k_m3_s2 * df / h).abs()
        })
        .sum()
}

/// State: δr (0..3), δv (3..6), ∫a·v̂ dt (6). The station-keeping
/// integral ∫|f_c0 − a_s| dt depends on t alone and has a closed form
/// ([`station_keeping_integral`]).
const NS: usize = 7;

fn gbs_config(h_max_s: f64) -> GbsConfig<NS> {
    GbsConfig { rtol: 1e-12, atol: [1e-7, 1e-7, 1e-7, 1e-14, 1e-14, 1e-14, 1e-15], h_max_s, h_min_s: 1e-3 }
}

/// Run one deflection study.
///
/// # Errors
/// When the integrator fails (non-finite parameters).
pub fn deflect(p: &DeflectParams) -> Result<DeflectResult, GbsError> {
    let orbit = KeplerOrbit::new(p.asteroid.elements, MU_SUN_M3_S2, p.m0_rad);
    let mass = p.asteroid.mass_kg;
    let fc0 = {
        let r0 = p.tow.rho0_m.hypot(p.tow.z0_m);
        p.asteroid.mu_m3_s2() * p.tow.z0_m / r0.powi(3)
    };
    let sail = p.tow.sail;
    let tow = TowEval::new(&p.tow, mass);
    let mut reference = RefOrbit::new(orbit);
    let rhs = |reference: &mut RefOrbit, towing: bool, t: f64, x: &[f64; NS]| -> [f64; NS] {
        let RefPoint { r_m: rk, v_m_s: vk, .. } = reference.at(t);
        let dr = Vector3::new(x[0], x[1], x[2]);
        let dv = Vector3::new(x[3], x[4], x[5]);
        let mut acc = tidal_accel(MU_SUN_M3_S2, &rk, &dr);
        let mut at = 0.0;
        if towing {
            let (r, v) = (rk + dr, vk + dv);
            let a = tow.accel(&r, &v);
            acc += a;
            at = a.dot(&v.normalize());
        }
        [dv.x, dv.y, dv.z, acc.x, acc.y, acc.z, at]
    };
    let sample = |reference: &mut RefOrbit, t: f64, x: &[f64; NS], towing: bool| -> DeflectSample {
        let RefPoint { r_m: rk, v_m_s: vk, .. } = reference.at(t);
        let rhat = rk.normalize();
        let hhat = rk.cross(&vk).normalize();
        let that = hhat.cross(&rhat);
        let dr = Vector3::new(x[0], x[1], x[2]);
        let dv = Vector3::new(x[3], x[4], x[5]);
        let (r, v) = (rk + dr, vk + dv);
        let a = if towing { tow.accel(&r, &v) } else { Vector3::zeros() };
        DeflectSample {
            t_s: t,
            dr_m: dr.norm(),
            radial_m: dr.dot(&rhat),
            along_m: dr.dot(&vk.normalize()),
            transverse_m: dr.dot(&that),
            normal_m: dr.dot(&hhat),
            dv_m_s: dv.norm(),
            int_at_m_s: x[6],
            at_m_s2: a.dot(&v.normalize()),
            a_tow_m_s2: a.norm(),
        }
    };
    let step = p.output_step_s;
    let mut gbs = Gbs::new(gbs_config(30.0 * 86_400.0), 3600.0);
    let mut x = [0.0; NS];
    let mut samples = Vec::with_capacity(((p.tow_s + p.coast_s) / step) as usize + 3);
    samples.push(sample(&mut reference, 0.0, &x, p.tow_s > 0.0));
    let mut t = 0.0;
    let mut tow_end = sample(&mut reference, 0.0, &x, false);
    let mut int_at = 0.0;
    for (towing, t_end) in [(true, p.tow_s), (false, p.tow_s + p.coast_s)] {
        while t < t_end {
            let t_next = (t + step).min(t_end);
            gbs.integrate(|tt, xx| rhs(&mut reference, towing, tt, xx), t, &mut x, t_next)?;
            t = t_next;
            samples.push(sample(&mut reference, t, &x, towing));
        }
        if towing {
            tow_end = *samples.last().unwrap_or(&tow_end);
            int_at = x[6];
        }
    }
    let end = samples.last().copied().unwrap_or(tow_end);
    let srp_k = {
        let c = sail.gamma_rad.cos();
        // β μs cos²γ in the order of `Sail::srp_accel_m_s2`.
        sail.beta() * MU_SUN_M3_S2 * c * c
    };
    let impulse = sail.mass_kg * station_keeping_integral(&orbit, fc0, srp_k, p.tow_s);
    let summary = DeflectSummary {
        m0_deg: p.m0_rad.to_degrees(),
        deflection_tow_end_m: tow_end.dr_m,
        deflection_end_m: end.dr_m,
        along_tow_end_m: tow_end.along_m,
        along_end_m: end.along_m,
        transverse_tow_end_m: tow_end.transverse_m,
        transverse_end_m: end.transverse_m,
        int_at_tow_end_m_s: int_at,
        three_int_at_tow_end_m_s: 3.0 * int_at,
        dv_tow_end_m_s: tow_end.dv_m_s,
        dv_end_m_s: end.dv_m_s,
        impulse_per_sail_n_s: impulse,
        propellant_per_sail_kg: p.isp_s.map(|isp| impulse / (isp * G0_M_S2)),
    };
    Ok(DeflectResult { samples, summary, stats: gbs.stats })
}

/// The same study for initial mean anomalies 0, K, 2K, … < 360° on `jobs`
/// threads; results in the order of m0.
///
/// # Errors
/// The first integrator failure.
pub fn sweep_m0(p: &DeflectParams, step_deg: f64, jobs: usize) -> Result<Vec<DeflectSummary>, GbsError> {
    let n = (360.0 / step_deg).ceil() as usize;
    let m0s: Vec<f64> = (0..n).map(|k| k as f64 * step_deg).filter(|m| *m < 360.0).collect();
    let jobs = jobs.clamp(1, m0s.len().max(1));
    let chunk = m0s.len().div_ceil(jobs);
    let results: Vec<Result<Vec<DeflectSummary>, GbsError>> = std::thread::scope(|s| {
        let handles: Vec<_> = m0s
            .chunks(chunk)
            .map(|c| {
                s.spawn(move || {
                    c.iter()
                        .map(|m| {
                            // Only the summary is kept: sample coarsely.
                            let q = DeflectParams { m0_rad: m.to_radians(), output_step_s: 10.0 * 86_400.0, ..*p };
                            deflect(&q).map(|r| r.summary)
                        })
                        .collect()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().expect("sweep thread panicked")).collect()
    });
    let mut out = Vec::with_capacity(m0s.len());
    for r in results {
        out.extend(r?);
    }
    Ok(out)
}

/// Direct integration of the towed orbit in heliocentric coordinates
/// (two-body + tow), returned as its difference from the Kepler orbit at
/// the given times. Loses ~1e-16·|r| per step to round-off: only for
/// checking [`deflect`] where the tow is large.
///
/// # Errors
/// When the integrator fails.
pub fn direct_difference(p: &DeflectParams, times_s: &[f64]) -> Result<Vec<Vector3<f64>>, GbsError> {
    let orbit = KeplerOrbit::new(p.asteroid.elements, MU_SUN_M3_S2, p.m0_rad);
    let (r0, v0) = orbit.state_at(0.0);
    let mut x = [r0.x, r0.y, r0.z, v0.x, v0.y, v0.z];
    let cfg = GbsConfig {
        rtol: 1e-14,
        atol: [1e-6, 1e-6, 1e-6, 1e-12, 1e-12, 1e-12],
        h_max_s: 5.0 * 86_400.0,
        h_min_s: 1e-3,
    };
    let mut g = Gbs::new(cfg, 3600.0);
    let mass = p.asteroid.mass_kg;
    let mut t = 0.0;
    let mut out = Vec::with_capacity(times_s.len());
    for &tn in times_s {
        let towing = |tt: f64| tt < p.tow_s;
        // Split at the tow end so the switch falls on a step boundary.
        for (a, b) in [(t, tn.min(p.tow_s).max(t)), (tn.min(p.tow_s).max(t), tn)] {
            if b > a {
                let on = towing(a);
                g.integrate(
                    |_, s: &[f64; 6]| {
                        let r = Vector3::new(s[0], s[1], s[2]);
                        let v = Vector3::new(s[3], s[4], s[5]);
                        let mut acc = -MU_SUN_M3_S2 / r.norm().powi(3) * r;
                        if on {
                            acc += p.tow.accel(mass, &r, &v);
                        }
                        [v.x, v.y, v.z, acc.x, acc.y, acc.z]
                    },
                    a,
                    &mut x,
                    b,
                )?;
            }
        }
        t = tn;
        let (rk, _) = orbit.state_at(tn);
        out.push(Vector3::new(x[0], x[1], x[2]) - rk);
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
