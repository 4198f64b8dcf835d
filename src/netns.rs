//! Two real hosts on one machine: a "plant" host and a "sail" host, each a
//! network namespace with a private mount namespace, joined by a veth pair
//! (for the tests and for measurements across a real network stack).
//!
//! [`TwoHosts::create`] makes, for each host:
//!
//! - a **network namespace** (`ip netns add`), named
//!   `sailtow-<pid>-<start>-<n>-<tag>-<host>` after this process (its pid
//!   and its start time in clock ticks since boot, so a reused pid is not
//!   taken for this one), a counter and the caller's tag: parallel tests
//!   and parallel test binaries never collide. Its loopback is up; its end
//!   of the veth pair ([`PLANT_IF`], [`SAIL_IF`]) is up with
//!   [`PLANT_ADDR`] or [`SAIL_ADDR`] (link-local, /30). The pair is created
//!   with each end already inside its namespace, so neither name ever
//!   appears on the real host, and every pair can use the same names and
//!   the same addresses: they exist only inside the namespaces;
//! - a **mount namespace** (private propagation) in which `/dev/shm` and
//!   `/tmp` are fresh tmpfs mounts, so nothing passes between the hosts,
//!   or between a host and the real host, through shared memory or /tmp
//!   (iceoryx2 keeps its node and service files under /tmp/iceoryx2 and its
//!   segments in /dev/shm). The `keep` paths stay visible at the same
//!   paths: one under /tmp (a repository cloned to /tmp/…, its target dir)
//!   is bound to a staging point on the new /dev/shm before the new /tmp is
//!   mounted, then moved back to its own path inside it. Paths elsewhere
//!   are visible anyway.
//!
//! The mount namespace is made once per host, by a short-lived shell that
//! is moved into the network namespace, unshares its mount namespace and
//! mounts the tmpfs; this process then opens `/proc/<shell>/ns/mnt` and
//! holds that file descriptor (and one on the network namespace) for the
//! life of the [`TwoHosts`]: an open namespace file keeps the namespace and
//! its mounts alive without a process in it. [`TwoHosts::command`] returns
//! a `Command` whose child joins both namespaces (`setns(2)` between fork
//! and exec), so every process started on one host shares that host's
//! /dev/shm and /tmp: two iceoryx2 processes on one host talk; across the
//! hosts only the veth connects them.
//!
//! [`TwoHosts::remove`] (and `Drop`) kills every process left in either
//! host, closes the namespace files (the private mounts die with their
//! namespace) and deletes the network namespaces, which takes the veth
//! pair with them. A test process that crashes leaves its namespaces
//! behind, but nothing holds the mount namespaces any more, and the next
//! [`TwoHosts::create`] of any process removes the network namespaces of
//! this naming scheme whose process is gone ([`remove_stale`]).
//!
//! Needs root (`CAP_SYS_ADMIN`), `ip` (iproute2), `sh` and `mount`; no
//! netem, no bridge, no sysfs remount (`/sys/class/net` inside shows the
//! real host's interfaces; `ip` inside shows the host's own).
//!
//! ```no_run
//! use sailtow::netns::{Host, TwoHosts};
//! use std::path::{Path, PathBuf};
//! let keep = [PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target")];
//! let hosts = TwoHosts::create("doc", &keep)?;
//! let out = hosts
//!     .command(Host::Sail, Path::new("sh"))
//!     .args(["-c", &format!("echo > /dev/tcp/{}/9 || true", hosts.plant_addr())])
//!     .output()?;
//! hosts.remove()?;
//! # let _ = out;
//! # Ok::<(), anyhow::Error>(())
//! ```

use anyhow::{Context, Result, bail, ensure};
use std::io::{BufRead, BufReader, Read};
use std::net::Ipv4Addr;
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::fs::MetadataExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

/// The plant host's address on the veth (a /30 with [`SAIL_ADDR`]).
pub const PLANT_ADDR: Ipv4Addr = Ipv4Addr::new(169, 254, 77, 1);
/// The sail host's address on the veth.
pub const SAIL_ADDR: Ipv4Addr = Ipv4Addr::new(169, 254, 77, 2);
/// The prefix length of both addresses.
pub const PREFIX_LEN: u8 = 30;
/// The plant host's end of the veth pair (inside its namespace only).
pub const PLANT_IF: &str = "veth-plant";
/// The sail host's end of the veth pair (inside its namespace only).
pub const SAIL_IF: &str = "veth-sail";

/// Where `ip netns` keeps its namespaces.
const NETNS_DIR: &str = "/run/netns";
/// The first part of every namespace name of this module.
const NAME_PREFIX: &str = "sailtow-";
/// How long [`TwoHosts::remove`] waits for killed processes to leave.
const KILL_WAIT: Duration = Duration::from_secs(5);

/// One of the two hosts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Host {
    /// The plant's host: [`PLANT_ADDR`] on [`PLANT_IF`].
    Plant,
    /// The sails' host: [`SAIL_ADDR`] on [`SAIL_IF`].
    Sail,
}

impl Host {
    /// `plant` or `sail` (the last part of the namespace's name).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Sail => "sail",
        }
    }

    /// The host's address on the veth.
    #[must_use]
    pub fn addr(self) -> Ipv4Addr {
        match self {
            Self::Plant => PLANT_ADDR,
            Self::Sail => SAIL_ADDR,
        }
    }

    /// The host's end of the veth pair.
    #[must_use]
    pub fn interface(self) -> &'static str {
        match self {
            Self::Plant => PLANT_IF,
            Self::Sail => SAIL_IF,
        }
    }
}

/// One host's namespaces, held open.
#[derive(Debug)]
struct Namespaces {
    net: Arc<OwnedFd>,
    mnt: Arc<OwnedFd>,
}

/// Two hosts (network and mount namespaces) joined by a veth pair; see the
/// module documentation. Everything goes when it is dropped or removed.
#[derive(Debug)]
pub struct TwoHosts {
    /// The network namespaces' names, plant then sail (kept after the
    /// namespace files are closed, for the removal).
    names: [String; 2],
    /// Plant then sail; `None` once removed (or, during `create`, not yet
    /// made).
    hosts: [Option<Namespaces>; 2],
}

impl TwoHosts {
    /// Make the two hosts for `tag` (a few letters naming the caller: it
    /// goes into the namespaces' names after this process's pid) with the
    /// `keep` paths (existing files or folders, typically the target dir
    /// with the binaries, a run-output folder and the scenario files)
    /// visible inside at the same paths. Removes stale namespaces of dead
    /// processes first ([`remove_stale`]).
    ///
    /// # Errors
    /// Not root; a `keep` path that does not exist, is /tmp itself or lies
    /// in /dev/shm; `ip` or `mount` failed (with its stderr). What was made
    /// before the failure is removed.
    pub fn create(tag: &str, keep: &[PathBuf]) -> Result<Self> {
        // SAFETY: geteuid has no preconditions.
        let euid = unsafe { libc::geteuid() };
        if euid != 0 {
            bail!(
                "two hosts (network and mount namespaces) need root: this process runs as uid {euid}; \
                 run the tests or the bench as root"
            );
        }
        let keep = keep_paths(keep)?;
        let _ = remove_stale();
        let names = names_for(tag)?;
        let mut me = Self { names: names.clone(), hosts: [None, None] };
        // On an error `me` is dropped: what was made so far is removed.
        for name in &names {
            ip(&["netns", "add", name])?;
        }
        let (p, s) = (&names[0], &names[1]);
        ip(&["link", "add", PLANT_IF, "netns", p, "type", "veth", "peer", "name", SAIL_IF, "netns", s])?;
        for (name, host) in names.iter().zip([Host::Plant, Host::Sail]) {
            let addr = format!("{}/{PREFIX_LEN}", host.addr());
            ip(&["-n", name, "addr", "add", &addr, "dev", host.interface()])?;
            ip(&["-n", name, "link", "set", "lo", "up"])?;
            ip(&["-n", name, "link", "set", host.interface(), "up"])?;
        }
        for (i, name) in names.iter().enumerate() {
            let path = Path::new(NETNS_DIR).join(name);
            let net = Arc::new(open_ns(&path)?);
            let mnt = Arc::new(private_mounts(&net, &keep).with_context(|| format!("the mounts of {name}"))?);
            me.hosts[i] = Some(Namespaces { net, mnt });
        }
        Ok(me)
    }

    /// The plant host's address ([`PLANT_ADDR`]).
    #[must_use]
    pub fn plant_addr(&self) -> Ipv4Addr {
        PLANT_ADDR
    }

    /// The sail host's address ([`SAIL_ADDR`]).
    #[must_use]
    pub fn sail_addr(&self) -> Ipv4Addr {
        SAIL_ADDR
    }

    /// The name of `host`'s network namespace (for `ip netns exec` while
    /// debugging).
    #[must_use]
    pub fn netns_name(&self, host: Host) -> &str {
        &self.names[index(host)]
    }

    /// A command that runs `program` on `host`: in its network namespace
    /// and its mount namespace (private /dev/shm and /tmp, the `keep`
    /// paths), entered between fork and exec. A program without a `/` is
    /// looked up in `PATH` inside the host. The working directory is the
    /// one the command is given (or this process's) when that path exists
    /// inside the host, else `/`. Arguments, environment and stdio are
    /// the caller's to set as for any `Command`.
    ///
    /// The command does not keep the host alive: spawned after
    /// [`Self::remove`] (or drop), it fails with ESRCH.
    #[must_use]
    pub fn command(&self, host: Host, program: &Path) -> Command {
        let mut c = Command::new(program);
        let (net, mnt) = match &self.hosts[index(host)] {
            Some(ns) => (Arc::downgrade(&ns.net), Arc::downgrade(&ns.mnt)),
            None => (Weak::new(), Weak::new()),
        };
        // SAFETY: the closure only makes async-signal-safe system calls
        // (getcwd, setns, chdir) on a stack buffer and on file descriptors
        // that were open at fork; Weak::upgrade is atomics on memory the
        // child owns.
        unsafe {
            c.pre_exec(move || enter(&net, &mnt));
        }
        c
    }

    /// The processes in `host` now (its network or its mount namespace).
    #[must_use]
    pub fn pids(&self, host: Host) -> Vec<u32> {
        let Some(ns) = &self.hosts[index(host)] else { return Vec::new() };
        let mut keys = Vec::new();
        keys.extend(ns_key_fd(&ns.net).map(|k| ("net", k)));
        keys.extend(ns_key_fd(&ns.mnt).map(|k| ("mnt", k)));
        pids_in(&keys)
    }

    /// Kill every process left in the hosts, close the namespaces and
    /// delete them (with the veth pair). Drop does the same and ignores
    /// the errors.
    ///
    /// # Errors
    /// A process that did not go within 5 s of SIGKILL, or `ip netns del`
    /// failed; everything else is still removed.
    pub fn remove(mut self) -> Result<()> {
        self.teardown()
    }

    fn teardown(&mut self) -> Result<()> {
        let mut problems = Vec::new();
        for i in 0..2 {
            let name = self.names[i].clone();
            let path = Path::new(NETNS_DIR).join(&name);
            if !path.exists() && self.hosts[i].is_none() {
                continue;
            }
            let mut keys = Vec::new();
            if let Some(ns) = self.hosts[i].take() {
                keys.extend(ns_key_fd(&ns.net).map(|k| ("net", k)));
                keys.extend(ns_key_fd(&ns.mnt).map(|k| ("mnt", k)));
            } else if let Some(k) = ns_key_path(&path) {
                keys.push(("net", k));
            }
            if let Err(e) = kill_all(&keys) {
                problems.push(format!("{name}: {e:#}"));
            }
            if path.exists()
                && let Err(e) = ip(&["netns", "del", &name])
            {
                problems.push(format!("{e:#}"));
            }
        }
        ensure!(problems.is_empty(), "removing the two hosts: {}", problems.join("; "));
        Ok(())
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        let _ = self.teardown();
    }
}

fn index(host: Host) -> usize {
    match host {
        Host::Plant => 0,
        Host::Sail => 1,
    }
}

/// In the child, between fork and exec: join the host's network and mount
/// namespaces, and go back to the working directory's path inside.
fn enter(net: &Weak<OwnedFd>, mnt: &Weak<OwnedFd>) -> std::io::Result<()> {
    let (Some(net), Some(mnt)) = (net.upgrade(), mnt.upgrade()) else {
        return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
    };
    let mut cwd = [0u8; 4096];
    // SAFETY: the buffer is as long as we say; the descriptors are open
    // (held by `net` and `mnt`).
    unsafe {
        let have_cwd = !libc::getcwd(cwd.as_mut_ptr().cast(), cwd.len()).is_null();
        if libc::setns(net.as_raw_fd(), libc::CLONE_NEWNET) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::setns(mnt.as_raw_fd(), libc::CLONE_NEWNS) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        // setns(CLONE_NEWNS) puts the root and the working directory at the
        // namespace's root.
        if !have_cwd || libc::chdir(cwd.as_ptr().cast()) != 0 {
            libc::chdir(c"/".as_ptr());
        }
    }
    Ok(())
}

/// The script that makes a host's mounts, run by `sh` in a fresh mount
/// namespace with private propagation. Arguments: pairs of (what to show,
/// where inside /tmp), see [`Keep`]. It prints `ready` when done and waits
/// for its stdin to close.
const MOUNT_SCRIPT: &str = r#"set -eu
mount -t tmpfs -o mode=1777 sailtow-shm /dev/shm
i=0; src=
for a in "$@"; do
  if [ -z "$src" ]; then src=$a; continue; fi
  i=$((i+1)); s=/dev/shm/.sailtow-keep-$i
  if [ -d "$src" ]; then mkdir "$s"; else : > "$s"; fi
  mount --rbind "$src" "$s"
  src=
done
mount -t tmpfs -o mode=1777 sailtow-tmp /tmp
i=0; src=
for a in "$@"; do
  if [ -z "$src" ]; then src=$a; continue; fi
  i=$((i+1)); s=/dev/shm/.sailtow-keep-$i
  if [ -d "$s" ]; then mkdir -p "$a"; else mkdir -p "$(dirname "$a")"; : > "$a"; fi
  mount --move "$s" "$a"
  if [ -d "$s" ]; then rmdir "$s"; else rm -f "$s"; fi
  src=
done
echo ready
read -r _ || true
"#;

/// Make a host's mount namespace from the network namespace `net`: run
/// [`MOUNT_SCRIPT`] in it, and open its mount namespace before it exits.
fn private_mounts(net: &Arc<OwnedFd>, keep: &[Keep]) -> Result<OwnedFd> {
    let mut c = Command::new("sh");
    c.arg("-c").arg(MOUNT_SCRIPT).arg("sh");
    for k in keep.iter().filter(|k| k.at.starts_with("/tmp")) {
        c.arg(&k.from).arg(&k.at);
    }
    c.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).current_dir("/");
    let net_fd = net.as_raw_fd();
    // SAFETY: setns, unshare and mount are system calls on a descriptor
    // open at fork and on static strings.
    unsafe {
        c.pre_exec(move || {
            if libc::setns(net_fd, libc::CLONE_NEWNET) != 0 || libc::unshare(libc::CLONE_NEWNS) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            let flags = libc::MS_REC | libc::MS_PRIVATE;
            if libc::mount(c"none".as_ptr(), c"/".as_ptr(), std::ptr::null(), flags, std::ptr::null()) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = c.spawn().context("start sh for the mounts")?;
    let mut line = String::new();
    let stdout = child.stdout.take().context("the mount shell's stdout")?;
    let _ = BufReader::new(stdout).read_line(&mut line);
    let mnt =
        if line.trim() == "ready" { Some(open_ns(Path::new(&format!("/proc/{}/ns/mnt", child.id())))) } else { None };
    drop(child.stdin.take());
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let status = child.wait().context("wait for the mount shell")?;
    match mnt {
        Some(mnt) if status.success() => mnt,
        _ => bail!("the mount shell failed ({status}): {}", err.trim()),
    }
}

/// A path kept visible inside the hosts: the file or folder `from`
/// (canonical) shown at `at`, the path as the caller gave it (absolute,
/// without `.`). They differ where the path goes through a symbolic link;
/// then the canonical path is kept as well, so the link's target resolves
/// inside too.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Keep {
    at: PathBuf,
    from: PathBuf,
}

/// Check and normalise the `keep` paths: existing, none of them /tmp
/// itself or in /dev/shm, and none inside another.
fn keep_paths(keep: &[PathBuf]) -> Result<Vec<Keep>> {
    let mut out: Vec<Keep> = Vec::new();
    for k in keep {
        let from = std::fs::canonicalize(k).with_context(|| format!("keep path {}", k.display()))?;
        let abs = std::path::absolute(k).with_context(|| format!("keep path {}", k.display()))?;
        let lexical = abs.components().all(|c| c != std::path::Component::ParentDir);
        let at: PathBuf = if lexical { abs.components().collect() } else { from.clone() };
        for p in [&at, &from] {
            ensure!(
                p != Path::new("/tmp") && !p.starts_with("/dev/shm"),
                "keep path {}: /tmp itself and paths in /dev/shm cannot be kept (they are the private part of a host)",
                k.display()
            );
        }
        if at != from {
            out.push(Keep { at: from.clone(), from: from.clone() });
        }
        out.push(Keep { at, from });
    }
    out.sort();
    out.dedup();
    let all = out.clone();
    out.retain(|k| !all.iter().any(|o| o.at != k.at && k.at.starts_with(&o.at)));
    Ok(out)
}

/// A fresh pair of names (plant, sail) for `tag` in this process.
fn names_for(tag: &str) -> Result<[String; 2]> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let pid = std::process::id();
    let start = start_ticks(pid).context("this process's start time (/proc/self/stat)")?;
    let tag: String =
        tag.chars().take(24).map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    let base = format!("{NAME_PREFIX}{pid}-{start}-{n}-{tag}");
    Ok([format!("{base}-plant"), format!("{base}-sail")])
}

/// Field 22 of /proc/<pid>/stat: when the process started, in clock ticks
/// since boot.
fn start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    // `rest` starts at field 3.
    rest.split(' ').nth(19)?.parse().ok()
}

/// The (pid, start) a namespace name of this scheme was made by.
fn owner_of(name: &str) -> Option<(u32, u64)> {
    let mut parts = name.strip_prefix(NAME_PREFIX)?.split('-');
    let pid = parts.next()?.parse().ok()?;
    let start = parts.next()?.parse().ok()?;
    Some((pid, start))
}

/// Remove the network namespaces of this module's naming scheme whose
/// process is gone (no process with that pid and start time), killing what
/// still runs in them; returns their names. [`TwoHosts::create`] calls it.
///
/// # Errors
/// /run/netns cannot be read, or a removal failed (the others are still
/// tried).
pub fn remove_stale() -> Result<Vec<String>> {
    let rd = match std::fs::read_dir(NETNS_DIR) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).context(NETNS_DIR),
    };
    let mut removed = Vec::new();
    let mut problems = Vec::new();
    for e in rd.filter_map(std::result::Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((pid, start)) = owner_of(&name) else { continue };
        if start_ticks(pid) == Some(start) {
            continue;
        }
        let path = e.path();
        let keys: Vec<_> = ns_key_path(&path).map(|k| ("net", k)).into_iter().collect();
        let r = kill_all(&keys).and_then(|()| ip(&["netns", "del", &name]));
        match r {
            Ok(()) => removed.push(name),
            // Another process removed it meanwhile.
            Err(_) if !path.exists() => {}
            Err(e) => problems.push(format!("{name}: {e:#}")),
        }
    }
    ensure!(problems.is_empty(), "removing stale namespaces: {}", problems.join("; "));
    Ok(removed)
}

/// Run `ip` with `args`.
fn ip(args: &[&str]) -> Result<()> {
    let o = Command::new("ip").args(args).stdin(Stdio::null()).output().context("run ip (iproute2)")?;
    ensure!(
        o.status.success(),
        "ip {} failed ({}): {}",
        args.join(" "),
        o.status,
        String::from_utf8_lossy(&o.stderr).trim()
    );
    Ok(())
}

/// Open a namespace file (read-only, close-on-exec).
fn open_ns(path: &Path) -> Result<OwnedFd> {
    let f = std::fs::File::open(path).with_context(|| format!("open {}", path.display()))?;
    Ok(OwnedFd::from(f))
}

/// A namespace's identity: (device, inode) of its nsfs file.
type NsKey = (u64, u64);

fn ns_key_fd(fd: &OwnedFd) -> Option<NsKey> {
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    // SAFETY: `st` is a valid stat buffer; the descriptor is open.
    (unsafe { libc::fstat(fd.as_raw_fd(), &mut st) } == 0).then_some((st.st_dev, st.st_ino))
}

fn ns_key_path(path: &Path) -> Option<NsKey> {
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// The processes whose namespace of a kind (`net`, `mnt`) is one of `keys`.
fn pids_in(keys: &[(&str, NsKey)]) -> Vec<u32> {
    let Ok(rd) = std::fs::read_dir("/proc") else { return Vec::new() };
    let me = std::process::id();
    let mut out = Vec::new();
    for e in rd.filter_map(std::result::Result::ok) {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if pid == me {
            continue;
        }
        let inside = keys.iter().any(|(kind, key)| {
            let mut p = e.path().join("ns");
            p.push(kind);
            ns_key_path(&p) == Some(*key)
        });
        if inside {
            out.push(pid);
        }
    }
    out
}

/// SIGKILL every process in the namespaces `keys` until none is left (a
/// killed process leaves its namespaces as it exits, before it is reaped).
fn kill_all(keys: &[(&str, NsKey)]) -> Result<()> {
    if keys.is_empty() {
        return Ok(());
    }
    let t0 = Instant::now();
    loop {
        let pids = pids_in(keys);
        if pids.is_empty() {
            return Ok(());
        }
        ensure!(t0.elapsed() < KILL_WAIT, "processes {pids:?} still there {} s after SIGKILL", KILL_WAIT.as_secs());
        for pid in pids {
            // SAFETY: kill(2) on a pid; at worst it is gone already.
            unsafe {
                libc::kill(pid as libc::pid_t, libc::SIGKILL);
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_pid_and_start_and_fit_the_scheme() {
        let [p, s] = names_for("a b/c-d").unwrap();
        assert!(p.ends_with("-a_b_c_d-plant") && s.ends_with("-a_b_c_d-sail"), "{p} {s}");
        let (pid, start) = owner_of(&p).unwrap();
        assert_eq!(pid, std::process::id());
        assert_eq!(Some(start), start_ticks(pid));
        let [p2, _] = names_for("a b/c-d").unwrap();
        assert_ne!(p, p2, "a counter makes each pair's names unique");
        assert_eq!(owner_of("other-1-2-x-plant"), None);
        assert_eq!(owner_of("sailtow-x-2-x-plant"), None);
    }

    #[test]
    fn keep_paths_are_canonical_and_nested_ones_are_dropped() {
        let d = std::env::temp_dir().join(format!("sailtow-netns-keep-{}", std::process::id()));
        std::fs::create_dir_all(d.join("a/b")).unwrap();
        let a = std::fs::canonicalize(d.join("a")).unwrap();
        let k = keep_paths(&[d.join("a/b"), d.join("a/./"), d.join("a")]).unwrap();
        assert_eq!(k, [Keep { at: a.clone(), from: a.clone() }]);
        // Through a link: shown at the link's path and at the target's.
        let link = d.join("link");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(d.join("a/b"), &link).unwrap();
        let b = a.join("b");
        let k = keep_paths(&[link.join("."), d.join("a/b")]).unwrap();
        assert_eq!(k, [Keep { at: b.clone(), from: b.clone() }, Keep { at: link.clone(), from: b }]);
        assert!(keep_paths(&[PathBuf::from("/tmp")]).is_err());
        assert!(keep_paths(&[PathBuf::from("/dev/shm")]).is_err());
        assert!(keep_paths(&[d.join("missing")]).is_err());
        std::fs::remove_dir_all(d).unwrap();
    }
}
