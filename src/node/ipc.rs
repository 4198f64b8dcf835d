//! The transport over iceoryx2 shared memory (docs/ICD.md): the plant
//! creates `state` (publish-subscribe and event), one `control/<i>` per
//! sail and the shared `control` event; each sail process opens them.
//!
//! Waits: poll(2) on the listener's socket, then the listener drained
//! without blocking (`try_wait`: 2–3 syscalls; `Listener::timed_wait`
//! makes 7, switching the socket to blocking and back with a socket
//! timeout that counts in jiffies); with a wake time, one epoll set on the
//! listener and a timerfd armed at that time (epoll timeouts round to ms;
//! the WaitSet allocates per wake-up). Every wait ends after one poll
//! period. The event services carry one event id (sailtow notifies id 0
//! only), so a drain reads one counter, not iceoryx2's default 256.

use super::transport::{POLL_NS, PlantPort, SailPort, SailSend};
use super::{IpcService, LoopError, create_node, io, ipc, service_name, termination_requested};
use crate::clock::{Clock, Epoll, Monotonic, TimerFd};
use crate::msg::{PlantState, SailControl, control_event, control_service, state_service};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;

type PubSub<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<IpcService, T, ()>;

const POLL_MS: i32 = (POLL_NS / 1_000_000) as i32;

/// The largest event id of sailtow's event services: every notification
/// is id 0 (docs/ICD.md).
pub const EVENT_ID_MAX: usize = 0;

/// Wait until `listener`'s socket is readable or `timeout_ms` passed, then
/// drain its wake-ups without blocking. Returns true when the socket was
/// not readable (the timeout, or a signal).
fn wait_listener(listener: &Listener<IpcService>, timeout_ms: i32) -> bool {
    // SAFETY: reading the number of a descriptor the listener keeps open.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd; EINTR just ends the wait early.
    let ready = unsafe { libc::poll(&mut p, 1, timeout_ms) };
    let _ = listener.try_wait(|_| {});
    ready <= 0
}

/// The processes behind the nodes `ids`, in words: "pid 1234 (sailtow)",
/// or "pid 99 (not running: a dead node not cleaned up yet)".
fn holders(ids: &[iceoryx2::identifiers::UniqueNodeId]) -> String {
    if ids.is_empty() {
        return "no process iceoryx2 can name".into();
    }
    let one = |id: &iceoryx2::identifiers::UniqueNodeId| match id.pid::<IpcService>() {
        Ok(pid) => {
            let pid = pid.value();
            match std::fs::read_to_string(format!("/proc/{pid}/comm")) {
                Ok(comm) => format!("pid {pid} ({})", comm.trim()),
                Err(_) => format!("pid {pid} (not running: a dead node not cleaned up yet)"),
            }
        }
        Err(e) => format!("node {id} (pid unknown: {e:?})"),
    };
    ids.iter().map(one).collect::<Vec<_>>().join(", ")
}

/// The plant's ports on iceoryx2.
pub struct IpcPlantPort {
    clock: Monotonic,
    // The node and the services live as long as the ports.
    _node: Node<IpcService>,
    state: PubSub<PlantState>,
    _state_ev: iceoryx2::service::port_factory::event::PortFactory<IpcService>,
    _ctl_ev: iceoryx2::service::port_factory::event::PortFactory<IpcService>,
    ctl_services: Vec<(ServiceName, PubSub<SailControl>)>,
    st_name: ServiceName,
    /// None: the state goes out through a [`StateRelay`] (the sail host's
    /// bridge publishes from its Zenoh callback).
    publisher: Option<Publisher<IpcService, PlantState, ()>>,
    notifier: Option<Notifier<IpcService>>,
    listener: Listener<IpcService>,
    subs: Vec<Subscriber<IpcService, SailControl, ()>>,
    epoll: Epoll,
    wake: TimerFd,
    armed_ns: u64,
    timed_out: bool,
    /// Per sail, the pid of the process holding its control publisher, as
    /// last found ([`IpcPlantPort::control_publisher_pid`]).
    sail_pids: Vec<Option<i32>>,
    /// `faults.lost_state_notify`: states go out without notifying the
    /// sails (their polls find them).
    lose_notify: bool,
}

impl IpcPlantPort {
    /// Create the services of run `run` for `n` sails.
    ///
    /// # Errors
    /// iceoryx2 failures (another plant with the same run id among them).
    pub fn create(run: &str, n: usize) -> Result<Self, LoopError> {
        Self::create_for(run, n, &(0..n).collect::<Vec<_>>(), &format!("sailtow-plant-{run}"))
    }

    /// Create the state services of run `run` for `n` sails and the
    /// control services of the sails `sails` only, on a node named
    /// `node_name`: the sail host's end of the cross-host link
    /// (`sailtow-bridge sails`), which stands in for the plant there.
    /// [`PlantPort::drain`] then names each control by its slot, the
    /// position of its sail in `sails`.
    ///
    /// # Errors
    /// iceoryx2 failures (another plant with the same run id among them).
    pub fn create_for(run: &str, n: usize, sails: &[usize], node_name: &str) -> Result<Self, LoopError> {
        Self::create_with(run, n, sails, node_name, true)
    }

    /// [`IpcPlantPort::create_for`] without the state's publisher and
    /// notifier: the sail host's bridge publishes each state from Zenoh's
    /// callback through a [`StateRelay`] on the services this creates, so
    /// a state reaches the sails without waking the bridge's thread first.
    /// [`PlantPort::publish`] then refuses.
    ///
    /// # Errors
    /// As [`IpcPlantPort::create_for`].
    pub fn create_relayed(run: &str, n: usize, sails: &[usize], node_name: &str) -> Result<Self, LoopError> {
        Self::create_with(run, n, sails, node_name, false)
    }

    fn create_with(
        run: &str,
        n: usize,
        sails: &[usize],
        node_name: &str,
        own_publisher: bool,
    ) -> Result<Self, LoopError> {
        let node = create_node(node_name)?;
        let _ = super::cleanup_dead_nodes(&node);
        let st_name = service_name(&state_service(run))?;
        let ev_name = service_name(&control_event(run))?;
        let already = |what: &str| format!("create {what} (is another plant running with run id '{run}'?)");
        let state = ipc(
            node.service_builder(&st_name)
                .publish_subscribe::<PlantState>()
                .max_publishers(1)
                .max_subscribers(n + 4)
                .subscriber_max_buffer_size(1)
                .history_size(0)
                .enable_safe_overflow(true)
                .create(),
            || already(&format!("service {st_name}")),
        )?;
        let event = |name: &ServiceName, notifiers: usize, listeners: usize| {
            ipc(
                node.service_builder(name)
                    .event()
                    .max_notifiers(notifiers)
                    .max_listeners(listeners)
                    .event_id_max_value(EVENT_ID_MAX)
                    .create(),
                || already(&format!("event service {name}")),
            )
        };
        let state_ev = event(&st_name, 1, n + 4)?;
        let ctl_ev = event(&ev_name, n + 2, 2)?;
        let mut ctl_services = Vec::with_capacity(sails.len());
        for &i in sails {
            let name = service_name(&control_service(run, i))?;
            let svc = ipc(
                node.service_builder(&name)
                    .publish_subscribe::<SailControl>()
                    .max_publishers(1)
                    .max_subscribers(2)
                    .subscriber_max_buffer_size(8)
                    .history_size(0)
                    .enable_safe_overflow(true)
                    .create(),
                || already(&format!("service {name}")),
            )?;
            ctl_services.push((name, svc));
        }
        let (publisher, notifier) = if own_publisher {
            (
                Some(ipc(state.publisher_builder().create(), || format!("publisher on {st_name}"))?),
                Some(ipc(state_ev.notifier_builder().create(), || format!("notifier on {st_name}"))?),
            )
        } else {
            (None, None)
        };
        let listener = ipc(ctl_ev.listener_builder().create(), || format!("listener on {ev_name}"))?;
        let mut subs = Vec::with_capacity(sails.len());
        for (name, svc) in &ctl_services {
            subs.push(ipc(svc.subscriber_builder().create(), || format!("subscriber on {name}"))?);
        }
        let epoll = io(Epoll::new(), || "epoll".into())?;
        let wake = io(TimerFd::periodic(u64::MAX / 2, 0), || "wake timerfd".into())?;
        io(epoll.add(&listener), || "epoll: add the control listener".into())?;
        io(epoll.add(&wake), || "epoll: add the wake timer".into())?;
        Ok(Self {
            clock: Monotonic,
            _node: node,
            state,
            _state_ev: state_ev,
            _ctl_ev: ctl_ev,
            ctl_services,
            st_name,
            publisher,
            notifier,
            listener,
            subs,
            epoll,
            wake,
            armed_ns: u64::MAX / 2,
            timed_out: false,
            sail_pids: vec![None; sails.len()],
            lose_notify: false,
        })
    }

    /// The descriptor that becomes readable when a control event may have
    /// come (for a caller's own epoll set); [`IpcPlantPort::consume_wakeups`]
    /// drains it.
    #[must_use]
    pub fn wake_fd(&self) -> i32 {
        // SAFETY: reading the number of a descriptor the listener keeps open.
        unsafe { self.listener.file_descriptor().native_handle() }
    }

    /// Drain the control event's wake-ups without blocking.
    pub fn consume_wakeups(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Publish every state without notifying the sails' event
    /// (`faults.lost_state_notify`): a lost wake-up for every sail on every
    /// tick, which each sail's poll period ends.
    pub fn lose_state_notifications(&mut self) {
        self.lose_notify = true;
    }

    /// The pid of the process that holds sail `i`'s control publisher
    /// (None: none does, or iceoryx2 cannot tell). Allocates (iceoryx2
    /// snapshots the port list).
    fn control_publisher_pid(&self, i: usize) -> Option<i32> {
        let mut pid = None;
        self.ctl_services[i].1.dynamic_config().list_publishers(|p| {
            pid = p.node_id.pid::<IpcService>().ok().map(|x| x.value());
            CallbackProgression::Stop
        });
        pid
    }

    /// Wait until every sail is connected, at most `timeout_s`: the
    /// process that holds sail i's control publisher also subscribes to the
    /// state (one node, so a monitor that only subscribes is not taken for
    /// a sail). Returns at once on SIGINT/SIGTERM (the caller then writes an
    /// empty run folder).
    ///
    /// # Errors
    /// [`LoopError::Timeout`] naming the sails that did not connect.
    pub fn wait_connected(&mut self, run: &str, timeout_s: f64) -> Result<(), LoopError> {
        let t0 = self.clock.now_ns();
        let mut subscribers = Vec::new();
        loop {
            subscribers.clear();
            self.state.dynamic_config().list_subscribers(|d| {
                subscribers.push(d.node_id);
                CallbackProgression::Continue
            });
            let mut missing = Vec::new();
            let mut half = Vec::new();
            for (i, (_, svc)) in self.ctl_services.iter().enumerate() {
                let mut publisher = None;
                svc.dynamic_config().list_publishers(|d| {
                    publisher = Some(d.node_id);
                    CallbackProgression::Stop
                });
                match publisher {
                    Some(id) if subscribers.contains(&id) => {}
                    Some(_) => half.push(i),
                    None => missing.push(i),
                }
            }
            if (missing.is_empty() && half.is_empty()) || termination_requested() {
                // Before the first tick, where allocating is fine.
                self.sail_pids = (0..self.ctl_services.len()).map(|i| self.control_publisher_pid(i)).collect();
                return Ok(());
            }
            if (self.clock.now_ns() - t0) as f64 > timeout_s * 1e9 {
                let mut why = Vec::new();
                if !missing.is_empty() {
                    why.push(format!("no process took the control publisher of sails {missing:?}"));
                }
                if !half.is_empty() {
                    why.push(format!("the processes of sails {half:?} hold their control publishers but do not subscribe to the state"));
                }
                return Err(LoopError::Timeout(format!(
                    "sails {:?} did not connect within {timeout_s} s: {} ({} subscriber(s) on the state; run id '{run}')",
                    [missing, half].concat(),
                    why.join("; "),
                    subscribers.len()
                )));
            }
            let _ = wait_listener(&self.listener, 10);
        }
    }
}

impl PlantPort for IpcPlantPort {
    type Clock = Monotonic;

    fn clock(&self) -> &Monotonic {
        &self.clock
    }

    fn publish(&mut self, state: &PlantState) -> Result<(), LoopError> {
        let name = &self.st_name;
        let (Some(publisher), Some(notifier)) = (&self.publisher, &self.notifier) else {
            return Err(LoopError::Protocol(format!("{name}: this port's states go out through its relay")));
        };
        send_state(publisher, (!self.lose_notify).then_some(notifier), name, state)
    }

    fn drain<F: FnMut(usize, &SailControl) -> Result<(), LoopError>>(&mut self, mut f: F) -> Result<(), LoopError> {
        for (i, sub) in self.subs.iter().enumerate() {
            while let Some(sample) = ipc(sub.receive(), || format!("receive on {}", self.ctl_services[i].0))? {
                let c: SailControl = *sample;
                drop(sample);
                f(i, &c)?;
            }
        }
        Ok(())
    }

    fn wait(&mut self, wake_at_ns: Option<u64>) -> Result<(), LoopError> {
        self.timed_out = false;
        match wake_at_ns {
            None => self.timed_out = wait_listener(&self.listener, POLL_MS),
            Some(at) => {
                if at != self.armed_ns {
                    io(self.wake.arm_once(at), || "arm the wake timer".into())?;
                    self.armed_ns = at;
                }
                io(self.epoll.wait(POLL_MS), || "epoll wait".into())?;
                // The epoll wait does not drain the listener.
                let _ = self.listener.try_wait(|_| {});
            }
        }
        Ok(())
    }

    fn last_wait_timed_out(&self) -> bool {
        self.timed_out
    }

    fn run_delays_ns(&mut self, out: &mut [Option<u64>]) {
        for (i, d) in out.iter_mut().take(self.ctl_services.len()).enumerate() {
            // The pid of sail i's process, found once: iceoryx2's listing
            // allocates (a snapshot of the port container), so it runs
            // again only when that process is gone (a restarted sail).
            *d = self.sail_pids[i].and_then(crate::procfs::run_delay_ns);
            if d.is_none() {
                self.sail_pids[i] = self.control_publisher_pid(i);
                *d = self.sail_pids[i].and_then(crate::procfs::run_delay_ns);
            }
        }
        if let Some(own) = out.get_mut(self.ctl_services.len()) {
            *own = crate::procfs::run_delay_ns(0);
        }
        if let Some(host) = out.get_mut(self.ctl_services.len() + 1) {
            *host = crate::procfs::steal_ns();
        }
    }
}

/// The state's publisher and notifier on a thread-safe node
/// (`ipc_threadsafe`, which speaks to sailtow's own variant: only the
/// process-local shared-state policy differs), to publish from another
/// thread than the one that made the services: the sail host's bridge
/// publishes each state from Zenoh's callback. It opens the services an
/// [`IpcPlantPort::create_relayed`] made, which must outlive it.
pub struct StateRelay {
    st_name: ServiceName,
    publisher: Publisher<iceoryx2::service::ipc_threadsafe::Service, PlantState, ()>,
    notifier: Notifier<iceoryx2::service::ipc_threadsafe::Service>,
    _state: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        iceoryx2::service::ipc_threadsafe::Service,
        PlantState,
        (),
    >,
    _state_ev: iceoryx2::service::port_factory::event::PortFactory<iceoryx2::service::ipc_threadsafe::Service>,
    _node: Node<iceoryx2::service::ipc_threadsafe::Service>,
}

impl StateRelay {
    /// Open run `run`'s state services on a node named `node_name`.
    ///
    /// # Errors
    /// iceoryx2 failures (the services are not there, or their publisher
    /// or notifier is taken).
    pub fn open(run: &str, node_name: &str) -> Result<Self, LoopError> {
        type Ts = iceoryx2::service::ipc_threadsafe::Service;
        let node = super::create_node_of::<Ts>(node_name)?;
        let st_name = service_name(&state_service(run))?;
        let state = ipc(node.service_builder(&st_name).publish_subscribe::<PlantState>().open(), || {
            format!("open {st_name} for the relay")
        })?;
        let state_ev =
            ipc(node.service_builder(&st_name).event().open(), || format!("open the event {st_name} for the relay"))?;
        let publisher = ipc(state.publisher_builder().create(), || format!("relay publisher on {st_name}"))?;
        let notifier = ipc(state_ev.notifier_builder().create(), || format!("relay notifier on {st_name}"))?;
        Ok(Self { st_name, publisher, notifier, _state: state, _state_ev: state_ev, _node: node })
    }

    /// Publish `state` and notify the sails.
    ///
    /// # Errors
    /// iceoryx2 failures.
    pub fn publish(&self, state: &PlantState) -> Result<(), LoopError> {
        send_state(&self.publisher, Some(&self.notifier), &self.st_name, state)
    }
}

/// Publish `state` on `publisher` (service `name`) and, unless None,
/// notify through `notifier`: the plant's port and the bridge's relay.
fn send_state<S: iceoryx2::service::Service>(
    publisher: &Publisher<S, PlantState, ()>,
    notifier: Option<&Notifier<S>>,
    name: &ServiceName,
    state: &PlantState,
) -> Result<(), LoopError> {
    let sample = ipc(publisher.loan_uninit(), || format!("loan on {name}"))?;
    ipc(sample.write_payload(*state).send(), || format!("send on {name}"))?;
    if let Some(n) = notifier {
        ipc(n.notify(), || format!("notify {name}"))?;
    }
    Ok(())
}

/// A sail process's ports on iceoryx2.
pub struct IpcSailPort {
    clock: Monotonic,
    _node: Node<IpcService>,
    st_name: ServiceName,
    ev_name: ServiceName,
    sub: Subscriber<IpcService, PlantState, ()>,
    listener: Listener<IpcService>,
    publishers: Vec<(ServiceName, Publisher<IpcService, SailControl, ()>)>,
    notifier: Notifier<IpcService>,
}

impl IpcSailPort {
    /// Open the services of run `run` for the sails `sails` (`label` names
    /// them in errors), waiting at most `timeout_s` for the plant to
    /// create them; subscribe to the state first, then take each control
    /// publisher (docs/ICD.md). None: SIGINT/SIGTERM while waiting.
    ///
    /// # Errors
    /// [`LoopError::Timeout`] naming what did not appear; iceoryx2 failures.
    pub fn connect(run: &str, sails: &[usize], label: &str, timeout_s: f64) -> Result<Option<Self>, LoopError> {
        let clock = Monotonic;
        let ids: Vec<String> = sails.iter().map(ToString::to_string).collect();
        let node = create_node(&format!("sailtow-sail-{}-{run}", ids.join("-")))?;
        let st_name = service_name(&state_service(run))?;
        let ev_name = service_name(&control_event(run))?;
        let ctl_names: Vec<ServiceName> =
            sails.iter().map(|i| service_name(&control_service(run, *i))).collect::<Result<_, _>>()?;
        let t0 = clock.now_ns();
        let timeout_ns = (timeout_s * 1e9) as u64;
        let (state, state_ev, ctls, ctl_ev) = loop {
            let r = (
                node.service_builder(&st_name).publish_subscribe::<PlantState>().open(),
                node.service_builder(&st_name).event().open(),
                ctl_names
                    .iter()
                    .map(|n| {
                        node.service_builder(n)
                            .publish_subscribe::<SailControl>()
                            .open()
                            .map_err(|e| format!("{n}: {e:?}"))
                    })
                    .collect::<Result<Vec<_>, String>>(),
                node.service_builder(&ev_name).event().open(),
            );
            match r {
                (Ok(a), Ok(b), Ok(c), Ok(d)) => break (a, b, c, d),
                (a, b, c, d) => {
                    if termination_requested() {
                        return Ok(None);
                    }
                    if clock.now_ns() - t0 > timeout_ns {
                        let why = [
                            a.err().map(|e| format!("{st_name}: {e:?}")),
                            b.err().map(|e| format!("{st_name} (event): {e:?}")),
                            c.err(),
                            d.err().map(|e| format!("{ev_name} (event): {e:?}")),
                        ];
                        let why: Vec<String> = why.into_iter().flatten().collect();
                        return Err(LoopError::Timeout(format!(
                            "{label}: the plant's services did not appear within {timeout_s} s ({})",
                            why.join("; ")
                        )));
                    }
                    clock.sleep_ns(20_000_000);
                }
            }
        };
        let sub = match state.subscriber_builder().create() {
            Err(SubscriberCreateError::ExceedsMaxSupportedSubscribers) => {
                let mut ids = Vec::new();
                state.dynamic_config().list_subscribers(|d| {
                    ids.push(d.node_id);
                    CallbackProgression::Continue
                });
                return Err(LoopError::SlotHeld(format!(
                    "{label}: every one of the {} subscriber slots of {st_name} is taken, by {}: a sail needs one (monitors may take the spare ones)",
                    ids.len(),
                    holders(&ids)
                )));
            }
            r => ipc(r, || format!("subscriber on {st_name}"))?,
        };
        let listener = ipc(state_ev.listener_builder().create(), || format!("listener on {st_name}"))?;
        let mut publishers = Vec::with_capacity(sails.len());
        for ((sail, ctl), ctl_name) in sails.iter().zip(&ctls).zip(ctl_names) {
            let publisher = match ctl.publisher_builder().create() {
                Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                    let mut ids = Vec::new();
                    ctl.dynamic_config().list_publishers(|d| {
                        ids.push(d.node_id);
                        CallbackProgression::Continue
                    });
                    return Err(LoopError::SlotHeld(format!(
                        "sail {sail}: its control slot {ctl_name} is held by {}: another process is playing sail {sail} in run '{run}'",
                        holders(&ids)
                    )));
                }
                r => ipc(r, || format!("publisher on {ctl_name}"))?,
            };
            publishers.push((ctl_name, publisher));
        }
        let notifier = ipc(ctl_ev.notifier_builder().create(), || format!("notifier on {ev_name}"))?;
        Ok(Some(Self { clock, _node: node, st_name, ev_name, sub, listener, publishers, notifier }))
    }
}

impl IpcSailPort {
    /// The descriptor that becomes readable when a state may have come
    /// (for a caller's own epoll set).
    #[must_use]
    pub fn wake_fd(&self) -> i32 {
        // SAFETY: reading the number of a descriptor the listener keeps open.
        unsafe { self.listener.file_descriptor().native_handle() }
    }

    /// Without waiting: drain the state event's wake-ups, then hand every
    /// state that came since the last call to `f`, oldest first (the
    /// subscriber keeps one, so at most the newest).
    ///
    /// # Errors
    /// iceoryx2 failures, or the first error `f` returns.
    pub fn take_states<F: FnMut(&PlantState) -> Result<(), LoopError>>(&mut self, mut f: F) -> Result<(), LoopError> {
        let _ = self.listener.try_wait(|_| {});
        while let Some(s) = ipc(self.sub.receive(), || format!("receive on {}", self.st_name))? {
            let st: PlantState = *s;
            drop(s);
            f(&st)?;
        }
        Ok(())
    }
}

impl SailSend for IpcSailPort {
    type Clock = Monotonic;

    fn clock(&self) -> &Monotonic {
        &self.clock
    }

    fn send(&mut self, slot: usize, control: &SailControl) -> Result<(), LoopError> {
        let (name, publisher) = &self.publishers[slot];
        let sample = ipc(publisher.loan_uninit(), || format!("loan on {name}"))?;
        ipc(sample.write_payload(*control).send(), || format!("send on {name}"))?;
        Ok(())
    }

    fn notify(&mut self) -> Result<(), LoopError> {
        ipc(self.notifier.notify(), || format!("notify {}", self.ev_name))?;
        Ok(())
    }
}

impl SailPort for IpcSailPort {
    fn next_state(&mut self, into: &mut PlantState) -> Result<bool, LoopError> {
        // Wait for a wake-up (or a poll period), drain them; then the
        // subscriber is polled whatever woke us.
        let _ = wait_listener(&self.listener, POLL_MS);
        // Keep the newest sample (an older one is released as it is
        // replaced) and copy out what it carries, once.
        let mut newest = None;
        while let Some(s) = ipc(self.sub.receive(), || format!("receive on {}", self.st_name))? {
            newest = Some(s);
        }
        Ok(newest.map(|s| into.copy_used_from(&s)).is_some())
    }
}
