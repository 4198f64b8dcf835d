//! Analyses on top of the model (pure): the asteroid deflection of
//! Section 2 and the paper replication report.

pub mod deflection;
pub mod paper;
pub mod tow;
