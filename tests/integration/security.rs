//! The trust model of docs/ICD.md with real processes and real shared
//! memory: the plant holds the only publisher slot of `state`, one process
//! holds the only slot of `control/<i>`, iceoryx2 creates nothing
//! world-writable, and nothing of a run is left behind, not even after
//! SIGKILL (dead-node cleanup).

use super::{ipc_lock, scratch, shm_leftovers};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use sailtow::msg::{PlantState, SailControl, control_service, state_service};
use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

fn bin(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_sailtow")).with_file_name(name)
}

/// A node of the test process, on the configuration every sailtow process
/// uses (the built-in defaults).
fn test_node() -> Node<ipc::Service> {
    NodeBuilder::new().config(&Config::default()).create::<ipc::Service>().expect("iceoryx2 node in the test")
}

fn svc(name: &str) -> ServiceName {
    ServiceName::new(name).expect("service name")
}

/// Wait until `p` ends (or `limit` passes: then kill it and fail).
fn wait_for(p: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(st) = p.try_wait().expect("try_wait") {
            return st;
        }
        if t0.elapsed() > limit {
            let _ = p.kill();
            let _ = p.wait();
            panic!("{what} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stderr_of(p: &mut Child) -> String {
    use std::io::Read;
    let mut s = String::new();
    if let Some(mut e) = p.stderr.take() {
        let _ = e.read_to_string(&mut s);
    }
    s
}

/// Start a plant; `sets` are its scenario overrides.
fn start_plant(id: &str, dir: &Path, sets: &[&str]) -> Child {
    let mut c = Command::new(bin("sailtow-plant"));
    for s in sets {
        c.args(["--set", s]);
    }
    c.args(["--run-id", id, "--out"]).arg(dir).stdout(Stdio::null()).stderr(Stdio::piped());
    c.spawn().expect("sailtow-plant starts")
}

/// Open the plant's state service once the plant has created it and holds
/// its publisher (at most `limit`).
fn open_state(
    node: &Node<ipc::Service>,
    id: &str,
    limit: Duration,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, PlantState, ()> {
    let name = svc(&state_service(id));
    let t0 = Instant::now();
    loop {
        if let Ok(s) = node.service_builder(&name).publish_subscribe::<PlantState>().open()
            && s.dynamic_config().number_of_publishers() == 1
        {
            return s;
        }
        assert!(t0.elapsed() < limit, "the plant's state service {name} did not appear within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The iceoryx2 services of run `id` that still exist.
fn services_of(id: &str) -> Vec<String> {
    let prefix = format!("sailtow/{id}/");
    let mut names = Vec::new();
    ipc::Service::list(&Config::default(), |d| {
        let n = d.static_details.name().to_string();
        if n.starts_with(&prefix) {
            names.push(n);
        }
        CallbackProgression::Continue
    })
    .expect("list the iceoryx2 services");
    names
}

/// The iceoryx2 nodes (alive or dead) whose name ends with `-<id>`.
fn nodes_of(id: &str) -> Vec<String> {
    let suffix = format!("-{id}");
    let mut names = Vec::new();
    Node::<ipc::Service>::list(&Config::default(), |state| {
        let details = match &state {
            NodeState::Alive(v) => v.details().clone(),
            NodeState::Dead(v) => v.details().clone(),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => None,
        };
        if let Some(d) = details
            && d.name().to_string().ends_with(&suffix)
        {
            names.push(d.name().to_string());
        }
        CallbackProgression::Continue
    })
    .expect("list the iceoryx2 nodes");
    names
}

/// Live iceoryx2 nodes of other processes (other test binaries, a
/// developer's run): while there are any, /dev/shm is not ours alone.
fn others_alive() -> Vec<String> {
    let me = std::process::id();
    let mut names = Vec::new();
    Node::<ipc::Service>::list(&Config::default(), |state| {
        if let NodeState::Alive(v) = &state
            && let Some(d) = v.details()
            && d.process_id().value() as u32 != me
        {
            names.push(format!("{} (pid {})", d.name(), d.process_id().value()));
        }
        CallbackProgression::Continue
    })
    .expect("list the iceoryx2 nodes");
    names
}

/// Nothing of run `id` is left: no service, no node; and no iceoryx2
/// segment at all in /dev/shm. /dev/shm is shared with every process of
/// the machine: it gets a few seconds to drain, and if iceoryx2 nodes of
/// other processes are alive (another test binary, a developer's run), its
/// segments cannot be told from theirs and only the run's own services and
/// nodes count.
fn assert_nothing_left(id: &str) {
    let services = services_of(id);
    assert!(services.is_empty(), "services of run {id} left: {services:?}");
    let nodes = nodes_of(id);
    assert!(nodes.is_empty(), "nodes of run {id} left: {nodes:?}");
    let t0 = Instant::now();
    let mut left = shm_leftovers();
    while !left.is_empty() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(100));
        left = shm_leftovers();
    }
    let others = others_alive();
    if left.is_empty() || !others.is_empty() {
        if !left.is_empty() {
            eprintln!("note: {} iceoryx2 segments in /dev/shm belong to other live nodes: {others:?}", left.len());
        }
        return;
    }
    panic!("left in /dev/shm: {left:?}");
}

#[test]
fn only_the_plant_publishes_state_and_only_one_process_per_sail_publishes_control() {
    let _g = ipc_lock();
    let d = scratch("sec-slots");
    let id = format!("sec-slots-{}", std::process::id());
    let mut plant = start_plant(&id, &d.join("run"), &["loop.mode=lockstep", "loop.connect_timeout_s=5"]);
    let t_plant = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    {
        let node = test_node();
        // The plant holds the only publisher slot of `state`.
        let state = open_state(&node, &id, Duration::from_secs(4));
        let e = state.publisher_builder().create().map(|_| ()).expect_err("a second state publisher must fail");
        assert!(format!("{e:?}").contains("ExceedsMaxSupportedPublishers"), "{e:?}");
        assert_eq!(state.dynamic_config().number_of_publishers(), 1);
        // A process of the same user may read the states.
        let reader = state.subscriber_builder().create().expect("a same-user process may subscribe");

        // No sail runs: the slot of control/0 is free; the first publisher
        // takes it, a second is refused.
        let ctl_name = svc(&control_service(&id, 0));
        let ctl = node.service_builder(&ctl_name).publish_subscribe::<SailControl>().open().expect("open control/0");
        let first = ctl.publisher_builder().create().expect("the free slot of control/0");
        let e = ctl.publisher_builder().create().map(|_| ()).expect_err("a second control/0 publisher must fail");
        assert!(format!("{e:?}").contains("ExceedsMaxSupportedPublishers"), "{e:?}");

        // A real sail 0 finds its slot taken and says so.
        let mut sail = Command::new(bin("sailtow-sail"))
            .args(["--set", "loop.mode=lockstep", "--set", "loop.connect_timeout_s=5"])
            .args(["--run-id", &id, "--sail", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("sailtow-sail starts");
        let st = wait_for(&mut sail, Duration::from_secs(15), "sailtow-sail 0");
        let err = stderr_of(&mut sail);
        assert!(!st.success(), "sail 0 must fail while another process holds its slot: {err}");
        assert!(err.contains("sail 0") && err.contains("publisher"), "{err}");
        drop((first, reader, ctl, state, node));
    }
    // No sail connected: the plant gives up after connect_timeout_s.
    let st = wait_for(&mut plant, Duration::from_secs(15), "sailtow-plant");
    let perr = stderr_of(&mut plant);
    assert_eq!(st.code(), Some(4), "the plant times out waiting for its sails: {perr}");
    assert!(perr.contains("did not connect"), "{perr}");
    assert!(t_plant.elapsed() >= Duration::from_secs(4), "the plant waited its connect timeout");
    assert_nothing_left(&id);
    std::fs::remove_dir_all(d).unwrap();
}

/// Every entry under `dir` (recursively), with its mode and owner.
fn entries(dir: &Path, out: &mut Vec<(PathBuf, u32, u32)>) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        let Ok(m) = std::fs::symlink_metadata(&p) else { continue };
        out.push((p.clone(), m.permissions().mode(), m.uid()));
        if m.is_dir() {
            entries(&p, out);
        }
    }
}

/// The iceoryx2 entries in /dev/shm and under its root path /tmp/iceoryx2.
fn iox2_entries() -> Vec<(PathBuf, u32, u32)> {
    let mut shm = Vec::new();
    entries(Path::new("/dev/shm"), &mut shm);
    shm.retain(|(p, _, _)| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("iox2_")));
    let root = Path::new("/tmp/iceoryx2");
    if let Ok(m) = std::fs::symlink_metadata(root) {
        shm.push((root.to_path_buf(), m.permissions().mode(), m.uid()));
    }
    entries(root, &mut shm);
    shm
}

#[test]
fn shared_memory_of_a_running_loop_is_private_to_its_user_and_cleaned_after_sigkill() {
    let _g = ipc_lock();
    let d = scratch("sec-perms");
    let id = format!("sec-perms-{}", std::process::id());
    let before: BTreeSet<PathBuf> = iox2_entries().into_iter().map(|(p, _, _)| p).collect();
    // A realtime loop with one sail, long enough to be looked at running.
    let sets = ["sail.count=1", "loop.ticks=20000", "loop.rate_hz=1000", "loop.connect_timeout_s=5"];
    let mut plant = start_plant(&id, &d.join("run"), &sets);
    let mut sail = {
        let mut c = Command::new(bin("sailtow-sail"));
        for s in sets {
            c.args(["--set", s]);
        }
        c.args(["--run-id", &id, "--sail", "0"]).stdout(Stdio::null()).stderr(Stdio::null());
        c.spawn().expect("sailtow-sail starts")
    };
    {
        let node = test_node();
        let state = open_state(&node, &id, Duration::from_secs(4));
        // Running: the sail has subscribed, the plant publishes.
        let t0 = Instant::now();
        while state.dynamic_config().number_of_subscribers() < 1 {
            assert!(t0.elapsed() < Duration::from_secs(5), "sail 0 did not subscribe");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(300));
        assert!(plant.try_wait().unwrap().is_none() && sail.try_wait().unwrap().is_none(), "the loop runs");
        drop((state, node));
    }
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let now = iox2_entries();
    let new: Vec<_> = now.iter().filter(|(p, _, _)| !before.contains(p)).collect();
    assert!(
        new.iter().any(|(p, _, _)| p.starts_with("/dev/shm")),
        "the running loop created no iceoryx2 segment in /dev/shm: {now:?}"
    );
    for (p, mode, owner) in &new {
        let name = p.file_name().unwrap_or_default().to_string_lossy();
        // The per-library-version node counter (16 bytes, no data of any
        // run) is created world-accessible by iceoryx2 on first use.
        if name.ends_with("global_mgmt") {
            continue;
        }
        assert_eq!(mode & 0o002, 0, "{} is world-writable (mode {mode:o})", p.display());
        assert_eq!(*owner, uid, "{} belongs to uid {owner}, not to this user ({uid})", p.display());
    }
    let root = Path::new("/tmp/iceoryx2");
    if let Some((_, mode, _)) = now.iter().find(|(p, _, _)| p == root) {
        assert_eq!(mode & 0o002, 0, "{} is world-writable (mode {mode:o})", root.display());
    }
    for (p, mode, _) in now.iter().filter(|(p, _, _)| p.starts_with("/dev/shm")) {
        let name = p.file_name().unwrap_or_default().to_string_lossy();
        if !name.ends_with("global_mgmt") {
            assert_eq!(mode & 0o077, 0, "{} is open to group or others (mode {mode:o})", p.display());
        }
    }

    // SIGKILL both: nothing runs their cleanup. A node of the test cleans
    // up after the dead ones.
    plant.kill().expect("SIGKILL the plant");
    sail.kill().expect("SIGKILL the sail");
    let (pst, sst) = (plant.wait().unwrap(), sail.wait().unwrap());
    assert!(!pst.success() && !sst.success(), "both were killed: {pst:?} {sst:?}");
    // Until someone cleans up, the services stay (unless a node of another
    // process, created meanwhile, has cleaned up already).
    if others_alive().is_empty() {
        let left = services_of(&id);
        assert!(!left.is_empty(), "a SIGKILLed run leaves its services until someone cleans up");
    }
    // Creating a node cleans up dead nodes; try_cleanup_dead_nodes as well.
    let node = test_node();
    let _ = node.try_cleanup_dead_nodes();
    drop(node);
    assert_nothing_left(&id);
    std::fs::remove_dir_all(d).unwrap();
}
