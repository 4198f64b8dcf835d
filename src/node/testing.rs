//! Peers that break the protocol on purpose, for the tests of the plant's
//! message checks: [`SailPort`] decorators around a real port, so a test
//! runs the real sail loop over real iceoryx2 and only the messages on the
//! wire are wrong. No command and no option of sailtow reaches them.

use super::LoopError;
use super::transport::{SailPort, SailSend};
use crate::msg::{PlantState, SailControl};

/// Bad messages a test sail sends before each good one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Misbehave {
    /// A control with NaN.
    Nan,
    /// A control with a magnitude of 1e3 m/s².
    Huge,
    /// A control for tick + 1000.
    WrongTick,
    /// A control naming another sail.
    WrongSail,
    /// The good control twice.
    Duplicate,
    /// Every control in another message version (this one instead of the
    /// good one, not before it).
    Version(u32),
}

/// A port that sends `mode`'s bad control before (or, for
/// [`Misbehave::Version`], instead of) each good one.
#[derive(Debug)]
pub struct Misbehaving<P> {
    inner: P,
    mode: Misbehave,
}

impl<P: SailPort> Misbehaving<P> {
    /// Wrap `inner`.
    #[must_use]
    pub fn new(inner: P, mode: Misbehave) -> Self {
        Self { inner, mode }
    }

    /// The wrapped port.
    pub fn into_inner(self) -> P {
        self.inner
    }
}

impl<P: SailPort> SailSend for Misbehaving<P> {
    type Clock = P::Clock;

    fn clock(&self) -> &P::Clock {
        self.inner.clock()
    }

    fn send(&mut self, slot: usize, control: &SailControl) -> Result<(), LoopError> {
        let mut bad = *control;
        match self.mode {
            Misbehave::Nan => bad.accel_m_s2[1] = f64::NAN,
            Misbehave::Huge => bad.accel_m_s2 = [1e3, 0.0, 0.0],
            Misbehave::WrongTick => bad.tick += 1000,
            Misbehave::WrongSail => bad.sail += 1,
            Misbehave::Duplicate => {}
            Misbehave::Version(v) => {
                bad.version = v;
                return self.inner.send(slot, &bad);
            }
        }
        self.inner.send(slot, &bad)?;
        self.inner.send(slot, control)
    }

    fn notify(&mut self) -> Result<(), LoopError> {
        self.inner.notify()
    }
}

impl<P: SailPort> SailPort for Misbehaving<P> {
    fn next_state(&mut self, into: &mut PlantState) -> Result<bool, LoopError> {
        self.inner.next_state(into)
    }
}
