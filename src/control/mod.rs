//! Formation control laws (pure): the loose formation of Section 5 and the
//! tight formation of Section 6.

pub mod loose;
