//! The leak check: what one test's runs left in iceoryx2, and nothing of
//! anyone else's.
//!
//! /dev/shm and iceoryx2's root path are shared by every process of the
//! machine: another sailtow run, another test binary, a user's own
//! iceoryx2 program. A check that counts every `iox2_` segment fails
//! whenever one of those is alive (issue 16). [`Owned`] names what a test
//! owns, and [`Owned::leftovers`] reports only that:
//!
//! - **services** whose name belongs to one of the test's runs
//!   (`sailtow/<run>/…`, `sailtow-floor/<run>/…`: src/msg, src/floor.rs),
//!   from `Service::list`;
//! - **nodes**, alive, dead, inaccessible or undefined, whose name ends with
//!   `-` and one of the test's run ids (`sailtow-plant-<run>`,
//!   `sailtow-sail-<i>-<run>`, `sailtow-orchestrator-<run>`,
//!   `sailtow-pysail-<i>-<run>`, `floor-…-<run>`: src/node/ipc.rs,
//!   src/orchestrate.rs, src/floor.rs, examples/python; a test's own
//!   `test-…-<run>`) or that a process of the test created, from
//!   `Node::list`. A dead node is a leak: sailtow
//!   cleans up after its dead processes, so one that is still listed was
//!   not cleaned;
//! - **raw entries** in /dev/shm and under the root path that the listing
//!   cannot see (a segment whose service or node entry is already gone),
//!   when a process of the test created them. iceoryx2 names every
//!   segment after the ids it holds (`iox2_<hash>_<id>[_<id>].<kind>`:
//!   the dynamic config after the service id, a data segment after its
//!   publisher's port id, a connection after both ports, a node's files
//!   after the node id), and each such id is a `UniqueSystemId`: the pid of
//!   the creating process and its creation time (CLOCK_MONOTONIC, s and
//!   ns). An entry is the test's when one of its ids was made by one of
//!   the test's pids at or after the test began (so a reused pid does not
//!   count). Only names are read: no other program's segment is opened.
//!
//! A run's id is given (`--run-id`), read from its run folder
//! ([`Owned::folder`]: summary.json's `run_id` and the pids it sampled),
//! or, when a process picks it (`sailtow run`, `replay`, `bench`,
//! `montecarlo --loop` call `orchestrate::new_run_id`:
//! `r<pid>-<base 36>`), matched by that process's prefix
//! ([`Owned::process`]).

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
use sailtow::node::{IpcService, ipc_config};
use std::path::Path;

/// What one test owns in iceoryx2: its run ids, the run id prefixes of
/// the processes that chose run ids for it, and the pids of its
/// processes (for the raw entries and for nodes whatever their name).
#[derive(Debug, Clone)]
pub struct Owned {
    runs: Vec<String>,
    prefixes: Vec<String>,
    pids: Vec<u32>,
    /// CLOCK_MONOTONIC when the test began [ns]: an id made earlier by
    /// one of `pids` belongs to an earlier process with that pid.
    since_ns: u64,
}

impl Default for Owned {
    fn default() -> Self {
        Self::new()
    }
}

impl Owned {
    /// Nothing yet, from now on. Make it before the test starts its
    /// processes: raw entries created earlier are not the test's.
    #[must_use]
    pub fn new() -> Self {
        Self { runs: Vec::new(), prefixes: Vec::new(), pids: Vec::new(), since_ns: sailtow::clock::monotonic_ns() }
    }

    /// The run `id` (services `sailtow/<id>/…`, nodes `…-<id>`).
    #[must_use]
    pub fn run(mut self, id: &str) -> Self {
        self.runs.push(id.to_string());
        self
    }

    /// A process of the test: what it created, and every run id it chose
    /// itself (`r<pid>-…`).
    #[must_use]
    pub fn process(mut self, pid: u32) -> Self {
        self.prefixes.push(format!("r{pid}-"));
        self.pid(pid)
    }

    /// A process of the test whose run id is known (a plant or sail
    /// started by hand, a sail killed by the test): what it created.
    #[must_use]
    pub fn pid(mut self, pid: u32) -> Self {
        if !self.pids.contains(&pid) {
            self.pids.push(pid);
        }
        self
    }

    /// The run recorded in run folder `dir`: summary.json's `run_id` and
    /// the pids of the processes it sampled (`realtime_settings`).
    ///
    /// # Panics
    /// If `dir` holds no readable summary.json with a run id.
    #[must_use]
    pub fn folder(mut self, dir: &Path) -> Self {
        let p = dir.join("summary.json");
        let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let s: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let id = s["run_id"].as_str().unwrap_or_else(|| panic!("{}: no run_id", p.display()));
        self = self.run(id);
        for proc in s["realtime_settings"]["processes"].as_array().into_iter().flatten() {
            if let Some(pid) = proc["pid"].as_u64() {
                self = self.pid(pid as u32);
            }
        }
        self
    }

    fn owns_run(&self, run: &str) -> bool {
        self.runs.iter().any(|r| r == run)
            || self.prefixes.iter().any(|p| run.strip_prefix(p.as_str()).is_some_and(is_base36))
    }

    /// Whether service `name` belongs to one of the runs.
    fn owns_service(&self, name: &str) -> bool {
        let mut parts = name.split('/');
        matches!(parts.next(), Some("sailtow" | "sailtow-floor")) && parts.next().is_some_and(|run| self.owns_run(run))
    }

    /// Whether node `name` belongs to one of the runs: a node name whose
    /// last part, after a `-`, is the run id (sailtow's nodes, and a
    /// test's own nodes named after its run; run ids hold `-`, so every
    /// split is tried).
    fn owns_node_name(&self, name: &str) -> bool {
        name.match_indices('-').any(|(i, _)| self.owns_run(&name[i + 1..]))
    }

    /// Whether the id was made by a process of the test since it began.
    fn owns_id(&self, id: u128) -> Option<u32> {
        let u = UniqueSystemId::from(id);
        let pid = u.pid().value() as u32;
        let t = u.creation_time().as_duration();
        let made_ns = t.as_secs() * 1_000_000_000 + u64::from(t.subsec_nanos());
        (self.pids.contains(&pid) && made_ns >= self.since_ns).then_some(pid)
    }

    /// Everything of the test still in iceoryx2, one line each (empty:
    /// nothing left). See the module documentation for what is looked at.
    ///
    /// # Panics
    /// If iceoryx2 cannot list its services or nodes.
    #[must_use]
    pub fn leftovers(&self) -> Vec<String> {
        let cfg = ipc_config();
        let mut left = Vec::new();
        IpcService::list(&cfg, |d| {
            let name = d.static_details.name().to_string();
            if self.owns_service(&name) {
                let pattern = format!("{:?}", d.static_details.messaging_pattern());
                let pattern = pattern.split('(').next().unwrap_or_default().to_string();
                let nodes = d.dynamic_details.map_or(0, |x| x.nodes.len());
                left.push(format!("service {pattern} {name} ({nodes} nodes)"));
            }
            CallbackProgression::Continue
        })
        .expect("iceoryx2 lists its services");
        Node::<IpcService>::list(&cfg, |state| {
            let id = state.node_id().value();
            let (kind, details) = match &state {
                NodeState::Alive(v) => ("alive", v.details().clone()),
                NodeState::Dead(v) => ("dead", v.details().clone()),
                NodeState::Inaccessible(_) => ("inaccessible", None),
                NodeState::Undefined(_) => ("undefined", None),
            };
            let name = details.as_ref().map(|d| d.name().to_string());
            let by_name = name.as_deref().is_some_and(|n| self.owns_node_name(n));
            if let Some(pid) = self.owns_id(id).or(by_name.then_some(0)) {
                let name = name.unwrap_or_else(|| format!("{id}"));
                let pid = details.as_ref().map_or(pid, |d| d.process_id().value() as u32);
                left.push(format!("{kind} node {name} (pid {pid})"));
            }
            CallbackProgression::Continue
        })
        .expect("iceoryx2 lists its nodes");
        for (path, pid) in self.raw_entries() {
            left.push(format!("entry {} (made by pid {pid})", path.display()));
        }
        left
    }

    /// The files and folders of the test in /dev/shm and under iceoryx2's
    /// root path, each with the pid that made it: every entry named after
    /// an id one of the test's processes made since the test began (see
    /// the module documentation), and the static config file of each of
    /// the test's services (named after the service's hash).
    ///
    /// # Panics
    /// If iceoryx2 cannot list its services.
    #[must_use]
    pub fn entries(&self) -> Vec<(std::path::PathBuf, u32)> {
        let cfg = ipc_config();
        let mut hashes = Vec::new();
        IpcService::list(&cfg, |d| {
            if self.owns_service(&d.static_details.name().to_string()) {
                let made_by = self.owns_id(d.static_details.unique_service_id().value()).unwrap_or(0);
                hashes.push((d.static_details.service_hash().as_str().to_string(), made_by));
            }
            CallbackProgression::Continue
        })
        .expect("iceoryx2 lists its services");
        let services = Path::new(&cfg.global.root_path().to_string()).join("services");
        let mut out = self.raw_entries();
        for e in std::fs::read_dir(services).into_iter().flatten().filter_map(Result::ok) {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some((_, pid)) = hashes.iter().find(|(h, _)| name.contains(h.as_str())) {
                out.push((e.path(), *pid));
            }
        }
        out
    }

    /// The entries named after an id that a process of the test made.
    fn raw_entries(&self) -> Vec<(std::path::PathBuf, u32)> {
        let cfg = ipc_config();
        let prefix = cfg.global.prefix.to_string();
        let root = cfg.global.root_path().to_string();
        let mut out = Vec::new();
        for dir in [Path::new("/dev/shm"), Path::new(&root)] {
            self.raw_entries_in(dir, &prefix, &mut out);
        }
        out
    }

    /// [`Self::raw_entries`] under `dir` (recursively): iceoryx2 file
    /// names are `<prefix>` then `_`- or `.`-separated parts, ids in
    /// decimal, hashes in hex; a node's folder is its id alone.
    fn raw_entries_in(&self, dir: &Path, prefix: &str, out: &mut Vec<(std::path::PathBuf, u32)>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.filter_map(Result::ok) {
            let path = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                self.raw_entries_in(&path, prefix, out);
            }
            let bare = name.strip_prefix(prefix).unwrap_or(&name);
            let owner = bare
                .split(['_', '.'])
                .filter(|p| p.len() >= 20 && p.bytes().all(|b| b.is_ascii_digit()))
                .filter_map(|p| p.parse::<u128>().ok())
                .find_map(|id| self.owns_id(id));
            if let Some(pid) = owner {
                out.push((path, pid));
            }
        }
    }

    /// Remove the test's dead nodes and what they left (services, ports,
    /// segments), and no one else's: for a test that killed a process that
    /// nothing of sailtow outlives (the orchestrator itself). Returns the
    /// names of the nodes removed.
    ///
    /// # Panics
    /// If iceoryx2 cannot list its nodes or a removal fails.
    #[must_use]
    pub fn remove_dead_nodes(&self) -> Vec<String> {
        let mut removed = Vec::new();
        Node::<IpcService>::list(&ipc_config(), |state| {
            if let NodeState::Dead(v) = state {
                let name = v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default();
                if self.owns_node_name(&name) || self.owns_id(v.id().value()).is_some() {
                    v.try_remove_stale_resources().unwrap_or_else(|e| panic!("remove dead node {name}: {e:?}"));
                    removed.push(name);
                }
            }
            CallbackProgression::Continue
        })
        .expect("iceoryx2 lists its nodes");
        removed
    }
}

/// The run-id tail `orchestrate::new_run_id` writes after `r<pid>-`.
fn is_base36(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit() || b.is_ascii_lowercase())
}

/// What runs `ids` left in iceoryx2 (services and nodes; see [`Owned`]).
#[must_use]
pub fn leftovers_of(ids: &[&str]) -> Vec<String> {
    ids.iter().fold(Owned::new(), |o, id| o.run(id)).leftovers()
}

/// An iceoryx2 program that is not sailtow: a node, a publish-subscribe
/// service with a publisher and a subscriber, and an event service.
pub struct Foreign {
    _node: Node<ipc::Service>,
    _svc: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>,
    _ev: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
}

impl Foreign {
    /// Create it (its name is unique to this process).
    pub fn start() -> Self {
        let cfg = ipc_config();
        let node = NodeBuilder::new()
            .name(&NodeName::new("foreign-app").unwrap())
            .config(&cfg)
            .create::<ipc::Service>()
            .expect("a foreign node");
        let name = Self::service_name(std::process::id());
        let svc = node.service_builder(&name).publish_subscribe::<u64>().create().expect("a foreign service");
        let ev = node.service_builder(&name).event().create().expect("a foreign event service");
        let publisher = svc.publisher_builder().create().unwrap();
        let subscriber = svc.subscriber_builder().create().unwrap();
        Self { _node: node, _svc: svc, _ev: ev, publisher, subscriber }
    }

    fn service_name(pid: u32) -> ServiceName {
        ServiceName::new(&format!("foreign-app/{pid}/telemetry")).expect("service name")
    }

    /// Whether the service of the program started by process `pid` is
    /// listed.
    pub fn listed(pid: u32) -> bool {
        ipc::Service::does_exist(&Self::service_name(pid), &ipc_config(), MessagingPattern::PublishSubscribe)
            .expect("iceoryx2 looks the service up")
    }

    /// Whether it is still listed and still carries a sample.
    pub fn alive(&self) -> bool {
        Self::listed(std::process::id())
            && self.publisher.send_copy(7).is_ok()
            && self.subscriber.receive().ok().flatten().is_some_and(|s| *s == 7)
    }
}

#[cfg(test)]
mod tests {
    use super::{Foreign, Owned, leftovers_of};
    use crate::{ipc_lock, scratch};
    use iceoryx2::prelude::PortFactory;
    use sailtow::node::ipc::IpcPlantPort;
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    fn fake_id(what: &str) -> String {
        format!("leak{what}-{}", std::process::id())
    }

    fn bin(name: &str) -> PathBuf {
        Path::new(env!("CARGO_BIN_EXE_sailtow")).with_file_name(name)
    }

    fn wait_until(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
        let t0 = Instant::now();
        while !ok() {
            assert!(t0.elapsed() < limit, "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn nothing() -> Vec<String> {
        Vec::new()
    }

    #[test]
    fn names_are_matched_to_their_run_exactly() {
        let o = Owned::new().run("ab-1").process(4242);
        for s in
            ["sailtow/ab-1/state", "sailtow/ab-1/control/3", "sailtow-floor/ab-1/control", "sailtow/r4242-1x9z/state"]
        {
            assert!(o.owns_service(s), "{s}");
        }
        for s in ["sailtow/ab-12/state", "sailtow/xab-1/state", "other/ab-1/state", "sailtow/r42420-1x/state", "ab-1"] {
            assert!(!o.owns_service(s), "{s}");
        }
        for n in [
            "sailtow-plant-ab-1",
            "sailtow-sail-0-1-2-ab-1",
            "sailtow-orchestrator-r4242-k2",
            "sailtow-pysail-3-ab-1",
            "floor-sail-0-ab-1",
            "test-holder-ab-1",
        ] {
            assert!(o.owns_node_name(n), "{n}");
        }
        for n in
            ["sailtow-plant-ab-12", "sailtow-plant-xab-1", "ab-1", "sailtow-plant-r4242-", "sailtow-plant-r42421-k"]
        {
            assert!(!o.owns_node_name(n), "{n}");
        }
    }

    #[test]
    fn a_live_run_of_the_test_is_reported_and_nothing_once_it_is_gone() {
        // The real plant ports of a fake run, in this process: the check
        // names its node and every service, and only for that run.
        let _g = ipc_lock();
        let id = fake_id("live");
        let me = std::process::id();
        let owned = Owned::new().run(&id).pid(me);
        assert_eq!(owned.leftovers(), nothing(), "nothing yet");
        let port = IpcPlantPort::create(&id, 2).expect("the plant's services");
        let left = owned.leftovers();
        for want in [
            format!("alive node sailtow-plant-{id} (pid {me})"),
            format!("service PublishSubscribe sailtow/{id}/state (1 nodes)"),
            format!("service Event sailtow/{id}/state (1 nodes)"),
            format!("service Event sailtow/{id}/control (1 nodes)"),
            format!("service PublishSubscribe sailtow/{id}/control/0 (1 nodes)"),
            format!("service PublishSubscribe sailtow/{id}/control/1 (1 nodes)"),
        ] {
            assert!(left.contains(&want), "{want} missing from {left:#?}");
        }
        assert!(left.iter().any(|l| l.starts_with("entry /dev/shm/")), "the segments are seen by their ids: {left:#?}");
        // Another run's check (its id a prefix or an extension of this
        // one) sees none of it.
        assert_eq!(leftovers_of(&[&id[..id.len() - 1], &format!("{id}0"), "leaklive"]), nothing());
        drop(port);
        assert_eq!(owned.leftovers(), nothing());
    }

    #[test]
    fn a_killed_plant_leaves_a_dead_node_that_the_check_reports_until_it_is_removed() {
        let _g = ipc_lock();
        let d = scratch("leak-dead");
        let id = fake_id("dead");
        let t0 = Owned::new();
        let mut plant = Command::new(bin("sailtow-plant"))
            .args(["--set", "sail.count=2", "--set", "loop.connect_timeout_s=30", "--run-id", &id, "--out"])
            .arg(&d)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("sailtow-plant starts");
        let pid = plant.id();
        // By the run id alone, and by the pid alone: each finds it.
        let (by_run, by_pid) = (t0.clone().run(&id), t0.clone().pid(pid));
        let services = |o: &Owned| o.leftovers().iter().filter(|l| l.starts_with("service ")).count();
        wait_until("the plant's services", Duration::from_secs(10), || services(&by_run) == 5);
        // And its ports: killed while it creates them, the plant would
        // leave a port that iceoryx2 itself cannot clean up (a node folder
        // with a port tag and no details: an undefined node). Its last
        // port is the subscriber of control/1.
        {
            let node = sailtow::node::create_node(&format!("leak-test-{}", std::process::id())).unwrap();
            let name = sailtow::node::service_name(&sailtow::msg::control_service(&id, 1)).unwrap();
            let ctl = node.service_builder(&name).publish_subscribe::<sailtow::msg::SailControl>().open().unwrap();
            wait_until("the plant's last port", Duration::from_secs(10), || {
                ctl.dynamic_config().number_of_subscribers() == 1
            });
        }
        let node = format!("alive node sailtow-plant-{id} (pid {pid})");
        assert!(by_run.leftovers().contains(&node));
        let left = by_pid.leftovers();
        assert!(left.contains(&node) && left.iter().any(|l| l.starts_with("entry /dev/shm/")), "{left:#?}");
        plant.kill().expect("SIGKILL the plant");
        let _ = plant.wait();
        // Nothing of sailtow runs to clean up after it. (A node created
        // meanwhile by another process would: iceoryx2 cleans every dead
        // node when a node is created. Every node-creating test of this
        // binary holds the IPC lock.)
        let owned = t0.clone().run(&id).pid(pid);
        let left = owned.leftovers();
        assert!(left.contains(&format!("dead node sailtow-plant-{id} (pid {pid})")), "{left:#?}");
        assert!(left.contains(&format!("service PublishSubscribe sailtow/{id}/state (1 nodes)")), "{left:#?}");
        assert!(left.iter().any(|l| l.starts_with("entry /dev/shm/")), "its segments: {left:#?}");
        // Made before the test began, the same pid's entries would belong
        // to an earlier process with that pid.
        let mut later = Owned::new().pid(pid);
        later.since_ns = sailtow::clock::monotonic_ns();
        assert_eq!(later.leftovers(), nothing());
        assert_eq!(owned.remove_dead_nodes(), [format!("sailtow-plant-{id}")]);
        assert_eq!(owned.leftovers(), nothing());
        std::fs::remove_dir_all(d).unwrap();
    }

    /// `sailtow run` with `args` into `dir`, its output thrown away.
    fn start_run(dir: &Path, args: &[&str]) -> Child {
        Command::new(env!("CARGO_BIN_EXE_sailtow"))
            .args(["run", "--quiet", "--out", dir.to_str().unwrap()])
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("sailtow run starts")
    }

    /// iceoryx2 entries in /dev/shm other than the per-prefix global_mgmt
    /// file: what the old, unscoped check counted.
    fn all_iox2_segments() -> usize {
        std::fs::read_dir("/dev/shm").map_or(0, |d| {
            d.filter_map(Result::ok)
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.starts_with("iox2_") && !n.ends_with("global_mgmt")
                })
                .count()
        })
    }

    #[test]
    fn the_check_passes_while_another_sailtow_run_and_another_iceoryx2_program_are_going() {
        // Issue 16: the old check counted every iceoryx2 segment of the
        // machine and failed while anything else used iceoryx2.
        let _g = ipc_lock();
        let d = scratch("leak-foreign");
        let foreign = Foreign::start();
        let t0 = Owned::new();
        // An unrelated long realtime run (10 min at most; stopped below).
        let bg_id = fake_id("bg");
        let bg_sets = ["--set", "sail.count=2", "--set", "loop.ticks=600000", "--set", "run.duration_s=600000"];
        let mut bg = start_run(&d.join("bg"), &[&["--run-id", bg_id.as_str()][..], &bg_sets].concat());
        let bg_owned = t0.clone().run(&bg_id).process(bg.id());
        let alive = |o: &Owned, node: &str| o.leftovers().iter().any(|l| l.starts_with(&format!("alive node {node}")));
        wait_until("the other run's sails", Duration::from_secs(20), || {
            alive(&bg_owned, &format!("sailtow-sail-1-{bg_id}"))
        });

        // A normal run meanwhile, its run id chosen by sailtow.
        let run_dir = d.join("run");
        let sets = ["--set", "loop.mode=lockstep", "--set", "run.duration_s=1500", "--set", "sail.count=3"];
        let mut run = start_run(&run_dir, &sets);
        let owned = t0.clone().process(run.id());
        assert!(run.wait().unwrap().success(), "the run succeeds while another one is going");
        let owned = owned.folder(&run_dir);
        assert_eq!(owned.leftovers(), nothing(), "the run left nothing of its own");
        assert!(all_iox2_segments() > 0, "the other programs' segments are there: the old check would have failed");

        // The other run and the other program were not touched.
        assert!(bg.try_wait().unwrap().is_none(), "the other run still runs");
        let bg_left = bg_owned.leftovers();
        for node in ["plant", "sail-0", "sail-1", "orchestrator"] {
            let name = format!("sailtow-{node}-{bg_id}");
            assert!(bg_left.iter().any(|l| l.starts_with(&format!("alive node {name}"))), "{name}: {bg_left:#?}");
        }
        assert!(!bg_left.iter().any(|l| l.contains("dead node")), "{bg_left:#?}");
        assert!(foreign.alive(), "the other program's service still works");

        // Stopped, the other run cleans up after itself.
        // SAFETY: kill(2) on this test's own child.
        unsafe {
            libc::kill(bg.id() as i32, libc::SIGINT);
        }
        let _ = bg.wait();
        wait_until("the other run's cleanup", Duration::from_secs(10), || bg_owned.leftovers().is_empty());
        drop(foreign);
        assert!(!Foreign::listed(std::process::id()), "the other program's service is gone with it");
        std::fs::remove_dir_all(d).unwrap();
    }
}
