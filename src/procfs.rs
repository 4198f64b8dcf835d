//! What /proc says about a running process: memory, page faults, context
//! switches and CPU time (`sailtow soak`), scheduling policy, priority,
//! CPU affinity and locked memory (the real-time settings read back by the
//! orchestrator). Linux only; a process that is gone reads as `None`.

use serde::Serialize;

/// One sample of a process's resource use.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq, Default)]
pub struct ProcSample {
    /// Resident set size [kB] (`VmRSS`).
    pub rss_kb: u64,
    /// Minor page faults, all threads (stat field 10).
    pub minflt: u64,
    /// Major page faults, all threads (stat field 12).
    pub majflt: u64,
    /// Voluntary context switches, summed over the threads.
    pub voluntary_ctxt: u64,
    /// Involuntary context switches, summed over the threads.
    pub nonvoluntary_ctxt: u64,
    /// User + system CPU time, all threads [ns] (stat fields 14 + 15, clock ticks).
    pub cpu_ns: u64,
}

impl ProcSample {
    /// CPU time [s].
    #[must_use]
    pub fn cpu_s(&self) -> f64 {
        self.cpu_ns as f64 / 1e9
    }
}

/// The real-time settings in force for a process, as /proc shows them
/// (for its main thread, which runs the tick loop).
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct ProcRt {
    /// Scheduling policy (stat field 41): `SCHED_OTHER`, `SCHED_FIFO`, …
    pub policy: String,
    /// Real-time priority (stat field 40; 0 for non-real-time policies).
    pub rt_priority: u64,
    /// CPUs it may run on (`Cpus_allowed_list`).
    pub cpus_allowed_list: String,
    /// Locked memory [kB] (`VmLck`).
    pub vm_lck_kb: u64,
    /// Timer slack of the main thread [ns] (`/proc/<pid>/timerslack_ns`;
    /// None where it cannot be read).
    pub timer_slack_ns: Option<u64>,
    /// Whether it holds a CPU latency request open (one of its descriptors
    /// is [`crate::rt::CPU_DMA_LATENCY`]; `--cpu-dma-latency-us`).
    pub holds_cpu_latency_request: bool,
    /// The strictest CPU latency request on the machine when it was read
    /// [µs] ([`crate::rt::NO_CPU_LATENCY_REQUEST_US`]: none), whoever holds
    /// it; None where it cannot be read (not root).
    pub cpu_latency_target_us: Option<i64>,
}

/// Whether process `pid` has [`crate::rt::CPU_DMA_LATENCY`] open (the
/// targets of its `/proc/<pid>/fd` links); false where they cannot be read.
#[must_use]
pub fn holds_cpu_latency_request(pid: u32) -> bool {
    let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) else { return false };
    fds.flatten()
        .any(|e| std::fs::read_link(e.path()).is_ok_and(|t| t == std::path::Path::new(crate::rt::CPU_DMA_LATENCY)))
}

/// The name of a scheduling policy number.
#[must_use]
pub fn policy_name(p: i64) -> &'static str {
    match p {
        0 => "SCHED_OTHER",
        1 => "SCHED_FIFO",
        2 => "SCHED_RR",
        3 => "SCHED_BATCH",
        5 => "SCHED_IDLE",
        6 => "SCHED_DEADLINE",
        _ => "unknown",
    }
}

/// The fields of /proc/<pid>/stat after the command name, so that
/// `fields[n - 3]` is field n of proc(5) (the name may hold spaces and
/// parentheses: everything up to the last `)` is skipped).
fn stat_fields(text: &str) -> Option<Vec<&str>> {
    let rest = &text[text.rfind(')')? + 1..];
    Some(rest.split_whitespace().collect())
}

fn field(fields: &[&str], n: usize) -> Option<u64> {
    fields.get(n.checked_sub(3)?)?.parse().ok()
}

/// The value of `key:` in a /proc status file, first word.
fn status_value<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix(':')).and_then(|v| v.split_whitespace().next())
}

fn status_u64(text: &str, key: &str) -> Option<u64> {
    status_value(text, key)?.parse().ok()
}

fn clock_ticks_per_s() -> u64 {
    // SAFETY: sysconf takes an integer and returns one.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as u64 } else { 100 }
}

/// Sample a process; None if it is gone, a zombie, or not readable.
#[must_use]
pub fn sample(pid: u32) -> Option<ProcSample> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let f = stat_fields(&stat)?;
    // A process that has exited and waits to be reaped has no memory left
    // to report: it is gone.
    if matches!(f.first(), Some(&("Z" | "X"))) {
        return None;
    }
    // A live user process always reports VmRSS; without it the process
    // is exiting (its memory already released) between the two reads.
    let rss_kb = status_u64(&status, "VmRSS").filter(|r| *r > 0)?;
    let ticks = field(&f, 14)? + field(&f, 15)?;
    // /proc/<pid>/status counts the context switches of the main thread
    // alone; the threads' own status files give the whole process.
    let (mut vol, mut nonvol) = (0, 0);
    let mut threads = 0;
    if let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for e in dir.flatten() {
            if let Ok(t) = std::fs::read_to_string(e.path().join("status")) {
                vol += status_u64(&t, "voluntary_ctxt_switches").unwrap_or(0);
                nonvol += status_u64(&t, "nonvoluntary_ctxt_switches").unwrap_or(0);
                threads += 1;
            }
        }
    }
    if threads == 0 {
        vol = status_u64(&status, "voluntary_ctxt_switches").unwrap_or(0);
        nonvol = status_u64(&status, "nonvoluntary_ctxt_switches").unwrap_or(0);
    }
    Some(ProcSample {
        rss_kb,
        minflt: field(&f, 10)?,
        majflt: field(&f, 12)?,
        voluntary_ctxt: vol,
        nonvoluntary_ctxt: nonvol,
        cpu_ns: ticks * (1_000_000_000 / clock_ticks_per_s()),
    })
}

/// The real-time settings in force for a process; None if it is gone.
#[must_use]
pub fn realtime(pid: u32) -> Option<ProcRt> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let f = stat_fields(&stat)?;
    let policy = field(&f, 41)?;
    Some(ProcRt {
        policy: policy_name(policy as i64).to_string(),
        rt_priority: field(&f, 40)?,
        cpus_allowed_list: status_value(&status, "Cpus_allowed_list").unwrap_or("").to_string(),
        vm_lck_kb: status_u64(&status, "VmLck").unwrap_or(0),
        timer_slack_ns: std::fs::read_to_string(format!("/proc/{pid}/timerslack_ns"))
            .ok()
            .and_then(|t| t.trim().parse().ok()),
        holds_cpu_latency_request: holds_cpu_latency_request(pid),
        cpu_latency_target_us: crate::rt::cpu_latency_target_us(),
    })
}

/// The first `buf.len()` bytes of the file at `path`, as text, read with
/// one open/read/close and no allocation; None when it cannot be read.
fn read_start<'a>(path: &std::ffi::CStr, buf: &'a mut [u8]) -> Option<&'a str> {
    // SAFETY: a NUL-terminated path; the descriptor is closed below.
    let fd = unsafe { libc::open(path.as_ptr(), libc::O_RDONLY | libc::O_CLOEXEC) };
    if fd < 0 {
        return None;
    }
    // SAFETY: our descriptor and a buffer of its length.
    let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
    // SAFETY: closing the descriptor opened above.
    unsafe { libc::close(fd) };
    std::str::from_utf8(buf.get(..usize::try_from(n).ok()?)?).ok()
}

/// How long the main thread of `pid` (0: the calling thread) has waited
/// on a run queue, runnable but not running, since it started [ns]
/// (`/proc/<pid>/schedstat`, second field). Reads without allocating, so
/// a tick loop may call it; None when the process is gone or the kernel
/// keeps no schedstats.
#[must_use]
pub fn run_delay_ns(pid: i32) -> Option<u64> {
    use std::io::Write;
    let mut path = [0u8; 48];
    let mut w = &mut path[..];
    let written = if pid == 0 { write!(w, "/proc/thread-self/schedstat") } else { write!(w, "/proc/{pid}/schedstat") };
    written.ok()?;
    // The array is zeroed and longer than either path: it ends in NUL.
    let path = std::ffi::CStr::from_bytes_until_nul(&path).ok()?;
    let mut buf = [0u8; 96];
    read_start(path, &mut buf)?.split_ascii_whitespace().nth(1)?.parse().ok()
}

/// Time the hypervisor ran something else on this machine's CPUs instead
/// of them, summed over the CPUs, since boot [ns] (`/proc/stat`, the
/// `cpu` line's steal field, in clock ticks of 1/`_SC_CLK_TCK` s, so a
/// resolution of 10 ms at the usual 100 Hz). A guest task waiting for it
/// is not queued in the guest's view. Reads without allocating; None when
/// /proc/stat cannot be read.
#[must_use]
pub fn steal_ns() -> Option<u64> {
    let mut buf = [0u8; 256];
    let line = read_start(c"/proc/stat", &mut buf)?.lines().next()?;
    let mut f = line.split_ascii_whitespace();
    if f.next()? != "cpu" {
        return None;
    }
    // user nice system idle iowait irq softirq steal
    let ticks: u64 = f.nth(7)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let hz = u64::try_from(hz).ok().filter(|h| *h > 0)?;
    Some(ticks.saturating_mul(1_000_000_000) / hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_fields_skip_a_name_with_spaces_and_parentheses() {
        // Fields 3 … 44 of proc(5); field n holds n, but for the ones checked.
        let mut rest: Vec<String> = (3..=44).map(|n| n.to_string()).collect();
        rest[0] = "S".into();
        for (n, v) in [(10, "77"), (12, "3"), (14, "5"), (15, "6"), (40, "9"), (41, "1")] {
            rest[n - 3] = v.into();
        }
        let line = format!("42 (a (b) c) {}", rest.join(" "));
        let f = stat_fields(&line).unwrap();
        assert_eq!(f[0], "S");
        assert_eq!(field(&f, 10), Some(77));
        assert_eq!(field(&f, 12), Some(3));
        assert_eq!(field(&f, 14), Some(5));
        assert_eq!(field(&f, 15), Some(6));
        assert_eq!(field(&f, 40), Some(9));
        assert_eq!(field(&f, 41), Some(1));
    }

    #[test]
    fn this_process_reads_back() {
        let pid = std::process::id();
        let s = sample(pid).unwrap();
        assert!(s.rss_kb > 0 && s.minflt > 0 && s.voluntary_ctxt + s.nonvoluntary_ctxt > 0);
        let r = realtime(pid).unwrap();
        assert!(!r.cpus_allowed_list.is_empty());
        assert_ne!(r.policy, "unknown");
        assert_eq!(sample(u32::MAX), None);
    }

    #[test]
    fn the_run_queue_delay_reads_back_for_this_thread_and_this_process() {
        // Busy for a while so that the scheduler has accounted something.
        let t = std::time::Instant::now();
        while t.elapsed().as_millis() < 20 {
            std::hint::spin_loop();
        }
        let own = run_delay_ns(0).expect("schedstats of this thread");
        let main = run_delay_ns(std::process::id() as i32).expect("schedstats of this process");
        let again = run_delay_ns(0).unwrap();
        assert!(again >= own, "cumulative: {again} < {own}");
        let _ = main;
        assert_eq!(run_delay_ns(i32::MAX), None, "no such process");
        let steal = steal_ns().expect("/proc/stat");
        assert!(steal_ns().unwrap() >= steal, "cumulative");
    }

    #[test]
    fn status_values_are_found_by_key() {
        let t = "Name:\tx\nVmLck:\t    12 kB\nCpus_allowed_list:\t0-1\nvoluntary_ctxt_switches:\t7\n";
        assert_eq!(status_u64(t, "VmLck"), Some(12));
        assert_eq!(status_value(t, "Cpus_allowed_list"), Some("0-1"));
        assert_eq!(status_u64(t, "voluntary_ctxt_switches"), Some(7));
        assert_eq!(status_u64(t, "nonvoluntary_ctxt_switches"), None);
    }
}
