//! `sailtow sails --in-bridge`: the sail host's sails answered inside the
//! bridge, from Zenoh's callback, with the sail processes' own
//! [`Answerer`]: the law, the checks and the injected faults are theirs,
//! and each control goes onto the link as it is computed. No sail
//! process and no iceoryx2 on the sail host, so a state costs the host no
//! wake-up, as the link floor's pong costs none.

use sailtow::clock::{Clock, Monotonic};
use sailtow::link::frame::{self, ControlFrame, StateFrame};
use sailtow::msg::{FLAG_STOP, SailControl};
use sailtow::node::LoopError;
use sailtow::node::sail::{Answerer, SailOptions};
use sailtow::node::transport::SailSend;
use sailtow::sim::Setup;
use std::sync::Arc;
use zenoh::Wait;

/// The sails' controls onto the link, stamped with the state's T1 and T2
/// and their own T3.
struct LinkOut {
    clock: Monotonic,
    publisher: Arc<zenoh::pubsub::Publisher<'static>>,
    buf: Vec<u8>,
    t1_ns: u64,
    t2_ns: u64,
}

impl SailSend for LinkOut {
    type Clock = Monotonic;

    fn clock(&self) -> &Monotonic {
        &self.clock
    }

    fn send(&mut self, _slot: usize, control: &SailControl) -> Result<(), LoopError> {
        let cf = ControlFrame { t1_ns: self.t1_ns, t2_ns: self.t2_ns, t3_ns: self.clock.now_ns(), control: *control };
        frame::encode_control(&cf, &mut self.buf);
        self.publisher.put(self.buf.clone()).wait().map_err(|e| LoopError::Io {
            what: "put a control onto the link".into(),
            source: std::io::Error::other(e.to_string()),
        })
    }

    /// Each control went onto the link as it was sent: nothing to wake.
    fn notify(&mut self) -> Result<(), LoopError> {
        Ok(())
    }
}

/// The sails of one sail host, answered in the bridge.
pub struct InBridge {
    setup: Setup,
    options: SailOptions,
    answerer: Answerer,
    out: LinkOut,
    // An error ended them (an injected crash, a protocol mismatch): no
    // state is answered after it.
    ended: bool,
}

impl InBridge {
    /// Sails `sails` of run `run` of scenario `s`, their controls put on
    /// `publisher`.
    pub fn new(
        run: &str,
        sails: &[usize],
        s: &sailtow::scenario::Scenario,
        publisher: Arc<zenoh::pubsub::Publisher<'static>>,
    ) -> Self {
        let setup = Setup::from_scenario(s);
        let options = SailOptions::new(run, sails.to_vec(), s, setup.injector.clone());
        let answerer = Answerer::new(&options);
        let out = LinkOut {
            clock: Monotonic,
            publisher,
            buf: Vec::with_capacity(frame::CONTROL_FRAME_BYTES),
            t1_ns: 0,
            t2_ns: 0,
        };
        Self { setup, options, answerer, out, ended: false }
    }

    /// Answer the state of frame `sf`, which came at `t2_ns` (this host's
    /// clock). Returns whether it says stop, and the error that ended the
    /// sails (after which they answer nothing).
    pub fn answer(&mut self, sf: &StateFrame, t2_ns: u64) -> (bool, Option<LoopError>) {
        let stop = sf.state.flags & FLAG_STOP != 0;
        if self.ended {
            return (stop, None);
        }
        (self.out.t1_ns, self.out.t2_ns) = (sf.t1_ns, t2_ns);
        // A stop is the state's flag, whatever the answerer made of it.
        let e = self.answerer.on_state(&mut self.out, &self.options, &self.setup.controller, &sf.state).err();
        self.ended = e.is_some();
        (stop, e)
    }
}
