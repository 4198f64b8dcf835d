//! Physical constants and the default mission of MODEL.md §1.

/// Gravitational constant G [m³ kg⁻¹ s⁻²].
pub const G_M3_KG_S2: f64 = 6.674e-11;
/// Gravitational parameter of the Sun μs [m³/s²].
pub const MU_SUN_M3_S2: f64 = 1.327_124_400_18e20;
/// Astronomical unit [m].
pub const AU_M: f64 = 1.495_978_707e11;
/// Solar radiation pressure at 1 AU (absorbed-photon value) P0 [N/m²].
pub const P0_N_M2: f64 = 4.56e-6;
/// Standard gravity for specific impulse g0 [m/s²].
pub const G0_M_S2: f64 = 9.80665;
/// One day [s].
pub const DAY_S: f64 = 86_400.0;
/// One Julian year, 365.25 days [s]: tow and coast durations.
pub const YEAR_S: f64 = 365.25 * DAY_S;
/// Earth's mean motion ωE [rad/s] (one revolution per Julian year).
pub const OMEGA_EARTH_RAD_S: f64 = 2.0 * std::f64::consts::PI / YEAR_S;

/// Apophis (2004 MN4) elements used by the paper (§1): a = 0.92239 AU.
pub const APOPHIS_A_AU: f64 = 0.92239;
/// Apophis eccentricity.
pub const APOPHIS_E: f64 = 0.19104;
/// Apophis inclination [deg].
pub const APOPHIS_I_DEG: f64 = 3.3312;
/// Apophis argument of perihelion ω [deg].
pub const APOPHIS_ARGP_DEG: f64 = 126.365;
/// Apophis longitude of the ascending node Ω [deg].
pub const APOPHIS_RAAN_DEG: f64 = 204.462;
/// Apophis mass [kg].
pub const APOPHIS_MASS_KG: f64 = 4.7e10;

/// Default sail: 100 m × 100 m.
pub const SAIL_SIDE_M: f64 = 100.0;
/// Default sail mass [kg].
pub const SAIL_MASS_KG: f64 = 2500.0;
/// Default Sun angle γ [deg].
pub const SAIL_GAMMA_DEG: f64 = 35.0;
