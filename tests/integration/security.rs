//! The trust model of docs/ICD.md with real processes and real shared
//! memory: the plant holds the only publisher slot of `state`, one process
//! holds the only slot of `control/<i>`, iceoryx2 creates nothing
//! world-writable, and nothing of a run is left behind, not even after
//! SIGKILL (dead-node cleanup).

use super::leaks::Owned;
use super::{assert_no_leftovers, ipc_lock, scratch};
use iceoryx2::prelude::*;
use sailtow::msg::{PlantState, SailControl, control_service, state_service};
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

#[test]
fn only_the_plant_publishes_state_and_only_one_process_per_sail_publishes_control() {
    let _g = ipc_lock();
    let d = scratch("sec-slots");
    let id = format!("sec-slots-{}", std::process::id());
    let owned = Owned::new().run(&id);
    let mut plant = start_plant(&id, &d.join("run"), &["loop.mode=lockstep", "loop.connect_timeout_s=5"]);
    let mut owned = owned.pid(plant.id());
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
        owned = owned.pid(sail.id());
        let st = wait_for(&mut sail, Duration::from_secs(15), "sailtow-sail 0");
        let err = stderr_of(&mut sail);
        assert_eq!(
            st.code(),
            Some(i32::from(sailtow::node::SLOT_HELD_EXIT_CODE)),
            "sail 0 must fail while another process holds its slot: {err}"
        );
        let holder = format!("held by pid {}", std::process::id());
        assert!(err.contains(&format!("control slot {ctl_name}")) && err.contains(&holder), "{err}");
        drop((first, reader, ctl, state, node));
    }
    // No sail connected: the plant gives up after connect_timeout_s.
    let st = wait_for(&mut plant, Duration::from_secs(15), "sailtow-plant");
    let perr = stderr_of(&mut plant);
    assert_eq!(st.code(), Some(4), "the plant times out waiting for its sails: {perr}");
    assert!(perr.contains("did not connect"), "{perr}");
    assert!(t_plant.elapsed() >= Duration::from_secs(4), "the plant waited its connect timeout");
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}

/// Live iceoryx2 nodes of other processes (other test binaries, a
/// developer's run): while there are any, a dead node may be cleaned up by
/// them (iceoryx2 cleans every dead node when a node is created).
fn others_alive() -> Vec<String> {
    let me = std::process::id();
    let mut names = Vec::new();
    Node::<ipc::Service>::list(&Config::default(), |state| {
        if let NodeState::Alive(v) = &state
            && let Some(d) = iceoryx2::node::NodeView::details(v)
            && d.process_id().value() as u32 != me
        {
            names.push(format!("{} (pid {})", d.name(), d.process_id().value()));
        }
        CallbackProgression::Continue
    })
    .expect("list the iceoryx2 nodes");
    names
}

#[test]
fn shared_memory_of_a_running_loop_is_private_to_its_user_and_cleaned_after_sigkill() {
    let _g = ipc_lock();
    let d = scratch("sec-perms");
    let id = format!("sec-perms-{}", std::process::id());
    let owned = Owned::new().run(&id);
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
    let owned = owned.pid(plant.id()).pid(sail.id());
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
    // The run's own files: those named after an id its two processes
    // made, and the static config of its services. Other programs' files
    // (another run, another iceoryx2 program) are not looked at.
    let mine = owned.entries();
    assert!(
        mine.iter().any(|(p, _)| p.starts_with("/dev/shm")),
        "the running loop created no iceoryx2 segment in /dev/shm: {mine:?}"
    );
    assert!(mine.iter().any(|(p, _)| p.to_string_lossy().ends_with(".service")), "its static configs: {mine:?}");
    for (p, _) in &mine {
        let Ok(m) = std::fs::symlink_metadata(p) else { continue };
        let mode = m.permissions().mode();
        assert_eq!(mode & 0o002, 0, "{} is world-writable (mode {mode:o})", p.display());
        assert_eq!(m.uid(), uid, "{} belongs to uid {}, not to this user ({uid})", p.display(), m.uid());
        if p.starts_with("/dev/shm") {
            assert_eq!(mode & 0o077, 0, "{} is open to group or others (mode {mode:o})", p.display());
        }
    }
    let root = Path::new("/tmp/iceoryx2");
    if let Ok(m) = std::fs::symlink_metadata(root) {
        let mode = m.permissions().mode();
        assert_eq!(mode & 0o002, 0, "{} is world-writable (mode {mode:o})", root.display());
    }

    // SIGKILL both: nothing runs their cleanup.
    plant.kill().expect("SIGKILL the plant");
    sail.kill().expect("SIGKILL the sail");
    let (pst, sst) = (plant.wait().unwrap(), sail.wait().unwrap());
    assert!(!pst.success() && !sst.success(), "both were killed: {pst:?} {sst:?}");
    // Until someone cleans up, the services and the dead nodes stay
    // (unless a node of another process, created meanwhile, has cleaned
    // up already).
    if others_alive().is_empty() {
        let left = owned.leftovers();
        for node in [format!("sailtow-plant-{id}"), format!("sailtow-sail-0-{id}")] {
            assert!(left.iter().any(|l| l.starts_with(&format!("dead node {node} "))), "{node}: {left:#?}");
        }
        assert!(left.iter().any(|l| l.starts_with("service ")), "a SIGKILLed run leaves its services: {left:#?}");
    }
    // iceoryx2's dead-node cleanup (sailtow's orchestrator runs it at
    // start and after each child's exit) removes all of it; here for this
    // run's nodes only.
    let _ = owned.remove_dead_nodes();
    assert_no_leftovers(&owned);
    std::fs::remove_dir_all(d).unwrap();
}
