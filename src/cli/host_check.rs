//! `sailtow host-check`: what this machine offers a real-time loop, and what
//! it means for the figures.

use clap::Args;
use serde::Serialize;

/// Flags of `sailtow host-check`.
#[derive(Debug, Clone, Args)]
pub struct HostCheckArgs {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct HostCheck {
    kernel: String,
    kernel_version: String,
    preempt_model: String,
    cpus_online: usize,
    cpus_usable: usize,
    isolated_cpus: String,
    frequency_governor: Option<String>,
    clocksource: String,
    timer_slack_ns: u64,
    rtprio_limit_soft: Option<u64>,
    rtprio_limit_hard: Option<u64>,
    sched_rt_runtime_us: Option<i64>,
    memlock_limit_bytes: Option<u64>,
    dev_shm_size_bytes: Option<u64>,
    dev_shm_free_bytes: Option<u64>,
    /// Kernel threads of DAMON (data access monitoring) that are running.
    kdamonds_running: usize,
    /// The hypervisor this machine is a guest of, by its CPUID signature
    /// ("KVM", "Microsoft Hv", ...; None: the CPU does not say it is
    /// virtual, /proc/cpuinfo's `hypervisor` flag).
    hypervisor: Option<String>,
    /// The cpuidle driver (`haltpoll` in a KVM guest that uses it; None
    /// or `none`: the kernel's default idle, HLT on x86).
    cpuidle_driver: Option<String>,
    /// How long an idle vCPU polls before it halts, with the haltpoll
    /// driver (`haltpoll.guest_halt_poll_ns`) [ns].
    guest_halt_poll_ns: Option<u64>,
    /// The strictest CPU latency request in force [µs] (/dev/cpu_dma_latency
    /// read back; [`crate::rt::NO_CPU_LATENCY_REQUEST_US`]: none); None
    /// where it cannot be read.
    cpu_latency_target_us: Option<i64>,
    notes: Vec<String>,
}

/// How many `kdamond.*` kernel threads run (DAMON, data access
/// monitoring, which some VMs run for memory reclaim).
fn kdamonds_running() -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else { return 0 };
    dir.filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().bytes().all(|b| b.is_ascii_digit()))
        .filter_map(|e| std::fs::read_to_string(e.path().join("comm")).ok())
        .filter(|c| c.starts_with("kdamond"))
        .count()
}

/// The hypervisor's name when the CPU says it is virtual (the
/// `hypervisor` flag of /proc/cpuinfo): CPUID leaf 0x4000_0000's vendor
/// signature, trimmed ("KVM", "Microsoft Hv", "VMwareVMware"), or
/// "unnamed" when it gives none.
fn hypervisor() -> Option<String> {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let flagged =
        cpuinfo.lines().filter(|l| l.starts_with("flags")).any(|l| l.split_whitespace().any(|f| f == "hypervisor"));
    if !flagged {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: CPUID exists on every x86_64 CPU; leaf 0x4000_0000 is
        // the hypervisor range, which a guest's CPU answers.
        #[allow(unused_unsafe)]
        let r = unsafe { std::arch::x86_64::__cpuid(0x4000_0000) };
        let bytes: Vec<u8> = [r.ebx, r.ecx, r.edx].iter().flat_map(|w| w.to_le_bytes()).collect();
        let name = String::from_utf8_lossy(&bytes).trim_matches(|c: char| c == '\0' || c.is_whitespace()).to_string();
        // KVM's signature is "KVMKVMKVM\0\0\0".
        let name = if name.starts_with("KVMKVMKVM") { "KVM".to_string() } else { name };
        if !name.is_empty() && name.chars().all(|c| c.is_ascii_graphic() || c == ' ') {
            return Some(name);
        }
    }
    Some("unnamed".into())
}

fn read(p: &str) -> Option<String> {
    std::fs::read_to_string(p).ok().map(|s| s.trim().to_string())
}

fn rlimit(res: libc::__rlimit_resource_t) -> (Option<u64>, Option<u64>) {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit fills the struct.
    if unsafe { libc::getrlimit(res, &mut r) } != 0 {
        return (None, None);
    }
    let f = |v: libc::rlim_t| if v == libc::RLIM_INFINITY { u64::MAX } else { v };
    (Some(f(r.rlim_cur)), Some(f(r.rlim_max)))
}

fn statvfs(path: &str) -> (Option<u64>, Option<u64>) {
    let c = std::ffi::CString::new(path).expect("no NUL");
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: valid C string and struct.
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return (None, None);
    }
    (Some(s.f_blocks * s.f_frsize), Some(s.f_bavail * s.f_frsize))
}

/// Run `sailtow host-check`.
///
/// # Errors
/// When JSON cannot be written.
pub fn run(a: &HostCheckArgs) -> anyhow::Result<()> {
    let mut h = gather();
    h.notes = notes(&h);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&h)?);
        return Ok(());
    }
    print(&h);
    Ok(())
}

/// What this machine says about itself (no notes yet).
fn gather() -> HostCheck {
    let version = read("/proc/sys/kernel/version").unwrap_or_default();
    let preempt = read("/sys/kernel/realtime")
        .filter(|v| v == "1")
        .map(|_| "PREEMPT_RT".to_string())
        .or_else(|| {
            ["PREEMPT_RT", "PREEMPT_DYNAMIC", "PREEMPT"].iter().find(|m| version.contains(*m)).map(|m| (*m).to_string())
        })
        .unwrap_or_else(|| "none (voluntary)".into());
    let online = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let (rt_soft, rt_hard) = rlimit(libc::RLIMIT_RTPRIO);
    let (_, memlock) = rlimit(libc::RLIMIT_MEMLOCK);
    let (shm_size, shm_free) = statvfs("/dev/shm");
    HostCheck {
        kernel: read("/proc/sys/kernel/osrelease").unwrap_or_default(),
        kernel_version: version,
        preempt_model: preempt,
        cpus_online: read("/sys/devices/system/cpu/online").map_or(online, |s| count_cpus(&s)),
        cpus_usable: online,
        isolated_cpus: read("/sys/devices/system/cpu/isolated").unwrap_or_default(),
        frequency_governor: read("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor"),
        clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource").unwrap_or_default(),
        // SAFETY: PR_GET_TIMERSLACK takes no pointer.
        timer_slack_ns: unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) } as u64,
        rtprio_limit_soft: rt_soft,
        rtprio_limit_hard: rt_hard,
        sched_rt_runtime_us: read("/proc/sys/kernel/sched_rt_runtime_us").and_then(|s| s.parse().ok()),
        memlock_limit_bytes: memlock,
        dev_shm_size_bytes: shm_size,
        dev_shm_free_bytes: shm_free,
        kdamonds_running: kdamonds_running(),
        hypervisor: hypervisor(),
        cpuidle_driver: read("/sys/devices/system/cpu/cpuidle/current_driver"),
        guest_halt_poll_ns: read("/sys/module/haltpoll/parameters/guest_halt_poll_ns").and_then(|s| s.parse().ok()),
        cpu_latency_target_us: crate::rt::cpu_latency_target_us(),
        notes: Vec::new(),
    }
}

/// What the facts mean for the figures, one note each.
fn notes(h: &HostCheck) -> Vec<String> {
    let mut notes = Vec::new();
    let n = &mut notes;
    if h.preempt_model != "PREEMPT_RT" {
        n.push(format!("kernel preemption {}: expect wake-up tails of hundreds of µs to ms; `sailtow bench` measures this machine's timer floor", h.preempt_model));
    }
    if h.cpus_usable <= 2 {
        n.push(format!("{} CPUs for 1 plant + N sail processes: their wake-ups serialize; `loop.sail_processes = \"one\"` wakes 2 processes per tick instead of N + 1", h.cpus_usable));
    }
    if h.isolated_cpus.is_empty() {
        n.push(
            "no isolated CPUs: other load shares the cores; compare figures only within one `sailtow bench` run".into(),
        );
    }
    match h.frequency_governor.as_deref() {
        None => n.push(match &h.hypervisor {
            Some(hv) => format!("frequency governor not visible (a {hv} guest): clock speed may vary under you"),
            None => "frequency governor not visible: clock speed may vary under you".into(),
        }),
        Some("performance") => {}
        Some(g) => n.push(format!("frequency governor '{g}': set 'performance' for steady latencies")),
    }
    if h.clocksource != "tsc" && !h.clocksource.is_empty() {
        n.push(format!("clocksource '{}': CLOCK_MONOTONIC reads may cost µs; 'tsc' is best", h.clocksource));
    }
    if h.timer_slack_ns > 1000 {
        n.push(format!("timer slack {} ns: sailtow's processes set 1 ns for themselves", h.timer_slack_ns));
    }
    // SAFETY: geteuid has no arguments.
    if unsafe { libc::geteuid() } == 0 {
        n.push("running as root: SCHED_FIFO and mlockall are allowed (CAP_SYS_NICE, CAP_IPC_LOCK)".into());
    } else if h.rtprio_limit_hard.unwrap_or(0) == 0 {
        n.push("RLIMIT_RTPRIO is 0: SCHED_FIFO needs root or a limits.conf entry".into());
    }
    if h.kdamonds_running > 0 {
        n.push(format!(
            "{} DAMON kdamond thread(s) running: a kernel thread that wakes periodically and takes a CPU for a while, which can make ticks late; as root, `echo off > /sys/kernel/mm/damon/admin/kdamonds/0/state` for the run (`on` after)",
            h.kdamonds_running
        ));
    }
    if h.cpuidle_driver.as_deref() == Some("haltpoll") {
        match h.guest_halt_poll_ns {
            Some(0) if h.cpu_latency_target_us == Some(0) => n.push(
                "cpuidle haltpoll with guest_halt_poll_ns 0, and a CPU latency request of 0 µs in force: an idle vCPU polls instead of halting while the request is held".into(),
            ),
            Some(0) => n.push(
                "cpuidle haltpoll with guest_halt_poll_ns 0 (a KVM guest that never polls): an idle vCPU halts at once, so waking a process on the other CPU is a VM exit and a wake-up by the host, which a lockstep tick pays at every hand-over that crosses CPUs (BENCHMARKS.md, \"Where a tick's time goes\"); as root, `--cpu-dma-latency-us 0` makes idle CPUs poll instead for the run (and keeps both CPUs busy)"
                    .into(),
            ),
            Some(ns) => n.push(format!(
                "cpuidle haltpoll: an idle vCPU polls up to {ns} ns before it halts; a wake-up within that window avoids a VM exit"
            )),
            None => {}
        }
    } else if let Some(hv) = &h.hypervisor
        && matches!(h.cpuidle_driver.as_deref(), None | Some("none"))
    {
        n.push(format!(
            "no cpuidle driver in a {hv} guest: an idle CPU runs the kernel's default idle (HLT on x86), which leaves the guest for the hypervisor at once, so how soon a process woken on the other CPU runs is the host's (its halt polling), which this guest can neither see nor set; a lockstep tick pays it at every hand-over that crosses CPUs, and `sailtow bench --cpu-affinity 1` measures the loop without it"
        ));
    }
    if h.dev_shm_free_bytes.is_some_and(|f| f < 16 << 20) {
        n.push("less than 16 MiB free in /dev/shm: iceoryx2 services may fail to be created".into());
    }
    notes
}

/// The facts and the notes, as text.
fn print(h: &HostCheck) {
    println!("host-check");
    println!("  kernel               {} ({})", h.kernel, h.preempt_model);
    println!(
        "  CPUs                 {} online, {} usable, isolated: {}",
        h.cpus_online,
        h.cpus_usable,
        if h.isolated_cpus.is_empty() { "none" } else { &h.isolated_cpus }
    );
    println!("  frequency governor   {}", h.frequency_governor.as_deref().unwrap_or("not visible"));
    println!("  clocksource          {}", h.clocksource);
    println!("  timer slack          {} ns", h.timer_slack_ns);
    let lim = |v: Option<u64>| v.map_or("?".into(), |x| if x == u64::MAX { "unlimited".into() } else { x.to_string() });
    println!(
        "  RT priority limit    soft {} hard {}; sched_rt_runtime_us {}",
        lim(h.rtprio_limit_soft),
        lim(h.rtprio_limit_hard),
        h.sched_rt_runtime_us.map_or("?".into(), |v| v.to_string())
    );
    println!("  memlock limit        {}", lim(h.memlock_limit_bytes));
    println!(
        "  /dev/shm             {} MiB, {} MiB free",
        h.dev_shm_size_bytes.unwrap_or(0) >> 20,
        h.dev_shm_free_bytes.unwrap_or(0) >> 20
    );
    println!("  memory monitoring    {} kdamond thread(s) running", h.kdamonds_running);
    println!(
        "  virtualization       {}",
        h.hypervisor.as_ref().map_or("none the CPU reports".to_string(), |hv| format!("a {hv} guest"))
    );
    match (&h.cpuidle_driver, h.guest_halt_poll_ns) {
        (Some(d), Some(ns)) if d == "haltpoll" => println!("  CPU idle             {d} (guest_halt_poll_ns {ns})"),
        (Some(d), _) => println!("  CPU idle             {d}"),
        (None, _) => println!("  CPU idle             not visible"),
    }
    match h.cpu_latency_target_us {
        Some(us) if us >= crate::rt::NO_CPU_LATENCY_REQUEST_US => {
            println!("  CPU latency target   none requested ({us} µs)")
        }
        Some(us) => println!("  CPU latency target   {us} µs (/dev/cpu_dma_latency, held by some process)"),
        None => println!("  CPU latency target   not readable (/dev/cpu_dma_latency needs root)"),
    }
    println!("what it means:");
    for note in &h.notes {
        println!("  - {note}");
    }
}

fn count_cpus(list: &str) -> usize {
    list.split(',')
        .map(|r| match r.split_once('-') {
            Some((a, b)) => b.parse::<usize>().unwrap_or(0).saturating_sub(a.parse().unwrap_or(0)) + 1,
            None => usize::from(!r.is_empty()),
        })
        .sum()
}
