//! Real-time settings of the loop processes: SCHED_FIFO priority, CPU
//! affinity, mlockall, timer slack and a CPU latency request. `sailtow
//! run`, `soak` and `bench` take them as flags and the orchestrator passes
//! them on; each plant and sail process applies them to itself at start,
//! before it starts any thread (threads inherit them), and where the
//! kernel refuses one it prints one warning line naming the setting and
//! the errno and goes on.
//! What was in force is read back from /proc by the orchestrator
//! ([`crate::procfs::realtime`]) and recorded in summary.json.

use clap::Args;
use serde::{Serialize, Serializer};

/// The timer slack every loop process sets when none is asked for [ns].
pub const DEFAULT_TIMER_SLACK_NS: u64 = 1;

/// The real-time settings asked for.
#[derive(Debug, Clone, Default, PartialEq, Eq, Args, Serialize)]
pub struct RtSettings {
    /// Run the plant and every sail process under SCHED_FIFO at this priority (1–99).
    #[arg(long, value_name = "P", value_parser = rt_priority, allow_negative_numbers = true)]
    pub rt_priority: Option<u8>,
    /// Pin the plant and every sail process to these CPUs: a list such as 0, 0-1 or 1,3.
    #[arg(long, value_name = "LIST", value_parser = cpu_list)]
    pub cpu_affinity: Option<CpuList>,
    /// Lock the memory of the plant and every sail process (mlockall MCL_CURRENT | MCL_FUTURE).
    #[arg(long)]
    pub mlockall: bool,
    /// Timer slack of the plant and every sail process [ns] (default: 1).
    #[arg(long, value_name = "N", value_parser = timer_slack_ns, allow_negative_numbers = true)]
    pub timer_slack_ns: Option<u64>,
    /// Hold a CPU latency request of N µs (/dev/cpu_dma_latency) in the plant and every sail process
    /// while they run: with 0, an idle CPU polls instead of entering an idle state it must be woken
    /// from (in a KVM guest whose haltpoll never polls, a halt and a VM exit), as cyclictest asks by
    /// default. It holds for the whole machine; needs root.
    #[arg(long, value_name = "N", value_parser = cpu_dma_latency_us, allow_negative_numbers = true)]
    pub cpu_dma_latency_us: Option<u32>,
}

/// The device through which a process asks the kernel to keep every
/// CPU's wake-up latency within a bound: the request holds while the
/// descriptor is open and the strictest open one wins.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// What [`CPU_DMA_LATENCY`] reads when no process holds a request [µs]
/// (the kernel's `PM_QOS_CPU_LATENCY_DEFAULT_VALUE`).
pub const NO_CPU_LATENCY_REQUEST_US: i64 = 2_000_000_000;

/// The largest CPU latency request `--cpu-dma-latency-us` takes [µs]: 1 s.
pub const MAX_CPU_DMA_LATENCY_US: u32 = 1_000_000;

/// Ask the kernel to keep every CPU's wake-up latency within `us` µs for
/// as long as this process lives: the descriptor of [`CPU_DMA_LATENCY`]
/// is left open on purpose, and the kernel drops the request when the
/// process exits, however it exits.
///
/// # Errors
/// The OS error of the open or the write (EACCES where not root).
pub fn hold_cpu_latency_us(us: u32) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::fd::IntoRawFd;
    let mut f = std::fs::OpenOptions::new().write(true).open(CPU_DMA_LATENCY)?;
    // The device takes the request as a native-endian 32-bit integer.
    f.write_all(&i32::try_from(us).unwrap_or(i32::MAX).to_ne_bytes())?;
    // Never closed: closing would drop the request.
    let _held = f.into_raw_fd();
    Ok(())
}

/// The strictest CPU latency request in force on this machine [µs]
/// ([`CPU_DMA_LATENCY`] read back; [`NO_CPU_LATENCY_REQUEST_US`] when
/// nobody asked), None where it cannot be read (not root).
#[must_use]
pub fn cpu_latency_target_us() -> Option<i64> {
    use std::io::Read;
    let mut b = [0u8; 4];
    std::fs::File::open(CPU_DMA_LATENCY).ok()?.read_exact(&mut b).ok()?;
    Some(i64::from(i32::from_ne_bytes(b)))
}

/// A set of CPUs, as given (`0-1,3`) and as numbers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CpuList {
    /// The CPUs, ascending, each once.
    pub cpus: Vec<usize>,
}

impl CpuList {
    /// The list in the kernel's notation (`0-1,3`).
    #[must_use]
    pub fn text(&self) -> String {
        format_cpu_list(&self.cpus)
    }
}

impl Serialize for CpuList {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.text())
    }
}

/// CPU numbers as ranges: `[0, 1, 3]` → `0-1,3`.
#[must_use]
pub fn format_cpu_list(cpus: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < cpus.len() {
        let mut j = k;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        parts.push(if j == k { cpus[k].to_string() } else { format!("{}-{}", cpus[k], cpus[j]) });
        k = j + 1;
    }
    parts.join(",")
}

/// Parse a CPU list (`0`, `0-1`, `1,3`, `0-1,3`) without checking the CPUs.
///
/// # Errors
/// A message saying what is wrong and what is allowed.
pub fn parse_cpu_list(s: &str) -> Result<Vec<usize>, String> {
    let bad = || format!("'{s}' is not a CPU list; expected CPU numbers and ranges such as 0, 0-1 or 1,3");
    let mut cpus = Vec::new();
    for part in s.trim().split(',') {
        let num = |x: &str| x.trim().parse::<usize>().map_err(|_| bad());
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(format!("'{s}': the range {a}-{b} runs backwards; write it as {b}-{a}"));
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(num(part)?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// The CPUs this process may run on (its affinity mask).
#[must_use]
pub fn usable_cpus() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is valid; sched_getaffinity fills it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: set is a valid cpu_set_t of the size passed.
    let rc = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return (0..std::thread::available_parallelism().map_or(1, std::num::NonZero::get)).collect();
    }
    // SAFETY: CPU_ISSET reads the set within its size.
    (0..libc::CPU_SETSIZE as usize).filter(|c| unsafe { libc::CPU_ISSET(*c, &set) }).collect()
}

/// Value parser of `--cpu-affinity`: a CPU list whose CPUs this process
/// may use.
///
/// # Errors
/// A message naming the value and the CPUs allowed.
pub fn cpu_list(s: &str) -> Result<CpuList, String> {
    let cpus = parse_cpu_list(s)?;
    let usable = usable_cpus();
    if let Some(c) = cpus.iter().find(|c| !usable.contains(c)) {
        return Err(format!(
            "CPU {c} is not available; this machine lets sailtow use CPUs {}",
            format_cpu_list(&usable)
        ));
    }
    Ok(CpuList { cpus })
}

/// Value parser of `--rt-priority`: a SCHED_FIFO priority, 1 ..= 99.
///
/// # Errors
/// A message naming the value and the range.
pub fn rt_priority(s: &str) -> Result<u8, String> {
    match s.trim().parse::<u8>() {
        Ok(p) if (1..=99).contains(&p) => Ok(p),
        _ => Err(format!("must be a SCHED_FIFO priority, a whole number from 1 to 99, got {s}")),
    }
}

/// Value parser of `--timer-slack-ns`: 1 ns ..= 1 s.
///
/// # Errors
/// A message naming the value and the range.
pub fn timer_slack_ns(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(n) if (1..=1_000_000_000).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number of ns from 1 to 1000000000, got {s}")),
    }
}

/// Value parser of `--cpu-dma-latency-us`: 0 µs ..= 1 s.
///
/// # Errors
/// A message naming the value and the range.
pub fn cpu_dma_latency_us(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if n <= MAX_CPU_DMA_LATENCY_US => Ok(n),
        _ => Err(format!("must be a whole number of µs from 0 to {MAX_CPU_DMA_LATENCY_US}, got {s}")),
    }
}

/// The symbolic name of an errno value.
#[must_use]
pub fn errno_name(e: i32) -> &'static str {
    match e {
        libc::EPERM => "EPERM",
        libc::EINVAL => "EINVAL",
        libc::ENOMEM => "ENOMEM",
        libc::EAGAIN => "EAGAIN",
        libc::ESRCH => "ESRCH",
        libc::EFAULT => "EFAULT",
        libc::EACCES => "EACCES",
        _ => "errno",
    }
}

fn os_error(call: &str) -> String {
    describe(call, &std::io::Error::last_os_error())
}

fn describe(call: &str, e: &std::io::Error) -> String {
    let code = e.raw_os_error().unwrap_or(0);
    let text = e.to_string();
    let desc = text.split(" (os error").next().unwrap_or(&text);
    format!("{call} failed with {} (errno {code}: {desc})", errno_name(code))
}

impl RtSettings {
    /// Whether any setting was asked for (the timer slack default aside).
    #[must_use]
    pub fn any(&self) -> bool {
        self.rt_priority.is_some()
            || self.cpu_affinity.is_some()
            || self.mlockall
            || self.timer_slack_ns.is_some()
            || self.cpu_dma_latency_us.is_some()
    }

    /// The flags that ask a plant or sail process for these settings.
    #[must_use]
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(p) = self.rt_priority {
            a.extend(["--rt-priority".to_string(), p.to_string()]);
        }
        if let Some(c) = &self.cpu_affinity {
            a.extend(["--cpu-affinity".to_string(), c.text()]);
        }
        if self.mlockall {
            a.push("--mlockall".into());
        }
        if let Some(n) = self.timer_slack_ns {
            a.extend(["--timer-slack-ns".to_string(), n.to_string()]);
        }
        if let Some(n) = self.cpu_dma_latency_us {
            a.extend(["--cpu-dma-latency-us".to_string(), n.to_string()]);
        }
        a
    }

    /// Apply the settings to the calling thread (the process's main thread
    /// before it starts others: they inherit them): timer slack (1 ns when
    /// none is asked for), CPU affinity, mlockall, the CPU latency request
    /// (held until the process exits), SCHED_FIFO. Each one the
    /// kernel refuses is printed as one warning line on standard error,
    /// prefixed by `who`, and returned; the others still apply.
    pub fn apply(&self, who: &str) -> Vec<String> {
        let mut warnings = Vec::new();
        let slack = self.timer_slack_ns.unwrap_or(DEFAULT_TIMER_SLACK_NS);
        if let Err(e) = crate::clock::set_timer_slack_ns(slack) {
            warnings
                .push(format!("--timer-slack-ns {slack} not applied: {}", describe("prctl(PR_SET_TIMERSLACK)", &e)));
        }
        if let Some(c) = &self.cpu_affinity {
            // SAFETY: an all-zero cpu_set_t is valid; CPU_SET writes within it.
            let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
            for cpu in &c.cpus {
                // SAFETY: the CPU numbers were checked against the usable set (< CPU_SETSIZE).
                unsafe { libc::CPU_SET(*cpu, &mut set) };
            }
            // SAFETY: set is a valid cpu_set_t of the size passed.
            if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
                warnings.push(format!("--cpu-affinity {} not applied: {}", c.text(), os_error("sched_setaffinity")));
            }
        }
        // SAFETY: mlockall takes flags.
        if self.mlockall && unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(format!("--mlockall not applied: {}", os_error("mlockall(MCL_CURRENT | MCL_FUTURE)")));
        }
        if let Some(us) = self.cpu_dma_latency_us
            && let Err(e) = hold_cpu_latency_us(us)
        {
            warnings.push(format!(
                "--cpu-dma-latency-us {us} not applied: {}",
                describe(&format!("writing {us} to {CPU_DMA_LATENCY}"), &e)
            ));
        }
        if let Some(p) = self.rt_priority {
            let param = libc::sched_param { sched_priority: i32::from(p) };
            // SAFETY: param is a valid sched_param; pid 0 is the calling thread.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
                warnings.push(format!("--rt-priority {p} not applied: {}", os_error("sched_setscheduler(SCHED_FIFO)")));
            }
        }
        for w in &warnings {
            eprintln!("{who}: warning: {w}");
        }
        warnings
    }
}

/// Make the calling thread a background one (SCHED_IDLE): it runs only when
/// a CPU has nothing else to do, so a writer thread's bursts (compressing
/// the interval log once a second) never delay the tick thread or a sail.
/// A thread may always lower itself to SCHED_IDLE, from SCHED_FIFO too.
///
/// # Errors
/// The OS error of sched_setscheduler.
pub fn background_thread() -> std::io::Result<()> {
    set_thread_policy(libc::SCHED_IDLE)
}

/// Put the calling thread under `policy` at priority 0 (a policy that is
/// not real-time).
fn set_thread_policy(policy: libc::c_int) -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: param is a valid sched_param; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, policy, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Make the calling thread an ordinary time-shared one (SCHED_OTHER, at
/// the nice value it has), out of a real-time policy it inherited.
///
/// # Errors
/// The OS error of sched_setscheduler.
pub fn time_shared_thread() -> std::io::Result<()> {
    set_thread_policy(libc::SCHED_OTHER)
}

/// How the plant's writer threads (the interval log, the tick log) are
/// scheduled: by the loop's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterClass {
    /// Realtime: [`background_thread`]. The CPUs have idle time between
    /// ticks, where a writer runs, and any tick thread preempts it at once.
    Background,
    /// Lockstep: [`time_shared_thread`]. The loop keeps every CPU busy, so
    /// a SCHED_IDLE writer woken by its work (once a report period) stays
    /// queued and starved, at a weight of 3 against the tick threads'
    /// 1024, and that changes how the scheduler hands the CPU over between
    /// them. Measured on the 2-CPU KVM guest with everything on one CPU
    /// (`perf stat -e sched:sched_wakeup`, 50000 ticks, 3 runs each way
    /// interleaved, at d094790 against its parent): one sail process, 1.82
    /// to 1.98 wake-ups per tick with SCHED_IDLE writers and 1.06 to 1.07
    /// time-shared (the plant and the sail preempt each other at the
    /// hand-over, as the library floor's processes do, instead of each
    /// sleeping and being woken); a process per sail, 7.8 to 7.9 against
    /// 6.8, and 6 to 16 % more ticks/s. On both CPUs the ticks/s did not
    /// change beyond the noise. A lockstep tick has no deadline for a
    /// writer's burst to delay.
    TimeShared,
}

impl WriterClass {
    /// Apply it to the calling thread (a refusal only costs timing).
    pub fn apply(self) {
        let _ = match self {
            Self::Background => background_thread(),
            Self::TimeShared => time_shared_thread(),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_background_thread_is_sched_idle_and_the_others_keep_their_policy() {
        // SAFETY: sched_getscheduler(0) reads the calling thread's policy.
        let before = unsafe { libc::sched_getscheduler(0) };
        let inside = std::thread::spawn(|| {
            background_thread().unwrap();
            // SAFETY: as above.
            unsafe { libc::sched_getscheduler(0) }
        })
        .join()
        .unwrap();
        assert_eq!(inside, libc::SCHED_IDLE);
        // SAFETY: as above.
        assert_eq!(unsafe { libc::sched_getscheduler(0) }, before);
    }

    #[test]
    fn a_lockstep_writer_is_time_shared_whatever_it_inherited_and_a_realtime_one_idle() {
        let policy_after = |from: libc::c_int, class: WriterClass| {
            std::thread::spawn(move || {
                let param = libc::sched_param { sched_priority: 0 };
                // SAFETY: a valid sched_param for the calling thread; any
                // thread may take SCHED_BATCH.
                assert_eq!(unsafe { libc::sched_setscheduler(0, from, &param) }, 0);
                class.apply();
                // SAFETY: reads the calling thread's policy.
                unsafe { libc::sched_getscheduler(0) }
            })
            .join()
            .unwrap()
        };
        assert_eq!(policy_after(libc::SCHED_BATCH, WriterClass::TimeShared), libc::SCHED_OTHER);
        assert_eq!(policy_after(libc::SCHED_OTHER, WriterClass::TimeShared), libc::SCHED_OTHER);
        assert_eq!(policy_after(libc::SCHED_OTHER, WriterClass::Background), libc::SCHED_IDLE);
    }

    #[test]
    fn cpu_lists_parse_and_print_in_the_kernels_notation() {
        assert_eq!(parse_cpu_list("0").unwrap(), vec![0]);
        assert_eq!(parse_cpu_list("0-1").unwrap(), vec![0, 1]);
        assert_eq!(parse_cpu_list("3,1").unwrap(), vec![1, 3]);
        assert_eq!(parse_cpu_list("0-2,2,5").unwrap(), vec![0, 1, 2, 5]);
        assert_eq!(format_cpu_list(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        for bad in ["", "x", "1-", "-1", "2-1", "1,,2", "1.5"] {
            assert!(parse_cpu_list(bad).is_err(), "{bad:?}");
        }
        assert!(parse_cpu_list("2-1").unwrap_err().contains("backwards"));
    }

    #[test]
    fn cpu_affinity_is_checked_against_the_usable_cpus() {
        let usable = usable_cpus();
        assert!(!usable.is_empty());
        assert_eq!(cpu_list(&usable[0].to_string()).unwrap().cpus, vec![usable[0]]);
        let e = cpu_list("99999").unwrap_err();
        assert!(e.contains("CPU 99999 is not available") && e.contains(&format_cpu_list(&usable)), "{e}");
    }

    #[test]
    fn priorities_and_slack_have_ranges() {
        assert_eq!(rt_priority("1"), Ok(1));
        assert_eq!(rt_priority("99"), Ok(99));
        for bad in ["0", "100", "-1", "x"] {
            assert!(rt_priority(bad).unwrap_err().contains("1 to 99"), "{bad}");
        }
        assert_eq!(timer_slack_ns("50000"), Ok(50_000));
        assert!(timer_slack_ns("0").is_err());
        assert_eq!(cpu_dma_latency_us("0"), Ok(0));
        assert_eq!(cpu_dma_latency_us("1000000"), Ok(1_000_000));
        for bad in ["-1", "1000001", "x", "0.5"] {
            assert!(cpu_dma_latency_us(bad).unwrap_err().contains("from 0 to 1000000"), "{bad}");
        }
    }

    #[test]
    fn settings_become_the_processes_flags() {
        let s = RtSettings {
            rt_priority: Some(5),
            cpu_affinity: Some(CpuList { cpus: vec![0, 1] }),
            mlockall: true,
            timer_slack_ns: Some(1000),
            cpu_dma_latency_us: Some(0),
        };
        assert_eq!(
            s.to_args(),
            [
                "--rt-priority",
                "5",
                "--cpu-affinity",
                "0-1",
                "--mlockall",
                "--timer-slack-ns",
                "1000",
                "--cpu-dma-latency-us",
                "0"
            ]
        );
        let only_latency = RtSettings { cpu_dma_latency_us: Some(0), ..RtSettings::default() };
        assert!(only_latency.any());
        assert!(RtSettings::default().to_args().is_empty());
        assert!(!RtSettings::default().any() && s.any());
        let j = serde_json::to_value(&s).unwrap();
        assert_eq!(j["cpu_affinity"], "0-1");
    }
}
