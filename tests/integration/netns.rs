//! `sailtow::netns`: two real hosts on one machine. TCP across the veth,
//! addresses that exist only inside (and are reused by parallel pairs),
//! private /dev/shm and /tmp with the `keep` paths shared, a whole
//! iceoryx2 run inside one host, and nothing left after removal or after a
//! crashed owner. The tests need root: as another user each prints why and
//! returns.

use super::leaks::Owned;
use super::{read_json, scratch};
use sailtow::netns::{Host, PLANT_ADDR, PLANT_IF, SAIL_ADDR, SAIL_IF, TwoHosts};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Whether this process is root; if not, say that `test` needs root (and
/// check that `TwoHosts::create` refuses, saying why).
pub(crate) fn root(test: &str) -> bool {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        eprintln!("netns::{test} needs root (network and mount namespaces): not run");
        // What a user without root gets instead: an error that says so.
        let e = TwoHosts::create("nonroot", &[]).expect_err("two hosts without root");
        assert!(format!("{e:#}").contains("need root"), "{e:#}");
    }
    root
}

/// stdout of a finished command, which must have succeeded.
fn stdout(o: &Output) -> String {
    assert!(
        o.status.success(),
        "failed ({}): {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `sh -c script` on `host`.
fn sh(hosts: &TwoHosts, host: Host, script: &str) -> Output {
    hosts.command(host, Path::new("sh")).args(["-c", script]).output().expect("sh starts on the host")
}

const PORT: u16 = 47_001;

/// A one-connection TCP server on `host`'s address: prints `listening`,
/// answers the line it reads with `reply:` + the line + ` from ` + the
/// peer's address.
fn listener(hosts: &TwoHosts, host: Host, reply: &str) -> (Child, BufReader<std::process::ChildStdout>) {
    let py = format!(
        "import socket,sys\n\
         s=socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)\n\
         s.bind(('{addr}', {PORT})); s.listen(1); s.settimeout(15)\n\
         print('listening', flush=True)\n\
         c,a=s.accept(); c.settimeout(15)\n\
         line=c.makefile().readline().strip()\n\
         c.sendall(('{reply}:'+line+' from '+a[0]+'\\n').encode()); c.close()\n",
        addr = host.addr()
    );
    let mut child = hosts
        .command(host, Path::new("python3"))
        .args(["-c", &py])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 starts on the host");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "listening", "the listener is up");
    (child, out)
}

/// A TCP client on `host`: sends `msg` to `to`:PORT, prints the answer.
fn client(hosts: &TwoHosts, host: Host, to: std::net::Ipv4Addr, msg: &str) -> Output {
    let py = format!(
        "import socket\n\
         c=socket.create_connection(('{to}', {PORT}), timeout=10)\n\
         c.sendall(b'{msg}\\n'); print(c.makefile().readline().strip())\n"
    );
    hosts.command(host, Path::new("python3")).args(["-c", &py]).output().expect("python3 starts on the host")
}

#[test]
fn tcp_crosses_the_veth_and_parallel_pairs_reuse_the_same_addresses() {
    if !root("tcp_crosses_the_veth_and_parallel_pairs_reuse_the_same_addresses") {
        return;
    }
    let t0 = Instant::now();
    // Two pairs at once, with the same addresses and the same port.
    let a = TwoHosts::create("tcp-a", &[]).expect("pair a");
    let b = TwoHosts::create("tcp-b", &[]).expect("pair b");
    let (mut la, _) = listener(&a, Host::Plant, "plant-a");
    let (mut lb, _) = listener(&b, Host::Plant, "plant-b");
    let ca = client(&a, Host::Sail, a.plant_addr(), "hello-a");
    let cb = client(&b, Host::Sail, b.plant_addr(), "hello-b");
    // Each sail reached its own pair's plant, from its own address.
    assert_eq!(stdout(&ca).trim(), format!("plant-a:hello-a from {SAIL_ADDR}"));
    assert_eq!(stdout(&cb).trim(), format!("plant-b:hello-b from {SAIL_ADDR}"));
    assert!(la.wait().unwrap().success() && lb.wait().unwrap().success());
    // And back: a listener on the sail host, a client on the plant host.
    let (mut ls, _) = listener(&a, Host::Sail, "sail-a");
    assert_eq!(stdout(&client(&a, Host::Plant, a.sail_addr(), "up")).trim(), format!("sail-a:up from {PLANT_ADDR}"));
    assert!(ls.wait().unwrap().success());
    // What `ip` shows inside: loopback up, the host's own end with its
    // address, not the other's.
    let plant = stdout(&sh(&a, Host::Plant, "ip -o link show lo; ip -o addr show"));
    assert!(plant.contains("lo: <LOOPBACK,UP"), "{plant}");
    assert!(plant.contains(&format!("{PLANT_IF} ")) && plant.contains(&format!("inet {PLANT_ADDR}/30")), "{plant}");
    assert!(!plant.contains(SAIL_IF) && !plant.contains(&SAIL_ADDR.to_string()), "{plant}");
    let sail = stdout(&sh(&a, Host::Sail, "ip -o link show lo; ip -o addr show"));
    assert!(sail.contains("lo: <LOOPBACK,UP") && sail.contains(&format!("inet {SAIL_ADDR}/30")), "{sail}");
    a.remove().unwrap();
    b.remove().unwrap();
    eprintln!("netns tcp: {:.2} s", t0.elapsed().as_secs_f64());
}

#[test]
fn the_real_host_cannot_reach_the_addresses_that_exist_only_inside() {
    if !root("the_real_host_cannot_reach_the_addresses_that_exist_only_inside") {
        return;
    }
    let h = TwoHosts::create("reach", &[]).expect("two hosts");
    let (mut l, _) = listener(&h, Host::Plant, "plant");
    for addr in [PLANT_ADDR, SAIL_ADDR] {
        let r = TcpStream::connect_timeout(&SocketAddr::from((addr, PORT)), Duration::from_secs(1));
        assert!(r.is_err(), "the real host reached {addr}:{PORT}");
    }
    let out = Command::new("ip").args(["-o", "addr", "show"]).output().unwrap();
    let addrs = stdout(&out);
    assert!(!addrs.contains("169.254.77."), "the real host has none of the addresses: {addrs}");
    let links = stdout(&Command::new("ip").args(["-o", "link", "show"]).output().unwrap());
    assert!(!links.contains(PLANT_IF) && !links.contains(SAIL_IF), "the veth ends are inside only: {links}");
    // The listener still answers its own sail: it was there all along.
    assert_eq!(stdout(&client(&h, Host::Sail, PLANT_ADDR, "x")).trim(), format!("plant:x from {SAIL_ADDR}"));
    assert!(l.wait().unwrap().success());
    h.remove().unwrap();
}

#[test]
fn shm_and_tmp_are_private_to_a_host_and_keep_paths_are_seen_by_all() {
    if !root("shm_and_tmp_are_private_to_a_host_and_keep_paths_are_seen_by_all") {
        return;
    }
    let keep = scratch("netns-iso");
    std::fs::write(keep.join("from-host"), "host\n").unwrap();
    let h = TwoHosts::create("iso", std::slice::from_ref(&keep)).expect("two hosts");
    let f = format!("sailtow-netns-iso-{}", std::process::id());
    let k = keep.display();
    // One plant process writes, a second one reads.
    let w = format!("echo shm > /dev/shm/{f} && echo tmp > /tmp/{f} && echo plant > {k}/from-plant");
    stdout(&sh(&h, Host::Plant, &w));
    let r = format!("cat /dev/shm/{f} /tmp/{f} {k}/from-host; stat -f -c %T /dev/shm /tmp");
    assert_eq!(stdout(&sh(&h, Host::Plant, &r)), "shm\ntmp\nhost\ntmpfs\ntmpfs\n");
    // The sail host sees neither, but the keep folder.
    let r = format!("test -e /dev/shm/{f} || echo no-shm; test -e /tmp/{f} || echo no-tmp; cat {k}/from-plant");
    assert_eq!(stdout(&sh(&h, Host::Sail, &r)), "no-shm\nno-tmp\nplant\n");
    // Nor does the real host.
    assert!(!Path::new("/dev/shm").join(&f).exists() && !Path::new("/tmp").join(&f).exists());
    assert_eq!(std::fs::read_to_string(keep.join("from-plant")).unwrap(), "plant\n");
    // The sail's /tmp holds the path to the keep folder and nothing else;
    // its /dev/shm is empty.
    let top = keep.strip_prefix("/tmp").ok().and_then(|r| r.components().next());
    let want = top.map(|c| format!("{}\n", c.as_os_str().to_string_lossy())).unwrap_or_default();
    assert_eq!(stdout(&sh(&h, Host::Sail, "ls -A /tmp")), want);
    assert_eq!(stdout(&sh(&h, Host::Sail, "ls -A /dev/shm")), "");
    // A command keeps its working directory where the path exists inside,
    // else it starts in /.
    let o = h.command(Host::Sail, Path::new("pwd")).current_dir(&keep).output().unwrap();
    assert_eq!(stdout(&o).trim(), keep.to_str().unwrap());
    let outside = std::env::temp_dir().join(format!("sailtow-netns-cwd-{}", std::process::id()));
    std::fs::create_dir_all(&outside).unwrap();
    let o = h.command(Host::Sail, Path::new("pwd")).current_dir(&outside).output().unwrap();
    let want = if outside.starts_with("/tmp") { "/" } else { outside.to_str().unwrap() };
    assert_eq!(stdout(&o).trim(), want);
    std::fs::remove_dir(outside).unwrap();
    h.remove().unwrap();
    std::fs::remove_dir_all(keep).unwrap();
}

/// The iceoryx2 entries in `dir` (as a process on the host sees it).
fn iox2_entries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).map_or(Vec::new(), |d| {
        d.filter_map(Result::ok)
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("iox2_"))
            .collect()
    })
}

#[test]
fn an_iceoryx2_run_inside_one_host_works_and_nothing_reaches_the_real_shm() {
    if !root("an_iceoryx2_run_inside_one_host_works_and_nothing_reaches_the_real_shm") {
        return;
    }
    let t0 = Instant::now();
    let d = scratch("netns-run");
    // The binaries as a clone in /tmp has them (CI): in a folder under
    // /tmp, which the hosts' fresh /tmp covers unless it is kept.
    let bin = d.join("bin");
    std::fs::create_dir(&bin).unwrap();
    for name in ["sailtow", "sailtow-plant", "sailtow-sail"] {
        let from = Path::new(env!("CARGO_BIN_EXE_sailtow")).with_file_name(name);
        if std::fs::hard_link(&from, bin.join(name)).is_err() {
            std::fs::copy(&from, bin.join(name)).unwrap();
        }
    }
    let exe = &bin.join("sailtow");
    let h = TwoHosts::create("run", std::slice::from_ref(&d)).expect("two hosts");
    let id = format!("netns-{}", std::process::id());
    let out = d.join("run");
    let mut child = h
        .command(Host::Plant, exe)
        .args(["run", "--quiet", "--run-id", &id, "--out", out.to_str().unwrap()])
        .args(["--set", "loop.mode=lockstep", "--set", "loop.ticks=50"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sailtow run starts on the plant host");
    // While it runs: nothing of it in the real host's iceoryx2 (services,
    // nodes by its run id; entries in /dev/shm and /tmp/iceoryx2 made by
    // any process on the plant host), and its segments in the plant
    // host's own /dev/shm (seen through /proc/<pid>/root).
    let mut seen_inside = 0;
    let mut polls = 0;
    while child.try_wait().unwrap().is_none() {
        let pids = h.pids(Host::Plant);
        let owned = pids.iter().fold(Owned::new().run(&id), |o, p| o.pid(*p));
        let left = owned.leftovers();
        assert!(left.is_empty(), "the run reached the real host's iceoryx2: {left:#?}");
        let inside = pids.iter().map(|p| iox2_entries(Path::new(&format!("/proc/{p}/root/dev/shm"))).len());
        seen_inside = seen_inside.max(inside.max().unwrap_or(0));
        polls += 1;
        assert!(t0.elapsed() < Duration::from_secs(60), "the run did not end");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(seen_inside > 0, "iceoryx2 segments seen in the plant host's /dev/shm ({polls} polls)");
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["run_id"], id.as_str());
    assert_eq!(s["counts"]["ticks"], 50);
    assert_eq!(s["counts"]["complete"], 50);
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let sails = s["scenario"]["sail"]["count"].as_u64().unwrap();
    let rows = traj.lines().skip(1).filter(|l| l.starts_with("0,")).count() as u64;
    assert!(traj.starts_with("t_s,sail,") && rows == sails, "trajectory.csv starts with every sail at t = 0");
    // Afterwards: nothing of it in the real host's iceoryx2 either, by
    // the run folder's pids; what iceoryx2 leaves per prefix stays in the
    // plant host, and the sail host saw nothing.
    let left = Owned::new().folder(&out).leftovers();
    assert!(left.is_empty(), "{left:#?}");
    let plant_shm = stdout(&sh(&h, Host::Plant, "ls -A /dev/shm; ls -A /tmp/iceoryx2 >/dev/null && echo root-path"));
    assert!(plant_shm.contains("iox2_") && plant_shm.contains("root-path"), "{plant_shm}");
    assert_eq!(stdout(&sh(&h, Host::Sail, "ls -A /dev/shm; test -e /tmp/iceoryx2 || echo none")), "none\n");
    h.remove().unwrap();
    std::fs::remove_dir_all(d).unwrap();
    eprintln!("netns iceoryx2 run: {:.2} s, {polls} polls", t0.elapsed().as_secs_f64());
}

#[test]
fn a_plant_and_a_sail_started_apart_talk_on_one_host_but_not_across_the_hosts() {
    if !root("a_plant_and_a_sail_started_apart_talk_on_one_host_but_not_across_the_hosts") {
        return;
    }
    let t0 = Instant::now();
    let d = scratch("netns-apart");
    let exe = Path::new(env!("CARGO_BIN_EXE_sailtow"));
    let bin = |name: &str| exe.with_file_name(name);
    let h = TwoHosts::create("apart", &[exe.parent().unwrap().to_path_buf(), d.clone()]).expect("two hosts");
    let sets = ["sail.count=1", "loop.mode=lockstep", "loop.ticks=50", "loop.connect_timeout_s=3"];
    let sets: Vec<String> = sets.iter().flat_map(|s| ["--set".to_string(), (*s).to_string()]).collect();
    let start = |host: Host, what: &str, id: &str, out: &Path| {
        let mut c = h.command(host, &bin(what));
        c.args(&sets).args(["--run-id", id]);
        if what == "sailtow-plant" {
            c.arg("--out").arg(out);
        } else {
            c.args(["--sail", "0"]);
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("starts on the host")
    };
    // Each process entered the plant host on its own: they share its
    // /dev/shm and /tmp, and run.
    let (id, out) = (format!("apart-{}", std::process::id()), d.join("one"));
    let (plant, sail) = (start(Host::Plant, "sailtow-plant", &id, &out), start(Host::Plant, "sailtow-sail", &id, &out));
    let (p, s) = (plant.wait_with_output().unwrap(), sail.wait_with_output().unwrap());
    assert!(
        p.status.success() && s.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&p.stderr),
        String::from_utf8_lossy(&s.stderr)
    );
    let sum = read_json(&out.join("summary.json"));
    assert_eq!((sum["counts"]["complete"].as_u64(), sum["ended_by"].as_str()), (Some(50), Some("completed")));
    // The plant on one host and its sail on the other never meet.
    let (id, out) = (format!("across-{}", std::process::id()), d.join("across"));
    let (plant, sail) = (start(Host::Plant, "sailtow-plant", &id, &out), start(Host::Sail, "sailtow-sail", &id, &out));
    let (p, s) = (plant.wait_with_output().unwrap(), sail.wait_with_output().unwrap());
    assert_eq!(p.status.code(), Some(4), "the plant's sail never connected: {}", String::from_utf8_lossy(&p.stderr));
    assert_eq!(read_json(&out.join("summary.json"))["ended_by"], "connect_failed");
    let err = String::from_utf8_lossy(&s.stderr);
    assert!(s.status.code() == Some(4) && err.contains("did not appear"), "the sail never saw the plant: {err}");
    h.remove().unwrap();
    std::fs::remove_dir_all(d).unwrap();
    eprintln!("netns apart: {:.2} s", t0.elapsed().as_secs_f64());
}

/// The mount namespace inode of process `pid` (`mnt:[N]`).
fn mnt_ns(pid: u32) -> String {
    std::fs::read_link(format!("/proc/{pid}/ns/mnt")).unwrap().to_string_lossy().into_owned()
}

/// Whether any process (or a descriptor of this one) still refers to the
/// namespace `link` (`mnt:[N]`).
fn ns_in_use(link: &str) -> bool {
    let procs = std::fs::read_dir("/proc").unwrap().filter_map(Result::ok);
    let by_proc = procs
        .filter(|e| e.file_name().to_string_lossy().parse::<u32>().is_ok())
        .any(|e| std::fs::read_link(e.path().join("ns/mnt")).is_ok_and(|l| l.to_string_lossy() == link));
    let fds = std::fs::read_dir("/proc/self/fd").unwrap().filter_map(Result::ok);
    by_proc || fds.into_iter().any(|e| std::fs::read_link(e.path()).is_ok_and(|l| l.to_string_lossy() == link))
}

fn netns_list() -> String {
    stdout(&Command::new("ip").args(["netns", "list"]).output().unwrap())
}

fn sleeper(h: &TwoHosts, host: Host) -> Child {
    h.command(host, Path::new("sleep")).arg("30").stdin(Stdio::null()).spawn().unwrap()
}

#[test]
fn remove_and_drop_leave_nothing_behind() {
    if !root("remove_and_drop_leave_nothing_behind") {
        return;
    }
    let t0 = Instant::now();
    let h = TwoHosts::create("rm", &[]).expect("two hosts");
    let names = [h.netns_name(Host::Plant).to_string(), h.netns_name(Host::Sail).to_string()];
    let list = netns_list();
    assert!(names.iter().all(|n| list.contains(n.as_str())), "{list}");
    // A process left on each host, and a command built but not spawned.
    let (mut p, mut s) = (sleeper(&h, Host::Plant), sleeper(&h, Host::Sail));
    assert!(h.pids(Host::Plant).contains(&p.id()) && h.pids(Host::Sail).contains(&s.id()));
    assert!(!h.pids(Host::Plant).contains(&s.id()));
    let mnt = [mnt_ns(p.id()), mnt_ns(s.id())];
    assert_ne!(mnt[0], mnt[1]);
    assert_ne!(mnt[0], mnt_ns(std::process::id()));
    let mut late = h.command(Host::Plant, Path::new("true"));
    h.remove().expect("removed");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(p.wait().unwrap().signal(), Some(libc::SIGKILL));
    assert_eq!(s.wait().unwrap().signal(), Some(libc::SIGKILL));
    let list = netns_list();
    for n in &names {
        assert!(!list.contains(n.as_str()) && !Path::new("/run/netns").join(n).exists(), "{n} left: {list}");
    }
    for m in &mnt {
        assert!(!ns_in_use(m), "the mount namespace {m} (and its tmpfs) is still held");
    }
    let e = late.status().expect_err("a command of a removed host does not start");
    assert_eq!(e.raw_os_error(), Some(libc::ESRCH), "{e}");
    // Drop does the same.
    let h = TwoHosts::create("drop", &[]).expect("two hosts");
    let name = h.netns_name(Host::Sail).to_string();
    let mut s = sleeper(&h, Host::Sail);
    let m = mnt_ns(s.id());
    drop(h);
    assert!(s.wait().unwrap().signal() == Some(libc::SIGKILL) && !ns_in_use(&m));
    assert!(!netns_list().contains(name.as_str()));
    eprintln!("netns remove: {:.2} s", t0.elapsed().as_secs_f64());
}

/// Field 22 of /proc/<pid>/stat (start, clock ticks since boot).
fn start_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    stat[stat.rfind(')').unwrap() + 2..].split(' ').nth(19).unwrap().parse().unwrap()
}

#[test]
fn the_namespaces_of_a_crashed_owner_are_removed_by_the_next_create() {
    if !root("the_namespaces_of_a_crashed_owner_are_removed_by_the_next_create") {
        return;
    }
    // The owner: a process that lives while the stale namespace is set up
    // (so no concurrent create takes it for stale early), then dies.
    let mut owner = Command::new("sleep").arg("30").spawn().unwrap();
    let name = format!("sailtow-{}-{}-0-stale_{}-plant", owner.id(), start_ticks(owner.id()), std::process::id());
    assert!(Command::new("ip").args(["netns", "add", &name]).status().unwrap().success());
    let mut inside = Command::new("ip").args(["netns", "exec", &name, "sleep", "30"]).spawn().unwrap();
    let ns = PathBuf::from("/run/netns").join(&name);
    let t0 = Instant::now();
    let key = std::fs::metadata(&ns).map(|m| std::os::unix::fs::MetadataExt::ino(&m)).unwrap();
    while std::fs::read_link(format!("/proc/{}/ns/net", inside.id())).unwrap().to_string_lossy()
        != format!("net:[{key}]")
    {
        assert!(t0.elapsed() < Duration::from_secs(5), "the process entered the namespace");
        std::thread::sleep(Duration::from_millis(5));
    }
    owner.kill().unwrap();
    owner.wait().unwrap();
    let h = TwoHosts::create("stale", &[]).expect("two hosts");
    assert!(!ns.exists() && !netns_list().contains(name.as_str()), "the stale namespace is gone");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(inside.wait().unwrap().signal(), Some(libc::SIGKILL), "what ran in it was killed");
    // A live owner's namespaces are left alone: this test's own.
    assert!(netns_list().contains(h.netns_name(Host::Plant)));
    assert!(sailtow::netns::remove_stale().unwrap().iter().all(|n| !n.contains(&format!("-{}-", std::process::id()))));
    assert!(netns_list().contains(h.netns_name(Host::Plant)));
    h.remove().unwrap();
}
