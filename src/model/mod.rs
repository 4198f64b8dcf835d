//! The physical model (pure): constants, the asteroid's Kepler orbit, the
//! rotating frames, the sails' dynamics and the integrators.

pub mod body;
pub mod constants;
pub mod dynamics;
pub mod frames;
pub mod integrate;
pub mod kepler;

pub use body::{Asteroid, Elements, Sail};
pub use dynamics::{Dynamics, Env, ModelKind, SailState};
pub use frames::{FrameAt, Geometry};
pub use integrate::{Gbs, GbsConfig, Rk4};
pub use kepler::KeplerOrbit;
