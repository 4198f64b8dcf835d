//! The cross-host link's pure parts (the bridge process, `sailtow-bridge`,
//! does the IO): the frames the two bridges exchange ([`frame`]) and the
//! clock offset estimated from those exchanges ([`clock_sync`]).

pub mod clock_sync;
pub mod frame;
