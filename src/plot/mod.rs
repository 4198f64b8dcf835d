//! SVG line plots, written as strings (the caller writes the file).

pub mod svg;
pub use svg::{LinePlot, Series};
