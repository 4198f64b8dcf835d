//! The only code that reads a clock or arms a timer: the [`Clock`] trait
//! with the real clock ([`Monotonic`]: CLOCK_MONOTONIC, and the wall clock
//! for time stamps) and a [`MockClock`] that tests drive; [`Periodic`], a
//! tick schedule on any clock; a timerfd on an absolute schedule (µs
//! resolution); and [`Epoll`], the one wait on a timerfd and an iceoryx2
//! listener.

use iceoryx2::prelude::{FileDescriptor, FileDescriptorBased, SynchronousMultiplexing};

/// CLOCK_MONOTONIC now [ns].
#[must_use]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A clock: monotonic time, sleeping until a time, and the wall clock for
/// time stamps. The loops take one, so that a test can drive time itself
/// ([`MockClock`]).
pub trait Clock {
    /// Monotonic time now [ns].
    fn now_ns(&self) -> u64;
    /// Sleep until monotonic time `t_ns` (at once if it has passed).
    fn sleep_until_ns(&self, t_ns: u64);
    /// Sleep for `d_ns`.
    fn sleep_ns(&self, d_ns: u64) {
        self.sleep_until_ns(self.now_ns().saturating_add(d_ns));
    }
    /// The wall clock now (time stamps of logs and run folders).
    fn wall_now(&self) -> std::time::SystemTime;
}

/// The real clock: CLOCK_MONOTONIC, `clock_nanosleep` on an absolute time,
/// and the system's wall clock.
#[derive(Debug, Default, Clone, Copy)]
pub struct Monotonic;

impl Clock for Monotonic {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        let ts = timespec(t_ns);
        // SAFETY: a valid timespec; EINTR ends the sleep early, which the
        // callers tolerate (they check for termination and the time).
        unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
    }

    fn wall_now(&self) -> std::time::SystemTime {
        std::time::SystemTime::now()
    }
}

/// Time since it was started, on the real monotonic clock.
#[derive(Debug, Clone, Copy)]
pub struct Stopwatch {
    start_ns: u64,
}

impl Stopwatch {
    /// Started now.
    #[must_use]
    pub fn start() -> Self {
        Self { start_ns: monotonic_ns() }
    }

    /// Nanoseconds since the start.
    #[must_use]
    pub fn elapsed_ns(&self) -> u64 {
        monotonic_ns().saturating_sub(self.start_ns)
    }

    /// Seconds since the start.
    #[must_use]
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_ns() as f64 / 1e9
    }
}

/// Sleep on the real clock [ms] (the orchestrator's polls).
pub fn sleep_ms(ms: u64) {
    Monotonic.sleep_ns(ms * 1_000_000);
}

/// Seconds since the Unix epoch on the wall clock (run folder names).
#[must_use]
pub fn unix_s() -> u64 {
    Monotonic.wall_now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

/// A clock that moves only when told: sleeping jumps to the wake time.
/// Shared by clones (the test and the loop see the same time).
#[derive(Debug, Clone, Default)]
pub struct MockClock {
    now: std::rc::Rc<std::cell::Cell<u64>>,
}

impl MockClock {
    /// A clock at `t_ns`.
    #[must_use]
    pub fn at(t_ns: u64) -> Self {
        Self { now: std::rc::Rc::new(std::cell::Cell::new(t_ns)) }
    }

    /// Move to `t_ns` (never backwards).
    pub fn set(&self, t_ns: u64) {
        self.now.set(self.now.get().max(t_ns));
    }

    /// Move forward by `d_ns`.
    pub fn advance(&self, d_ns: u64) {
        self.now.set(self.now.get() + d_ns);
    }
}

impl Clock for MockClock {
    fn now_ns(&self) -> u64 {
        self.now.get()
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        self.set(t_ns);
    }

    fn wall_now(&self) -> std::time::SystemTime {
        std::time::UNIX_EPOCH + std::time::Duration::from_nanos(self.now.get())
    }
}

/// A periodic schedule on any clock: slot s starts at `t0 + s·period`.
/// [`Periodic::expirations`] says how many slots began since the last
/// call, as a periodic timerfd's read does; more than one means periods
/// were skipped.
#[derive(Debug, Clone, Copy)]
pub struct Periodic {
    t0_ns: u64,
    period_ns: u64,
    /// Slots begun and counted so far.
    slots: u64,
}

impl Periodic {
    /// First slot at `t0_ns`, then every `period_ns` (> 0).
    #[must_use]
    pub fn new(t0_ns: u64, period_ns: u64) -> Self {
        Self { t0_ns, period_ns: period_ns.max(1), slots: 0 }
    }

    /// When the next uncounted slot begins [ns].
    #[must_use]
    pub fn next_ns(&self) -> u64 {
        self.t0_ns + self.slots * self.period_ns
    }

    /// The slots begun by `now_ns` and not yet counted (0: none).
    pub fn expirations(&mut self, now_ns: u64) -> u64 {
        if now_ns < self.t0_ns {
            return 0;
        }
        let begun = (now_ns - self.t0_ns) / self.period_ns + 1;
        let e = begun.saturating_sub(self.slots);
        self.slots = self.slots.max(begun);
        e
    }

    /// The start of the last counted slot [ns].
    #[must_use]
    pub fn last_ns(&self) -> u64 {
        self.t0_ns + self.slots.saturating_sub(1) * self.period_ns
    }

    /// The period [ns].
    #[must_use]
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec { tv_sec: (ns / 1_000_000_000) as libc::time_t, tv_nsec: (ns % 1_000_000_000) as libc::c_long }
}

/// A periodic CLOCK_MONOTONIC timerfd: first expiry at an absolute time,
/// then every period. Non-blocking; [`TimerFd::expirations`] reads how
/// many periods passed since the last read.
#[derive(Debug)]
pub struct TimerFd {
    fd: FileDescriptor,
}

impl TimerFd {
    /// A timer whose first expiry is at `start_ns` (CLOCK_MONOTONIC), then
    /// every `period_ns`.
    ///
    /// # Errors
    /// The OS error of timerfd_create / timerfd_settime.
    pub fn periodic(start_ns: u64, period_ns: u64) -> std::io::Result<Self> {
        // SAFETY: plain syscalls with valid arguments; the fd is owned below.
        let raw = unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC) };
        if raw < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let fd = FileDescriptor::new(raw).ok_or_else(|| std::io::Error::other("timerfd: invalid descriptor"))?;
        let spec = libc::itimerspec { it_interval: timespec(period_ns), it_value: timespec(start_ns) };
        // SAFETY: raw is the timerfd just created; spec is valid.
        let rc = unsafe { libc::timerfd_settime(raw, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut()) };
        if rc < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Self { fd })
    }

    /// Re-arm as a one-shot timer expiring at `at_ns` (CLOCK_MONOTONIC).
    ///
    /// # Errors
    /// The OS error of timerfd_settime.
    pub fn arm_once(&self, at_ns: u64) -> std::io::Result<()> {
        let spec = libc::itimerspec { it_interval: timespec(0), it_value: timespec(at_ns.max(1)) };
        // SAFETY: our timerfd; spec is valid.
        let rc = unsafe {
            libc::timerfd_settime(self.fd.native_handle(), libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut())
        };
        if rc < 0 { Err(std::io::Error::last_os_error()) } else { Ok(()) }
    }

    /// The raw descriptor, for poll(2).
    #[must_use]
    pub fn raw_fd(&self) -> i32 {
        // SAFETY: reading the number of a descriptor we own.
        unsafe { self.fd.native_handle() }
    }

    /// Periods elapsed since the last call (0 if none).
    pub fn expirations(&self) -> u64 {
        let mut buf = [0u8; 8];
        // SAFETY: reading 8 bytes into a valid buffer from our timerfd.
        let n = unsafe { libc::read(self.fd.native_handle(), buf.as_mut_ptr().cast(), 8) };
        if n == 8 { u64::from_ne_bytes(buf) } else { 0 }
    }
}

impl FileDescriptorBased for TimerFd {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for TimerFd {}

/// Set this thread's timer slack (prctl PR_SET_TIMERSLACK) [ns]; returns
/// the value in force afterwards. Threads started later inherit it.
///
/// # Errors
/// The OS error of prctl.
pub fn set_timer_slack_ns(ns: u64) -> std::io::Result<u64> {
    // SAFETY: prctl with PR_SET_TIMERSLACK / PR_GET_TIMERSLACK takes plain integers.
    unsafe {
        if libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) as u64)
    }
}

/// The environment variable in which `sailtow run` tells its children its pid.
pub const PARENT_PID_ENV: &str = "SAILTOW_PARENT_PID";

/// Ask the kernel to send SIGTERM to this process when its parent dies
/// (the orchestrator killed: children do not run on forever). Returns
/// false if the parent named in `SAILTOW_PARENT_PID` is already gone (it
/// died before the request took effect).
#[must_use]
pub fn die_with_parent() -> bool {
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number; getppid has no arguments.
    let ppid = unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0);
        libc::getppid()
    };
    std::env::var(PARENT_PID_ENV).ok().and_then(|v| v.parse::<i32>().ok()).is_none_or(|p| p == ppid)
}

/// An epoll set: one wait on several readable descriptors (timerfds, an
/// iceoryx2 listener's socket) with a timeout. Level-triggered: a source
/// stays ready until it is read or drained. Waiting allocates nothing
/// (iceoryx2 0.10's `WaitSet` allocates two `Vec`s per wake-up).
#[derive(Debug)]
pub struct Epoll {
    fd: std::os::fd::OwnedFd,
}

impl Epoll {
    /// An empty set.
    ///
    /// # Errors
    /// The OS error of epoll_create1.
    pub fn new() -> std::io::Result<Self> {
        // SAFETY: a plain syscall; the descriptor is owned below.
        let raw = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if raw < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: raw is a fresh descriptor nobody else owns.
        Ok(Self { fd: unsafe { std::os::fd::FromRawFd::from_raw_fd(raw) } })
    }

    /// Wake when `source` is readable.
    ///
    /// # Errors
    /// The OS error of epoll_ctl (a closed descriptor, one added twice).
    pub fn add(&self, source: &impl FileDescriptorBased) -> std::io::Result<()> {
        // SAFETY: reading the number of a descriptor the caller keeps open
        // while it is in the set.
        let raw = unsafe { source.file_descriptor().native_handle() };
        self.add_fd(raw)
    }

    /// Wake when the descriptor `raw` is readable (an eventfd, a socket);
    /// the caller keeps it open while it is in the set.
    ///
    /// # Errors
    /// The OS error of epoll_ctl (a closed descriptor, one added twice).
    pub fn add_fd(&self, raw: i32) -> std::io::Result<()> {
        let mut ev = libc::epoll_event { events: libc::EPOLLIN as u32, u64: raw as u64 };
        // SAFETY: our epoll descriptor, a valid event.
        let rc =
            unsafe { libc::epoll_ctl(std::os::fd::AsRawFd::as_raw_fd(&self.fd), libc::EPOLL_CTL_ADD, raw, &mut ev) };
        if rc < 0 { Err(std::io::Error::last_os_error()) } else { Ok(()) }
    }

    /// Wait until a source is readable or `timeout_ms` passed [ms]; returns
    /// how many are ready (0: the timeout, or a signal interrupted the wait,
    /// so the caller checks for a termination request).
    ///
    /// # Errors
    /// The OS error of epoll_wait other than EINTR.
    pub fn wait(&self, timeout_ms: i32) -> std::io::Result<usize> {
        let mut events = [libc::epoll_event { events: 0, u64: 0 }; 4];
        // SAFETY: our epoll descriptor and a buffer of 4 events.
        let n =
            unsafe { libc::epoll_wait(std::os::fd::AsRawFd::as_raw_fd(&self.fd), events.as_mut_ptr(), 4, timeout_ms) };
        if n >= 0 {
            return Ok(n as usize);
        }
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted { Ok(0) } else { Err(e) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_periodic_schedule_counts_skipped_slots_like_a_timerfd() {
        let mut p = Periodic::new(1_000, 100);
        assert_eq!(p.expirations(999), 0, "before the first slot");
        assert_eq!(p.expirations(1_000), 1);
        assert_eq!((p.last_ns(), p.next_ns()), (1_000, 1_100));
        assert_eq!(p.expirations(1_099), 0);
        assert_eq!(p.expirations(1_350), 3, "slots 1100, 1200, 1300");
        assert_eq!((p.last_ns(), p.next_ns()), (1_300, 1_400));
    }

    #[test]
    fn the_mock_clock_moves_only_when_told_and_never_back() {
        let c = MockClock::at(5);
        let d = c.clone();
        c.sleep_ns(10);
        assert_eq!(d.now_ns(), 15, "clones share the time");
        d.sleep_until_ns(3);
        assert_eq!(c.now_ns(), 15);
    }

    #[test]
    fn the_real_clock_sleeps_until_an_absolute_time() {
        let t = Monotonic.now_ns() + 2_000_000;
        Monotonic.sleep_until_ns(t);
        assert!(Monotonic.now_ns() >= t);
    }

    #[test]
    fn monotonic_advances_and_timer_expires() {
        let a = monotonic_ns();
        let t = TimerFd::periodic(a + 1_000_000, 1_000_000).unwrap();
        assert_eq!(t.expirations(), 0);
        std::thread::sleep(std::time::Duration::from_millis(5));
        let n = t.expirations();
        assert!(n >= 3, "{n} expirations after 5 ms of a 1 ms timer");
        assert!(monotonic_ns() > a);
    }

    #[test]
    fn epoll_wakes_on_the_timer_that_expires_and_times_out_otherwise() {
        let ep = Epoll::new().unwrap();
        let near = TimerFd::periodic(monotonic_ns() + 2_000_000, 0).unwrap();
        let far = TimerFd::periodic(monotonic_ns() + 60_000_000_000, 0).unwrap();
        ep.add(&near).unwrap();
        ep.add(&far).unwrap();
        assert!(ep.add(&near).is_err(), "a descriptor added twice is an error");
        assert_eq!(ep.wait(10_000).unwrap(), 1, "the near timer wakes the wait");
        // Level-triggered: ready until read.
        assert_eq!(ep.wait(0).unwrap(), 1);
        assert_eq!(near.expirations(), 1);
        assert_eq!(ep.wait(0).unwrap(), 0, "nothing ready once read");
        let t = monotonic_ns();
        assert_eq!(ep.wait(20).unwrap(), 0);
        assert!(monotonic_ns() - t >= 19_000_000, "the timeout is honoured");
    }
}
