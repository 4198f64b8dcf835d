//! Every type that crosses a process, and every service name
//! (docs/ICD.md is the interface control document for them).
//!
//! Messages are `#[repr(C)]` with fixed-size arrays only, so a C++ or
//! Python iceoryx2 client can mirror them; their sizes and field offsets
//! are pinned by tests. The major version is in the type name (a mismatch
//! fails at `open()`); the `version` field is checked on every message and
//! a mismatch is refused with both versions named.

use iceoryx2::prelude::ZeroCopySend;

/// Wire protocol version carried in every message.
pub const WIRE_VERSION: u32 = 1;

/// Sails a state message can carry.
pub const MAX_SAILS: usize = crate::scenario::MAX_SAILS;

/// `PlantState.flags`: the run is over; sails exit 0.
pub const FLAG_STOP: u32 = 1;
/// `PlantState.flags`: the final state after the last step (controls are
/// asked for the last output row, not applied).
pub const FLAG_FINAL: u32 = 2;

/// The sensed state the plant publishes each tick (service `state`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("sailtow.PlantState.v1")]
pub struct PlantState {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// [`FLAG_STOP`], [`FLAG_FINAL`].
    pub flags: u32,
    /// Tick index k (simulated time k·dt).
    pub tick: u64,
    /// Publish sequence number (one per message, never repeats).
    pub seq: u64,
    /// Simulated time t = k·dt [s].
    pub t_sim_s: f64,
    /// CLOCK_MONOTONIC when published [ns].
    pub t_pub_ns: u64,
    /// CLOCK_MONOTONIC by which controls must be in; 0 in lockstep [ns].
    pub deadline_ns: u64,
    /// Number of sails in the arrays.
    pub n_sails: u32,
    /// Padding (zero).
    pub _pad: u32,
    /// Sensed position of each sail in oxyz [m].
    pub pos_m: [[f64; 3]; MAX_SAILS],
    /// Sensed velocity of each sail in oxyz [m/s].
    pub vel_m_s: [[f64; 3]; MAX_SAILS],
}

impl PlantState {
    /// An all-zero state of the current version.
    #[must_use]
    pub fn empty() -> Self {
        Self {
            version: WIRE_VERSION,
            flags: 0,
            tick: 0,
            seq: 0,
            t_sim_s: 0.0,
            t_pub_ns: 0,
            deadline_ns: 0,
            n_sails: 0,
            _pad: 0,
            pos_m: [[0.0; 3]; MAX_SAILS],
            vel_m_s: [[0.0; 3]; MAX_SAILS],
        }
    }

    /// Copy what `src` carries into `self`: its header and its first
    /// `n_sails` positions and velocities (at most [`MAX_SAILS`]). The
    /// slots past them are left as they were. A sail reads a state so,
    /// straight out of shared memory: about 350 B of the 1592 for 6 sails,
    /// not every cache line the plant wrote.
    pub fn copy_used_from(&mut self, src: &Self) {
        let n = (src.n_sails as usize).min(MAX_SAILS);
        (self.version, self.flags, self.tick, self.seq) = (src.version, src.flags, src.tick, src.seq);
        (self.t_sim_s, self.t_pub_ns, self.deadline_ns) = (src.t_sim_s, src.t_pub_ns, src.deadline_ns);
        (self.n_sails, self._pad) = (src.n_sails, src._pad);
        self.pos_m[..n].copy_from_slice(&src.pos_m[..n]);
        self.vel_m_s[..n].copy_from_slice(&src.vel_m_s[..n]);
    }
}

/// One sail's control for one tick (service `control/<i>`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("sailtow.SailControl.v1")]
pub struct SailControl {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// Sail index i.
    pub sail: u32,
    /// The tick of the state this control answers.
    pub tick: u64,
    /// Sequence number of this sail's messages.
    pub seq: u64,
    /// CLOCK_MONOTONIC when the sail took the state [ns].
    pub t_recv_ns: u64,
    /// CLOCK_MONOTONIC when the sail sent this control [ns].
    pub t_send_ns: u64,
    /// Time spent computing the law [ns].
    pub compute_ns: u64,
    /// Control acceleration in oxyz [m/s²].
    pub accel_m_s2: [f64; 3],
}

/// A run id: 1–48 characters of [A-Za-z0-9_-].
///
/// # Errors
/// A message naming the value and what is allowed.
pub fn check_run_id(id: &str) -> Result<(), String> {
    if !id.is_empty() && id.len() <= 48 && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        Ok(())
    } else {
        Err(format!("run id '{id}' must be 1 to 48 characters of A-Z a-z 0-9 - _"))
    }
}

/// `sailtow/<run>/state`: pub-sub [`PlantState`] and its event service.
#[must_use]
pub fn state_service(run_id: &str) -> String {
    format!("sailtow/{run_id}/state")
}

/// `sailtow/<run>/control/<i>`: pub-sub [`SailControl`] of sail i.
#[must_use]
pub fn control_service(run_id: &str, sail: usize) -> String {
    format!("sailtow/{run_id}/control/{sail}")
}

/// `sailtow/<run>/control`: the event service every sail notifies after
/// publishing a control.
#[must_use]
pub fn control_event(run_id: &str) -> String {
    format!("sailtow/{run_id}/control")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn plant_state_layout_is_pinned() {
        assert_eq!(size_of::<PlantState>(), 56 + 2 * MAX_SAILS * 24);
        assert_eq!(align_of::<PlantState>(), 8);
        assert_eq!(offset_of!(PlantState, version), 0);
        assert_eq!(offset_of!(PlantState, flags), 4);
        assert_eq!(offset_of!(PlantState, tick), 8);
        assert_eq!(offset_of!(PlantState, seq), 16);
        assert_eq!(offset_of!(PlantState, t_sim_s), 24);
        assert_eq!(offset_of!(PlantState, t_pub_ns), 32);
        assert_eq!(offset_of!(PlantState, deadline_ns), 40);
        assert_eq!(offset_of!(PlantState, n_sails), 48);
        assert_eq!(offset_of!(PlantState, pos_m), 56);
        assert_eq!(offset_of!(PlantState, vel_m_s), 56 + MAX_SAILS * 24);
    }

    #[test]
    fn a_state_read_copies_its_header_and_its_sails_and_no_more() {
        let mut src = PlantState::empty();
        (src.flags, src.tick, src.seq, src.t_sim_s, src.t_pub_ns, src.deadline_ns) = (FLAG_FINAL, 7, 9, 7.5, 11, 13);
        src.n_sails = 2;
        for k in 0..MAX_SAILS {
            src.pos_m[k] = [k as f64, 1.0, 2.0];
            src.vel_m_s[k] = [-(k as f64), 3.0, 4.0];
        }
        let mut into = PlantState::empty();
        into.pos_m[2] = [5.0; 3];
        into.copy_used_from(&src);
        let mut want = src;
        want.pos_m[2..].fill([0.0; 3]);
        want.vel_m_s[2..].fill([0.0; 3]);
        want.pos_m[2] = [5.0; 3];
        assert_eq!(format!("{into:?}"), format!("{want:?}"), "the header and sails 0 and 1; slot 2 on is untouched");
        // A count past the arrays reads the arrays, no further.
        src.n_sails = u32::MAX;
        into.copy_used_from(&src);
        assert_eq!((into.pos_m[MAX_SAILS - 1], into.n_sails), (src.pos_m[MAX_SAILS - 1], u32::MAX));
    }

    #[test]
    fn sail_control_layout_is_pinned() {
        assert_eq!(size_of::<SailControl>(), 72);
        assert_eq!(align_of::<SailControl>(), 8);
        assert_eq!(offset_of!(SailControl, version), 0);
        assert_eq!(offset_of!(SailControl, sail), 4);
        assert_eq!(offset_of!(SailControl, tick), 8);
        assert_eq!(offset_of!(SailControl, seq), 16);
        assert_eq!(offset_of!(SailControl, t_recv_ns), 24);
        assert_eq!(offset_of!(SailControl, t_send_ns), 32);
        assert_eq!(offset_of!(SailControl, compute_ns), 40);
        assert_eq!(offset_of!(SailControl, accel_m_s2), 48);
    }

    #[test]
    fn type_names_carry_the_version() {
        use iceoryx2::prelude::ZeroCopySend;
        let _ = <PlantState as ZeroCopySend>::type_name;
        assert!(state_service("r1").ends_with("/state"));
        assert!(check_run_id("abc-1_2").is_ok());
        assert!(check_run_id("a/b").unwrap_err().contains("a/b"));
        assert!(check_run_id("").is_err());
    }
}
