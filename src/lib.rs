//! sailtow: a hardware-in-the-loop style rehearsal rig for a formation of
//! solar-sail gravity tractors (Gong, Li & BaoYin, Celest Mech Dyn Astr
//! 105:159–177, 2009).
//!
//! The pure core — [`model`], [`design`], [`analysis`] — does no IO, reads no
//! clock and knows no IPC. The command line lives in [`cli`].

// Index loops read like the equations in the numerical kernels.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod cli;
pub mod clock;
pub mod control;
pub mod design;
pub mod inject;
pub mod measure;
pub mod metrics;
pub mod model;
pub mod msg;
pub mod node;
pub mod orchestrate;
pub mod plot;
pub mod procfs;
pub mod rng;
pub mod rt;
pub mod runfolder;
pub mod scenario;
pub mod sim;
pub mod tick;
