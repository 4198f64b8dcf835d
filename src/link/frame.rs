//! The cross-host link's frames (docs/ICD.md "Across hosts"): what the two
//! bridges send each other over Zenoh. Little-endian, fixed layout, a
//! magic word and a kind in front; the ICD messages inside are written
//! field by field, so neither host's memory layout leaks onto the wire.

use crate::msg::{MAX_SAILS, PlantState, SailControl, WIRE_VERSION};

/// The first word of every frame ("STL" and the link version 1).
pub const MAGIC: u32 = 0x5354_4c01;

/// Frame kinds.
const KIND_HELLO: u32 = 1;
const KIND_STATE: u32 = 2;
const KIND_CONTROL: u32 = 3;

/// Bytes of a state frame: header, 2 link stamps, the state.
pub const STATE_FRAME_BYTES: usize = 8 + 16 + STATE_BYTES;
/// Bytes of a control frame: header, 3 link stamps, the control.
pub const CONTROL_FRAME_BYTES: usize = 8 + 24 + CONTROL_BYTES;
const STATE_BYTES: usize = 56 + 2 * MAX_SAILS * 24;
const CONTROL_BYTES: usize = 72;
const HELLO_BYTES: usize = 8 + 4 + 4 + 8 + 8 + 1 + 48;

/// The sail host's greeting, sent until the first state comes: which run,
/// which sails are ready there, and the scenario they were started with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hello {
    /// The ICD's [`WIRE_VERSION`] the sail host speaks.
    pub wire_version: u32,
    /// Sails in the scenario.
    pub n_sails: u32,
    /// Bit i: sail i is played on the sail host and connected there.
    pub sails_mask: u64,
    /// [`crate::montecarlo::scenario_hash`] of the sail host's scenario, as a number.
    pub scenario_hash: u64,
    /// The run id (1–48 bytes).
    pub run_id: String,
}

/// A state crossing the link, plant host → sail host.
#[derive(Debug, Clone, Copy)]
pub struct StateFrame {
    /// T1: when the plant host's bridge sent it, on the plant host's clock [ns].
    pub t1_ns: u64,
    /// The link's own sequence number of states (one per frame sent;
    /// a re-sent frame keeps its number).
    pub link_seq: u64,
    /// The state as the plant published it.
    pub state: PlantState,
}

/// A control crossing the link, sail host → plant host, with the stamps
/// of the NTP-style exchange (T1 echoed from the state it answers).
#[derive(Debug, Clone, Copy)]
pub struct ControlFrame {
    /// T1 of the state frame of the tick this control answers (plant clock) [ns].
    pub t1_ns: u64,
    /// T2: when the sail host's bridge received that state (sail clock) [ns].
    pub t2_ns: u64,
    /// T3: when the sail host's bridge sent this control (sail clock) [ns].
    pub t3_ns: u64,
    /// The control as the sail published it (its times on the sail host's clock).
    pub control: SailControl,
}

/// A frame the link could not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("link frame: {0}")]
pub struct BadFrame(pub String);

/// Any frame.
#[derive(Debug, Clone)]
pub enum Frame {
    /// The sail host's greeting.
    Hello(Hello),
    /// A state.
    State(Box<StateFrame>),
    /// A control.
    Control(ControlFrame),
}

struct W<'a>(&'a mut Vec<u8>);

impl W<'_> {
    fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u64(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
}

struct R<'a> {
    b: &'a [u8],
    at: usize,
}

impl R<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.b[self.at..self.at + N]);
        self.at += N;
        a
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
}

fn header(out: &mut Vec<u8>, kind: u32, bytes: usize) {
    out.clear();
    out.reserve(bytes);
    W(out).u32(MAGIC);
    W(out).u32(kind);
}

/// Write a hello into `out` (cleared first).
pub fn encode_hello(h: &Hello, out: &mut Vec<u8>) {
    header(out, KIND_HELLO, HELLO_BYTES);
    let mut w = W(out);
    w.u32(h.wire_version);
    w.u32(h.n_sails);
    w.u64(h.sails_mask);
    w.u64(h.scenario_hash);
    let id = h.run_id.as_bytes();
    let n = id.len().min(48);
    out.push(n as u8);
    out.extend_from_slice(&id[..n]);
    out.resize(HELLO_BYTES, 0);
}

/// Write a state frame into `out` (cleared first).
pub fn encode_state(f: &StateFrame, out: &mut Vec<u8>) {
    header(out, KIND_STATE, STATE_FRAME_BYTES);
    let mut w = W(out);
    w.u64(f.t1_ns);
    w.u64(f.link_seq);
    let s = &f.state;
    w.u32(s.version);
    w.u32(s.flags);
    w.u64(s.tick);
    w.u64(s.seq);
    w.f64(s.t_sim_s);
    w.u64(s.t_pub_ns);
    w.u64(s.deadline_ns);
    w.u32(s.n_sails);
    w.u32(s._pad);
    for v in s.pos_m.iter().chain(&s.vel_m_s) {
        for x in v {
            w.f64(*x);
        }
    }
}

/// Write a control frame into `out` (cleared first).
pub fn encode_control(f: &ControlFrame, out: &mut Vec<u8>) {
    header(out, KIND_CONTROL, CONTROL_FRAME_BYTES);
    let mut w = W(out);
    w.u64(f.t1_ns);
    w.u64(f.t2_ns);
    w.u64(f.t3_ns);
    let c = &f.control;
    w.u32(c.version);
    w.u32(c.sail);
    w.u64(c.tick);
    w.u64(c.seq);
    w.u64(c.t_recv_ns);
    w.u64(c.t_send_ns);
    w.u64(c.compute_ns);
    for x in c.accel_m_s2 {
        w.f64(x);
    }
}

/// Read any frame.
///
/// # Errors
/// [`BadFrame`]: a short frame, a wrong magic word or kind, a frame of
/// another link version, a hello whose run id is not text.
pub fn decode(b: &[u8]) -> Result<Frame, BadFrame> {
    if b.len() < 8 {
        return Err(BadFrame(format!("{} bytes, shorter than the 8-byte header", b.len())));
    }
    let mut r = R { b, at: 0 };
    let magic = r.u32();
    if magic != MAGIC {
        return Err(BadFrame(format!(
            "magic word {magic:#010x}, expected {MAGIC:#010x} (another program, or another link version)"
        )));
    }
    let kind = r.u32();
    let want = match kind {
        KIND_HELLO => HELLO_BYTES,
        KIND_STATE => STATE_FRAME_BYTES,
        KIND_CONTROL => CONTROL_FRAME_BYTES,
        k => {
            return Err(BadFrame(format!(
                "kind {k}, expected {KIND_HELLO} (hello), {KIND_STATE} (state) or {KIND_CONTROL} (control)"
            )));
        }
    };
    if b.len() != want {
        return Err(BadFrame(format!("a kind-{kind} frame of {} bytes, expected {want}", b.len())));
    }
    Ok(match kind {
        KIND_HELLO => {
            let wire_version = r.u32();
            let n_sails = r.u32();
            let sails_mask = r.u64();
            let scenario_hash = r.u64();
            let n = usize::from(r.take::<1>()[0]).min(48);
            let id = &b[r.at..r.at + n];
            let run_id =
                std::str::from_utf8(id).map_err(|_| BadFrame("a hello whose run id is not UTF-8".into()))?.to_string();
            Frame::Hello(Hello { wire_version, n_sails, sails_mask, scenario_hash, run_id })
        }
        KIND_STATE => {
            let t1_ns = r.u64();
            let link_seq = r.u64();
            let mut s = PlantState::empty();
            s.version = r.u32();
            s.flags = r.u32();
            s.tick = r.u64();
            s.seq = r.u64();
            s.t_sim_s = r.f64();
            s.t_pub_ns = r.u64();
            s.deadline_ns = r.u64();
            s.n_sails = r.u32();
            s._pad = r.u32();
            for v in s.pos_m.iter_mut() {
                for x in v.iter_mut() {
                    *x = r.f64();
                }
            }
            for v in s.vel_m_s.iter_mut() {
                for x in v.iter_mut() {
                    *x = r.f64();
                }
            }
            Frame::State(Box::new(StateFrame { t1_ns, link_seq, state: s }))
        }
        _ => {
            let t1_ns = r.u64();
            let t2_ns = r.u64();
            let t3_ns = r.u64();
            let mut c = SailControl {
                version: r.u32(),
                sail: r.u32(),
                tick: r.u64(),
                seq: r.u64(),
                t_recv_ns: r.u64(),
                t_send_ns: r.u64(),
                compute_ns: r.u64(),
                accel_m_s2: [0.0; 3],
            };
            for x in &mut c.accel_m_s2 {
                *x = r.f64();
            }
            Frame::Control(ControlFrame { t1_ns, t2_ns, t3_ns, control: c })
        }
    })
}

/// A hello for the sails `sails` of a run.
#[must_use]
pub fn hello(run_id: &str, n_sails: usize, sails: &[usize], scenario_hash: u64) -> Hello {
    Hello {
        wire_version: WIRE_VERSION,
        n_sails: n_sails as u32,
        sails_mask: sails_mask(sails),
        scenario_hash,
        run_id: run_id.to_string(),
    }
}

/// Bit i set for each sail i.
#[must_use]
pub fn sails_mask(sails: &[usize]) -> u64 {
    sails.iter().filter(|i| **i < 64).fold(0, |m, i| m | (1 << i))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> PlantState {
        let mut s = PlantState::empty();
        s.flags = 2;
        s.tick = 41;
        s.seq = 42;
        s.t_sim_s = 0.041;
        s.t_pub_ns = 123_456_789;
        s.deadline_ns = 123_956_789;
        s.n_sails = 6;
        for i in 0..MAX_SAILS {
            s.pos_m[i] = [i as f64, -1.5 * i as f64, f64::MIN_POSITIVE];
            s.vel_m_s[i] = [1e-9 * i as f64, f64::NAN, -0.0];
        }
        s
    }

    #[test]
    fn a_state_frame_round_trips_bit_for_bit() {
        let f = StateFrame { t1_ns: 7, link_seq: 9, state: state() };
        let mut b = Vec::new();
        encode_state(&f, &mut b);
        assert_eq!(b.len(), STATE_FRAME_BYTES);
        assert_eq!(STATE_BYTES, std::mem::size_of::<PlantState>());
        let Frame::State(g) = decode(&b).unwrap() else { panic!("not a state") };
        assert_eq!((g.t1_ns, g.link_seq), (7, 9));
        let (a, z) = (&f.state, &g.state);
        assert_eq!(
            (a.version, a.flags, a.tick, a.seq, a.t_pub_ns, a.deadline_ns, a.n_sails),
            (z.version, z.flags, z.tick, z.seq, z.t_pub_ns, z.deadline_ns, z.n_sails)
        );
        assert_eq!(a.t_sim_s.to_bits(), z.t_sim_s.to_bits());
        for i in 0..MAX_SAILS {
            for k in 0..3 {
                assert_eq!(a.pos_m[i][k].to_bits(), z.pos_m[i][k].to_bits());
                assert_eq!(a.vel_m_s[i][k].to_bits(), z.vel_m_s[i][k].to_bits());
            }
        }
    }

    #[test]
    fn a_control_frame_and_a_hello_round_trip() {
        let c = SailControl {
            version: 1,
            sail: 3,
            tick: 41,
            seq: 5,
            t_recv_ns: 10,
            t_send_ns: 20,
            compute_ns: 10,
            accel_m_s2: [1e-7, -2e-7, 0.1 + 0.2],
        };
        let f = ControlFrame { t1_ns: 1, t2_ns: 2, t3_ns: 3, control: c };
        let mut b = Vec::new();
        encode_control(&f, &mut b);
        assert_eq!(CONTROL_BYTES, std::mem::size_of::<SailControl>());
        let Frame::Control(g) = decode(&b).unwrap() else { panic!("not a control") };
        assert_eq!((g.t1_ns, g.t2_ns, g.t3_ns), (1, 2, 3));
        assert_eq!(
            (g.control.sail, g.control.tick, g.control.seq, g.control.t_recv_ns, g.control.t_send_ns),
            (3, 41, 5, 10, 20)
        );
        assert_eq!(g.control.accel_m_s2.map(f64::to_bits), c.accel_m_s2.map(f64::to_bits));
        let h = hello("run-1_x", 6, &[1, 3, 5], 0xdead_beef);
        encode_hello(&h, &mut b);
        let Frame::Hello(g) = decode(&b).unwrap() else { panic!("not a hello") };
        assert_eq!(g, h);
        assert_eq!(g.sails_mask, 0b10_1010);
    }

    #[test]
    fn bad_frames_are_refused_with_what_was_wrong() {
        assert!(decode(&[1, 2, 3]).unwrap_err().0.contains("3 bytes"));
        let mut b = Vec::new();
        encode_control(
            &ControlFrame {
                t1_ns: 0,
                t2_ns: 0,
                t3_ns: 0,
                control: SailControl {
                    version: 1,
                    sail: 0,
                    tick: 0,
                    seq: 0,
                    t_recv_ns: 0,
                    t_send_ns: 0,
                    compute_ns: 0,
                    accel_m_s2: [0.0; 3],
                },
            },
            &mut b,
        );
        let mut wrong = b.clone();
        wrong[0] ^= 1;
        assert!(decode(&wrong).unwrap_err().0.contains("magic word"));
        let mut wrong = b.clone();
        wrong[4] = 9;
        assert!(decode(&wrong).unwrap_err().0.contains("kind 9"));
        b.pop();
        assert!(decode(&b).unwrap_err().0.contains("expected 104"));
    }
}
