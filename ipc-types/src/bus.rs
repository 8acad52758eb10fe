//! The thin iceoryx2 layer every process uses: one [`Bus`] (an iceoryx2 node in the stack's
//! namespace), [`Outbox`]es that publish a topic and wake its receiver, [`Inbox`]es that read a
//! topic, and one [`Waker`] per process that it blocks on.
//!
//! Every process blocks on exactly one event service, its own wake-up ([`Wake`]); whoever
//! publishes something that process must react to notifies it. A process therefore waits on one
//! Listener and then drains every subscriber it reads (iceoryx2 subscribers cannot be waited on).
//!
//! Stop signals: [`Bus::open`] with [`Signals::Handle`] lets iceoryx2 install its signal handling,
//! then puts the stack's own SIGINT/SIGTERM handler in place of iceoryx2's for those two (iceoryx2
//! keeps only the last signal it caught, so a SIGCONT right after a SIGTERM lost the stop): a stop
//! signal interrupts a blocking [`Waker::wait`], and [`Bus::stop_requested`] reports it from then
//! on.
//!
//! Wake-up flavours: over [`Transport::Iceoryx2`] a wake-up event is iceoryx2's default event (a
//! Unix datagram per notification); over [`Transport::Iceoryx2Sem`] it is a semaphore in shared
//! memory ([`crate::semaphore`]), opened on a second node of the process,
//! `hannibal/{ns}/{process}`[`SEMAPHORE_NODE_SUFFIX`], as iceoryx2 ties a service's flavour to its
//! node. [`list_nodes`] lists the process nodes only; clean-ups cover both.
//!
//! Transports ([`Transport`]): with a socket transport, the same [`Outbox`], [`Inbox`] and
//! [`Waker`] carry every topic with a fixed receiver ([`Topic::socket_receivers`]) as datagrams
//! instead: an outbox sends one datagram per receiver, each receiving process reads its one socket
//! through a [`Demux`] (one drop-oldest queue per topic, of the topic's QoS buffer size), an inbox
//! reads its topic's queue, and the waker is `ppoll(2)` on the socket, woken by the same topics
//! that notify the process over iceoryx2. Every process still has its iceoryx2 node (liveness,
//! `hannibal ps`, signal handling), and the topics the launcher and tests observe
//! ([`Topic::observed`]: ground truth, judged findings, gait, leg status) are also published on
//! iceoryx2, without a wake-up event, after the datagrams have gone out.

use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::names::Leg;
use crate::process::RejectLog;
use crate::semaphore::{SemIpc, SemaphoreListener};
use crate::service::{EVENT_ID_MAX, MAX_LISTENERS, MAX_NODES_PER_SERVICE, MAX_NOTIFIERS, Namespace, Topic};
use crate::transport::{
    DatagramSocket, PeerAddress, Readiness, Sent, SocketError, Transport, remove_socket_dir, wait_readable,
};
use crate::wire::{Demux, MAX_DATAGRAM, Plain, encode};

/// The iceoryx2 service flavour of the stack (single-threaded ports).
pub type Ipc = ipc::Service;

/// The name of a process's second node, for its semaphore wake-up events, is its node's name with
/// this suffix.
pub const SEMAPHORE_NODE_SUFFIX: &str = "+semaphores";

/// What went wrong talking to iceoryx2. Messages name the service involved.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("cannot create iceoryx2 node `{node}`: {detail}")]
    Node { node: String, detail: String },
    #[error(
        "service `{service}` exists with a different payload layout ({detail}): a stale service \
         from an older build is still open; stop the processes of that build first"
    )]
    StaleLayout { service: String, detail: String },
    #[error("cannot open service `{service}`: {detail}")]
    Open { service: String, detail: String },
    #[error(transparent)]
    Timer(#[from] crate::semaphore::TimerError),
    #[error("cannot create a port on `{service}`: {detail}")]
    Port { service: String, detail: String },
    #[error("cannot send on `{service}`: {detail}")]
    Send { service: String, detail: String },
    #[error("cannot receive on `{service}`: {detail}")]
    Receive { service: String, detail: String },
    #[error(transparent)]
    Socket(#[from] SocketError),
    #[error("this process receives over {transport} as {endpoint}, it cannot wait as {requested}")]
    NotMyEndpoint {
        transport: Transport,
        endpoint: String,
        requested: String,
    },
}

/// Whose wake-up event a message triggers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    BodySim,
    MainProc,
    Leg(Leg),
}

impl Wake {
    fn path(self) -> String {
        match self {
            Wake::BodySim => "wake/body-sim".into(),
            Wake::MainProc => "wake/main-proc".into(),
            Wake::Leg(leg) => format!("wake/leg/{leg}"),
        }
    }

    /// The process's name in the stack (its iceoryx2 node is `hannibal/{ns}/{name}`).
    pub fn process_name(self) -> String {
        match self {
            Wake::BodySim => "body".into(),
            Wake::MainProc => "main".into(),
            Wake::Leg(leg) => format!("leg-{leg}"),
        }
    }
}

impl Topic {
    /// The process a message on this topic wakes, if any.
    pub fn wakes(self) -> Option<Wake> {
        match self {
            Topic::Sensor(leg) => Some(Wake::Leg(leg)),
            Topic::Servo | Topic::Gait | Topic::Fault => Some(Wake::BodySim),
            Topic::LegStatus | Topic::Body => Some(Wake::MainProc),
            // Findings wait in body-sim's queue for the gait command that follows them.
            Topic::Injury
            | Topic::Truth
            | Topic::Finding
            | Topic::FindingVerdict
            | Topic::AppliedFault
            | Topic::SensorInjury
            | Topic::LegLesion
            | Topic::ProcessRequest => None,
        }
    }

    /// The processes that act on this topic: over a socket transport, each gets one datagram per
    /// message. The process the topic wakes comes last, so that in lockstep the others have their
    /// copy before it reacts (the gait reaches the leg-procs before body-sim sends the next frame).
    pub fn socket_receivers(self) -> Vec<Wake> {
        match self {
            Topic::Sensor(leg) => vec![Wake::Leg(leg)],
            Topic::Servo | Topic::Finding => vec![Wake::BodySim],
            Topic::LegStatus | Topic::Injury | Topic::Body => vec![Wake::MainProc],
            Topic::Gait => Leg::ALL
                .iter()
                .map(|l| Wake::Leg(*l))
                .chain(std::iter::once(Wake::BodySim))
                .collect(),
            // Fault commands come from short-lived commands that do not know the stack's
            // transport: they stay on iceoryx2, and body-sim takes them in with every frame.
            Topic::Truth
            | Topic::FindingVerdict
            | Topic::AppliedFault
            | Topic::SensorInjury
            | Topic::LegLesion
            | Topic::Fault
            | Topic::ProcessRequest => Vec::new(),
        }
    }

    /// True for the topics that the launcher and the tests observe: they stay on iceoryx2 (without
    /// a wake-up event) whatever the transport.
    pub fn observed(self) -> bool {
        matches!(
            self,
            Topic::Truth
                | Topic::FindingVerdict
                | Topic::AppliedFault
                | Topic::SensorInjury
                | Topic::LegLesion
                | Topic::Gait
                | Topic::LegStatus
        )
    }
}

/// The iceoryx2 configuration of a namespace: the default configuration with the namespace's
/// file prefix, so nothing of one stack is visible to another.
pub fn namespace_config(ns: &Namespace) -> Config {
    let mut config = Config::default();
    config.global.prefix = FileName::new(ns.file_prefix().as_bytes()).expect("namespace prefixes are valid file names");
    config
}

/// How a process reacts to SIGINT/SIGTERM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signals {
    /// iceoryx2 records the signal; the process polls [`Bus::stop_requested`] (stack processes).
    Handle,
    /// iceoryx2 leaves signals alone (the launcher and commands, which install their own).
    Ignore,
}

/// One process's connection to the stack: an iceoryx2 node in the stack's namespace and, over a
/// socket transport, the process's datagram socket.
pub struct Bus {
    node: Node<Ipc>,
    /// The node of the semaphore wake-up events ([`Transport::Iceoryx2Sem`] only).
    semaphore_node: Option<Node<SemIpc>>,
    ns: Namespace,
    stop: Cell<bool>,
    transport: Transport,
    socket: Option<Rc<SocketPort>>,
}

/// A process's datagram socket and what it has received.
struct SocketPort {
    socket: DatagramSocket,
    /// The process it receives as (`None`: it only sends).
    endpoint: Option<Wake>,
    demux: RefCell<Demux>,
    /// A datagram of a topic that wakes this process arrived since the last wait.
    woken: Cell<bool>,
    rejected: RefCell<RejectLog>,
}

impl SocketPort {
    /// Takes every queued datagram off the socket into the per-topic queues.
    fn pump(&self) -> Result<(), BusError> {
        self.socket
            .receive_all(&mut self.demux.borrow_mut(), |accepted| match accepted {
                Ok(topic) => {
                    if self.endpoint.is_some() && topic.wakes() == self.endpoint {
                        self.woken.set(true);
                    }
                }
                Err(r) => self
                    .rejected
                    .borrow_mut()
                    .reject(&format_args!("{r} (on {})", self.socket.address())),
            })
            .map_err(|e| BusError::Receive {
                service: self.socket.address().to_string(),
                detail: e.to_string(),
            })
    }
}

/// Set by the stack's SIGINT/SIGTERM handler; stays set.
static STOP_SIGNALLED: AtomicBool = AtomicBool::new(false);

/// True once SIGINT or SIGTERM has come in (with the stack's handler installed by
/// [`Bus::open`]).
pub fn stop_signalled() -> bool {
    STOP_SIGNALLED.load(Ordering::SeqCst)
}

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP_SIGNALLED.store(true, Ordering::SeqCst);
}

/// Puts the stack's SIGINT and SIGTERM handler in place (once per process, after iceoryx2 has
/// installed its own), without `SA_RESTART` as iceoryx2's is, so that a stop signal still ends a
/// blocking wait at once. iceoryx2 keeps only the last signal any of its handlers caught (SIGCONT,
/// SIGURG, SIGPROF among them), and reading it clears it: a SIGCONT caught after a SIGTERM and
/// before the process next looked (the launcher sends one after each SIGTERM, for a stopped
/// process) lost the stop, and the process ran on until it was killed.
fn install_stop_handler() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // (The handler stores to an atomic, which is async-signal-safe.)
            crate::semaphore::install_signal_handler(signal, on_stop_signal, "the stop signal handler");
        }
    });
}

impl Bus {
    /// Creates the node `hannibal/{ns}/{process}` (iceoryx2 only: launchers, observers, commands).
    pub fn open(ns: &Namespace, process: &str, signals: Signals) -> Result<Self, BusError> {
        Self::open_with(ns, process, signals, Transport::Iceoryx2, None)
    }

    /// Creates the node `hannibal/{ns}/{process}`; over a socket transport also binds the socket
    /// of `endpoint` (the process it receives as), or opens a send-only socket without one.
    pub fn open_with(
        ns: &Namespace,
        process: &str,
        signals: Signals,
        transport: Transport,
        endpoint: Option<Wake>,
    ) -> Result<Self, BusError> {
        let node_name = ns.node_name(process);
        let err = |detail: String| BusError::Node {
            node: node_name.clone(),
            detail,
        };
        let name = NodeName::new(&node_name).map_err(|e| err(format!("{e:?}")))?;
        let mode = match signals {
            Signals::Handle => SignalHandlingMode::HandleTerminationRequests,
            Signals::Ignore => SignalHandlingMode::Disabled,
        };
        let node = NodeBuilder::new()
            .name(&name)
            .config(&namespace_config(ns))
            .signal_handling_mode(mode)
            .create::<Ipc>()
            .map_err(|e| err(format!("{e:?}")))?;
        let semaphore_node = if transport.wakes_by_semaphore() {
            let name = format!("{node_name}{SEMAPHORE_NODE_SUFFIX}");
            let e = |detail: String| BusError::Node {
                node: name.clone(),
                detail,
            };
            Some(
                NodeBuilder::new()
                    .name(&NodeName::new(&name).map_err(|x| e(format!("{x:?}")))?)
                    .config(&namespace_config(ns))
                    // Signals are the process node's.
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<SemIpc>()
                    .map_err(|x| e(format!("{x:?}")))?,
            )
        } else {
            None
        };
        let socket = if transport.is_socket() {
            let socket = match endpoint {
                Some(e) => DatagramSocket::bind(transport, ns, e)?,
                None => DatagramSocket::unbound(transport)?,
            };
            Some(Rc::new(SocketPort {
                socket,
                endpoint,
                demux: RefCell::new(Demux::default()),
                woken: Cell::new(false),
                rejected: RefCell::new(RejectLog::default()),
            }))
        } else {
            None
        };
        let bus = Bus {
            node,
            semaphore_node,
            ns: ns.clone(),
            stop: Cell::new(false),
            transport,
            socket,
        };
        if signals == Signals::Handle {
            // The first wait installs iceoryx2's signal handler (and reports a stop that came
            // before); the stack's own handler then takes SIGINT and SIGTERM over.
            let _ = bus.stop_requested();
            install_stop_handler();
        }
        Ok(bus)
    }

    pub fn namespace(&self) -> &Namespace {
        &self.ns
    }

    /// What carries the control topics.
    pub fn transport(&self) -> Transport {
        self.transport
    }

    /// True once SIGINT or SIGTERM has been received (stays true).
    pub fn stop_requested(&self) -> bool {
        if !self.stop.get() && stop_signalled() {
            self.stop.set(true);
        }
        if !self.stop.get()
            && matches!(
                self.node.wait(Duration::ZERO),
                Err(NodeWaitFailure::TerminationRequest | NodeWaitFailure::Interrupt)
            )
        {
            self.stop.set(true);
        }
        self.stop.get()
    }

    /// Removes what dead nodes of this namespace left behind (after a SIGKILL), as far as iceoryx2
    /// cleans it: the semaphore of a dead listener stays in /dev/shm (2 KB) until
    /// [`remove_namespace_leftovers`] after the last process.
    pub fn cleanup_dead_nodes(&self) -> usize {
        self.node.try_cleanup_dead_nodes().cleanups as usize
    }

    fn pubsub<T: Debug + ZeroCopySend + Plain>(
        &self,
        topic: Topic,
    ) -> Result<
        (
            String,
            iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
        ),
        BusError,
    > {
        let service = self.ns.service_name(topic);
        let qos = topic.qos();
        let name = ServiceName::new(&service).map_err(|e| BusError::Open {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        let factory = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(qos.publishers)
            .max_subscribers(qos.subscribers)
            .max_nodes(MAX_NODES_PER_SERVICE)
            .history_size(qos.history)
            .subscriber_max_buffer_size(qos.buffer)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| {
                let detail = format!("{e:?}");
                if detail.contains("IncompatibleTypes") {
                    BusError::StaleLayout {
                        service: service.clone(),
                        detail,
                    }
                } else {
                    BusError::Open {
                        service: service.clone(),
                        detail,
                    }
                }
            })?;
        Ok((service, factory))
    }

    /// The service of a wake-up event; the semaphore flavour has its own path, so that the two
    /// flavours never open each other's service.
    fn wake_service(&self, wake: Wake) -> String {
        match self.semaphore_node {
            Some(_) => self.ns.path_name(&format!("{}/semaphore", wake.path())),
            None => self.ns.path_name(&wake.path()),
        }
    }

    /// The node the wake-up events are opened on.
    fn event_node(&self) -> EventNode<'_> {
        match &self.semaphore_node {
            Some(node) => EventNode::Semaphore(node),
            None => EventNode::Datagram(&self.node),
        }
    }

    /// A publisher on `topic` that also wakes the topic's receiver.
    pub fn outbox<T: Debug + ZeroCopySend + Plain>(&self, topic: Topic) -> Result<Outbox<T>, BusError> {
        let service = self.ns.service_name(topic);
        let datagrams = match &self.socket {
            Some(port) if !topic.socket_receivers().is_empty() => Some(DatagramOut {
                port: port.clone(),
                receivers: topic
                    .socket_receivers()
                    .into_iter()
                    .map(|w| {
                        Ok(Receiver {
                            address: PeerAddress::of(self.transport, &self.ns, w)?,
                            congested: Cell::new(false),
                            dropped: Cell::new(0),
                        })
                    })
                    .collect::<Result<_, SocketError>>()?,
            }),
            _ => None,
        };
        // Over iceoryx2 every topic; over sockets the observed ones (and any without receivers).
        let on_iceoryx2 = datagrams.is_none() || topic.observed();
        let publisher = if on_iceoryx2 {
            let (_, factory) = self.pubsub::<T>(topic)?;
            Some(factory.publisher_builder().create().map_err(|e| BusError::Port {
                service: service.clone(),
                detail: format!("{e:?}"),
            })?)
        } else {
            None
        };
        let notifier = match (&datagrams, topic.wakes()) {
            (None, Some(w)) => Some(self.event_node().notifier(&self.wake_service(w))?),
            _ => None,
        };
        Ok(Outbox {
            publisher,
            notifier,
            datagrams,
            topic,
            service,
        })
    }

    /// A subscriber on `topic`: over a socket transport, the topic's queue of this process's socket
    /// if this process is one of the topic's receivers, else the topic's iceoryx2 service.
    pub fn inbox<T: Debug + ZeroCopySend + Plain>(&self, topic: Topic) -> Result<Inbox<T>, BusError> {
        if let Some(port) = &self.socket
            && let Some(me) = port.endpoint
            && topic.socket_receivers().contains(&me)
        {
            let service = format!("{} ({})", self.ns.service_name(topic), port.socket.address());
            port.demux
                .borrow_mut()
                .register::<T>(topic, topic.qos().buffer)
                .map_err(|e| BusError::Port {
                    service: service.clone(),
                    detail: e.to_string(),
                })?;
            return Ok(Inbox {
                source: Source::Datagrams(port.clone(), topic),
                service,
            });
        }
        let (service, factory) = self.pubsub::<T>(topic)?;
        let subscriber = factory.subscriber_builder().create().map_err(|e| BusError::Port {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        Ok(Inbox {
            source: Source::Shm(subscriber),
            service,
        })
    }

    /// The wake-up event this process blocks on (over a socket transport: its socket, which must
    /// be the endpoint `wake` the bus was opened as).
    pub fn waker(&self, wake: Wake) -> Result<Waker, BusError> {
        if let Some(port) = &self.socket {
            if port.endpoint != Some(wake) {
                return Err(BusError::NotMyEndpoint {
                    transport: self.transport,
                    endpoint: port.endpoint.map_or("a send-only socket".into(), Wake::process_name),
                    requested: wake.process_name(),
                });
            }
            return Ok(Waker {
                kind: WakerKind::Socket(port.clone()),
                look_first: Duration::ZERO,
            });
        }
        Ok(Waker {
            kind: WakerKind::Event(self.event_node().listener(&self.wake_service(wake))?),
            look_first: Duration::ZERO,
        })
    }
}

/// Opens (or creates) the event service `service` on `node`, of the node's flavour.
fn event_service<S: iceoryx2::service::Service>(
    node: &Node<S>,
    service: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, BusError> {
    let e = |detail: String| BusError::Open {
        service: service.to_string(),
        detail,
    };
    let name = ServiceName::new(service).map_err(|x| e(format!("{x:?}")))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_LISTENERS)
        .max_nodes(MAX_NODES_PER_SERVICE)
        .event_id_max_value(EVENT_ID_MAX)
        .open_or_create()
        .map_err(|x| e(format!("{x:?}")))
}

/// A node to open wake-up events on; its flavour decides theirs.
#[derive(Clone, Copy)]
pub enum EventNode<'a> {
    /// iceoryx2's default event: a Unix datagram per notification.
    Datagram(&'a Node<Ipc>),
    /// A semaphore in shared memory ([`crate::semaphore`]).
    Semaphore(&'a Node<SemIpc>),
}

impl EventNode<'_> {
    /// A notifier of the event service `service`.
    pub fn notifier(self, service: &str) -> Result<WakeNotifier, BusError> {
        let e = |x: &dyn Debug| BusError::Port {
            service: service.to_string(),
            detail: format!("{x:?}"),
        };
        Ok(match self {
            EventNode::Datagram(node) => WakeNotifier::Datagram(
                event_service(node, service)?
                    .notifier_builder()
                    .create()
                    .map_err(|x| e(&x))?,
            ),
            EventNode::Semaphore(node) => WakeNotifier::Semaphore(
                event_service(node, service)?
                    .notifier_builder()
                    .create()
                    .map_err(|x| e(&x))?,
            ),
        })
    }

    /// A listener of the event service `service` (to be waited on by the calling thread).
    pub fn listener(self, service: &str) -> Result<WakeListener, BusError> {
        let e = |x: &dyn Debug| BusError::Port {
            service: service.to_string(),
            detail: format!("{x:?}"),
        };
        Ok(match self {
            EventNode::Datagram(node) => WakeListener::Datagram(Box::new(
                event_service(node, service)?
                    .listener_builder()
                    .create()
                    .map_err(|x| e(&x))?,
            )),
            EventNode::Semaphore(node) => {
                let listener = event_service(node, service)?
                    .listener_builder()
                    .create()
                    .map_err(|x| e(&x))?;
                WakeListener::Semaphore(Box::new(SemaphoreListener::new(listener)?))
            }
        })
    }
}

/// The listener of a wake-up event, of either flavour.
pub enum WakeListener {
    Datagram(Box<Listener<Ipc>>),
    Semaphore(Box<SemaphoreListener>),
}

impl WakeListener {
    /// Blocks until notified, `timeout`, or a signal; drains every pending notification.
    pub fn wait(&self, timeout: Duration) -> Woken {
        match self {
            WakeListener::Datagram(listener) => wait_listener(listener, timeout),
            WakeListener::Semaphore(listener) => listener.wait(timeout),
        }
    }

    /// Takes in pending notifications without blocking: `None` if there were none.
    pub fn poll(&self) -> Option<Woken> {
        match self {
            WakeListener::Datagram(listener) => poll_listener(listener),
            WakeListener::Semaphore(listener) => listener.poll(),
        }
    }
}

/// The notifier of a wake-up event, of either flavour.
pub enum WakeNotifier {
    /// iceoryx2's default event: a Unix datagram.
    Datagram(Notifier<Ipc>),
    /// A semaphore in shared memory.
    Semaphore(Notifier<SemIpc>),
}

impl WakeNotifier {
    /// Wakes the listener (a notification to an already notified listener adds nothing).
    pub fn notify(&self) -> Result<(), String> {
        match self {
            WakeNotifier::Datagram(n) => n.notify().map(|_| ()).map_err(|e| format!("{e:?}")),
            WakeNotifier::Semaphore(n) => n.notify().map(|_| ()).map_err(|e| format!("{e:?}")),
        }
    }
}

/// One receiver of an outbox's datagrams.
struct Receiver {
    address: PeerAddress,
    /// Its queue was full and a wait for room timed out: later datagrams to it are dropped at
    /// once until one goes through.
    congested: Cell<bool>,
    dropped: Cell<u64>,
}

/// The socket side of an outbox.
struct DatagramOut {
    port: Rc<SocketPort>,
    receivers: Vec<Receiver>,
}

impl DatagramOut {
    fn send(&self, service: &str, bytes: &[u8]) -> Result<(), BusError> {
        let socket = &self.port.socket;
        let err = |e: std::io::Error, r: &Receiver| BusError::Send {
            service: format!("{service} (to {})", r.address),
            detail: e.to_string(),
        };
        for r in &self.receivers {
            let mut sent = socket.send_to(&r.address, bytes, false).map_err(|e| err(e, r))?;
            if sent == Sent::Full && !r.congested.get() {
                sent = socket.send_to(&r.address, bytes, true).map_err(|e| err(e, r))?;
            }
            match sent {
                Sent::Delivered => {
                    if r.congested.replace(false) {
                        tracing::info!(
                            receiver = %r.address,
                            dropped = r.dropped.get(),
                            "{service}: the receiver reads again"
                        );
                    }
                }
                Sent::Full => {
                    r.dropped.set(r.dropped.get() + 1);
                    if !r.congested.replace(true) {
                        tracing::warn!(
                            receiver = %r.address,
                            "{service}: the receiver's socket queue stays full; dropping its datagrams until it reads again"
                        );
                    }
                }
                // Nobody listens there (the receiver is not running), as with no subscriber.
                Sent::NoReceiver => {}
            }
        }
        Ok(())
    }
}

/// Publishes one topic and wakes its receiver.
pub struct Outbox<T: Debug + ZeroCopySend + 'static> {
    publisher: Option<Publisher<Ipc, T, ()>>,
    notifier: Option<WakeNotifier>,
    datagrams: Option<DatagramOut>,
    topic: Topic,
    service: String,
}

impl<T: Debug + ZeroCopySend + Plain> Outbox<T> {
    /// Publishes `message` and notifies the receiver.
    pub fn send(&self, message: T) -> Result<(), BusError> {
        self.publish(message)?;
        self.wake()
    }

    /// Publishes `message` without waking anyone (several messages, then one [`Self::wake`]).
    /// Over a socket transport each datagram itself wakes its receiver, if the topic wakes it.
    pub fn publish(&self, message: T) -> Result<(), BusError> {
        if let Some(d) = &self.datagrams {
            let mut buf = [0u8; MAX_DATAGRAM];
            d.send(&self.service, encode(self.topic, &message, &mut buf))?;
        }
        if let Some(p) = &self.publisher {
            p.send_copy(message).map(|_| ()).map_err(|e| BusError::Send {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })?;
        }
        Ok(())
    }

    /// Connects to receivers that subscribed since the last send, handing them the topic's
    /// history (iceoryx2 does so only when the publisher sends or is asked to): a sender that
    /// sends once and waits for an answer calls it while it waits.
    pub fn connect_late_receivers(&self) -> Result<(), BusError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        if let Some(p) = &self.publisher {
            p.update_connections().map_err(|e| BusError::Send {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })?;
        }
        Ok(())
    }

    /// Wakes the receiver.
    pub fn wake(&self) -> Result<(), BusError> {
        if let Some(n) = &self.notifier {
            n.notify().map_err(|detail| BusError::Send {
                service: self.service.clone(),
                detail,
            })?;
        }
        Ok(())
    }
}

enum Source<T: Debug + ZeroCopySend + 'static> {
    Shm(Subscriber<Ipc, T, ()>),
    Datagrams(Rc<SocketPort>, Topic),
}

/// Reads one topic.
pub struct Inbox<T: Debug + ZeroCopySend + 'static> {
    source: Source<T>,
    service: String,
}

impl<T: Debug + ZeroCopySend + Plain> Inbox<T> {
    /// The next queued message, if any.
    pub fn receive(&self) -> Result<Option<T>, BusError> {
        match &self.source {
            Source::Shm(subscriber) => match subscriber.receive() {
                Ok(sample) => Ok(sample.map(|s| *s.payload())),
                Err(e) => Err(BusError::Receive {
                    service: self.service.clone(),
                    detail: format!("{e:?}"),
                }),
            },
            Source::Datagrams(port, topic) => {
                if let Some(m) = port.demux.borrow_mut().pop::<T>(*topic) {
                    return Ok(Some(m));
                }
                port.pump()?;
                Ok(port.demux.borrow_mut().pop::<T>(*topic))
            }
        }
    }

    /// Drains the queue, returning the newest message.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut newest = None;
        while let Some(m) = self.receive()? {
            newest = Some(m);
        }
        Ok(newest)
    }

    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Why [`Waker::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woken {
    /// Something was published for this process.
    Notified,
    /// The timeout passed.
    TimedOut,
    /// A signal interrupted the wait.
    Interrupted,
}

/// Shorter waits poll instead of blocking in the kernel (see [`wait_listener`]).
pub const MIN_BLOCKING_WAIT: Duration = Duration::from_micros(5);

/// Blocks on an iceoryx2 listener until notified, `timeout`, or a signal; drains every pending
/// notification.
///
/// The wait is `ppoll(2)` on the listener's file descriptor, then a non-blocking `try_wait`.
/// iceoryx2 0.10's own `Listener::timed_wait` is a blocking receive with a socket timeout, which
/// the kernel counts in scheduler ticks: a timeout below a tick sleeps a whole tick or two
/// (milliseconds), and one that rounds down to zero microseconds blocks forever. Waits shorter
/// than [`MIN_BLOCKING_WAIT`] do not block at all: they sleep and poll.
pub fn wait_listener(listener: &Listener<Ipc>, timeout: Duration) -> Woken {
    // First take in what is pending. This is not only a shortcut: a notifier sends no datagram
    // while the event is already notified, and a notification that raced with the last drain can
    // leave it notified with its datagram already read; only this check sees such a notification
    // (the descriptor does not), as iceoryx2's own waits check before they block.
    if let Some(w) = poll_listener(listener) {
        return w;
    }
    if timeout < MIN_BLOCKING_WAIT {
        std::thread::sleep(timeout);
        return poll_listener(listener).unwrap_or(Woken::TimedOut);
    }
    // SAFETY: the descriptor belongs to the listener, stays the same for its whole life (which
    // outlasts this call), and is only polled here, never closed or read.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Woken::TimedOut;
        }
        match wait_readable(fd, left) {
            Readiness::Interrupted => return Woken::Interrupted,
            Readiness::TimedOut => return poll_listener(listener).unwrap_or(Woken::TimedOut),
            // Readable without a new notification (its events already taken in): wait on.
            Readiness::Readable => {
                if let Some(w) = poll_listener(listener) {
                    return w;
                }
            }
        }
    }
}

fn poll_listener(listener: &Listener<Ipc>) -> Option<Woken> {
    match listener.try_wait(|_| {}) {
        Ok(0) => None,
        Ok(_) => Some(Woken::Notified),
        Err(_) => Some(Woken::Interrupted),
    }
}

enum WakerKind {
    Event(WakeListener),
    Socket(Rc<SocketPort>),
}

/// The one event a process blocks on.
pub struct Waker {
    kind: WakerKind,
    /// Each wait first looks for a notification without blocking, yielding the CPU between looks,
    /// for up to this long (zero: it blocks at once). See [`Waker::looking_first`].
    look_first: Duration,
}

impl Waker {
    /// This waker, each of its waits first looking for a notification without blocking for up to
    /// `look_first`, yielding the CPU between looks, and only then blocking: the CPU stays awake
    /// for an input that comes soon (a halted CPU can take tens of microseconds to wake), at the
    /// price of the CPU time spent looking.
    pub fn looking_first(self, look_first: Duration) -> Self {
        Waker { look_first, ..self }
    }

    /// Waits until notified, `timeout`, or a signal (after looking first, if it does); drains
    /// every pending notification.
    pub fn wait(&self, timeout: Duration) -> Woken {
        if self.look_first.is_zero() {
            return self.block(timeout);
        }
        let start = Instant::now();
        let look_until = start + self.look_first.min(timeout);
        loop {
            if let Some(w) = self.look() {
                return w;
            }
            // A stop signal that came while looking has no wait left to interrupt.
            if stop_signalled() {
                return Woken::Interrupted;
            }
            if Instant::now() >= look_until {
                break;
            }
            std::thread::yield_now();
        }
        self.block(timeout.saturating_sub(start.elapsed()))
    }

    /// Blocks until notified or `timeout`; drains every pending notification.
    fn block(&self, timeout: Duration) -> Woken {
        match &self.kind {
            WakerKind::Event(listener) => listener.wait(timeout),
            WakerKind::Socket(port) => Self::wait_socket(port, timeout),
        }
    }

    /// Waits for a datagram of a topic that wakes this process (others are queued and waited past).
    fn wait_socket(port: &SocketPort, timeout: Duration) -> Woken {
        let deadline = Instant::now() + timeout;
        let mut first = true;
        loop {
            // Set by a receive that already took such a datagram in.
            if port.woken.replace(false) {
                return Woken::Notified;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            // The first pass always looks (a zero timeout polls).
            if left.is_zero() && !first {
                return Woken::TimedOut;
            }
            first = false;
            match port.socket.wait_readable(left) {
                Readiness::Readable => {
                    if let Err(e) = port.pump() {
                        tracing::warn!("{e}");
                    }
                }
                Readiness::TimedOut => return Woken::TimedOut,
                Readiness::Interrupted => return Woken::Interrupted,
            }
        }
    }

    /// Waits for an input expected at `due`, woken ahead of it: blocks until `ahead` before `due`
    /// (a notification before then returns at once), then looks for a notification without
    /// blocking, yielding the CPU between looks, until `window` after `due`, so that the CPU is
    /// awake when the input comes; then blocks again until `timeout` (from now) is over.
    pub fn wait_due(&self, due: Instant, ahead: Duration, window: Duration, timeout: Duration) -> Woken {
        let start = Instant::now();
        let end = start + timeout;
        let look_from = due.checked_sub(ahead).unwrap_or(start).clamp(start, end);
        let first = self.wait(look_from - start);
        if first != Woken::TimedOut {
            return first;
        }
        let look_until = (due + window).min(end);
        while Instant::now() < look_until {
            match self.look() {
                Some(w) => return w,
                None => std::thread::yield_now(),
            }
        }
        self.wait(end.saturating_duration_since(Instant::now()))
    }

    /// One look for a notification, without blocking.
    fn look(&self) -> Option<Woken> {
        match &self.kind {
            WakerKind::Event(listener) => listener.poll(),
            WakerKind::Socket(port) => match Self::wait_socket(port, Duration::ZERO) {
                Woken::TimedOut => None,
                woken => Some(woken),
            },
        }
    }

    /// Drains pending notifications without blocking.
    pub fn drain(&self) {
        match &self.kind {
            WakerKind::Event(listener) => {
                let _ = listener.poll();
            }
            WakerKind::Socket(port) => {
                let _ = port.pump();
                port.woken.set(false);
            }
        }
    }
}

/// Waking ahead of periodic frames: a process that knows when its next frame is due (the last
/// one's CLOCK_MONOTONIC stamp plus the frame period) waits for it with [`Waker::wait_due`];
/// without a lead, or before the first frame, it blocks on its event as usual.
#[derive(Debug, Clone, Copy)]
pub struct FrameWake {
    /// How long before the due time it stops blocking, and how long after it it goes on looking;
    /// `None`: never woken ahead.
    ahead: Option<(Duration, Duration)>,
    period_ns: u64,
    next_due_ns: Option<u64>,
}

impl FrameWake {
    /// Woken `ahead` before each frame and looking until `window` after it (a zero `ahead`: never
    /// woken ahead), for frames every `period`.
    pub fn new(ahead: Duration, window: Duration, period: Duration) -> Self {
        FrameWake {
            ahead: (!ahead.is_zero()).then_some((ahead, window)),
            period_ns: period.as_nanos() as u64,
            next_due_ns: None,
        }
    }

    /// Never woken ahead (lockstep: frames come when the others are done, not on a clock).
    pub fn off() -> Self {
        Self::new(Duration::ZERO, Duration::ZERO, Duration::ZERO)
    }

    /// A frame stamped `mono_ns` (CLOCK_MONOTONIC) came: the next is due a period later.
    pub fn frame_seen(&mut self, mono_ns: u64) {
        self.next_due_ns = Some(mono_ns.saturating_add(self.period_ns));
    }

    /// Waits on `waker` for the next frame, at most `timeout`.
    pub fn wait(&self, waker: &Waker, timeout: Duration) -> Woken {
        match (self.ahead, self.next_due_ns) {
            (Some((ahead, window)), Some(due)) => {
                waker.wait_due(crate::instant_at_monotonic_ns(due), ahead, window, timeout)
            }
            _ => waker.wait(timeout),
        }
    }
}

/// One iceoryx2 node of a namespace, as listed by [`list_nodes`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The node name without the `hannibal/{ns}/` part (`body`, `leg-L1`, ...).
    pub process: String,
    pub pid: i32,
    pub alive: bool,
}

/// Every node of the namespace, alive or dead (does not clean anything up).
pub fn list_nodes(ns: &Namespace) -> Vec<NodeInfo> {
    let prefix = ns.node_name("");
    let mut nodes = Vec::new();
    let _ = Node::<Ipc>::list(&namespace_config(ns), |state| {
        let (view_details, alive) = match &state {
            NodeState::Alive(v) => (v.details().clone(), true),
            NodeState::Dead(v) => (v.details().clone(), false),
            _ => (None, false),
        };
        if let Some(d) = view_details {
            let name = d.name().to_string();
            if let Some(process) = name.strip_prefix(&prefix)
                && !process.ends_with(SEMAPHORE_NODE_SUFFIX)
            {
                nodes.push(NodeInfo {
                    process: process.to_string(),
                    pid: d.process_id().value(),
                    alive,
                });
            }
        }
        CallbackProgression::Continue
    });
    nodes.sort_by(|a, b| a.process.cmp(&b.process));
    nodes
}

/// After the last process of a namespace is gone: removes what dead nodes left behind, then every
/// file of the namespace in /dev/shm (its persistent node counter, and what iceoryx2 does not clean
/// after a SIGKILL) and its socket folder (socket transports), so nothing of the namespace remains.
/// Does nothing while a node of the namespace is alive. Returns true if the namespace is clean.
pub fn remove_namespace_leftovers(ns: &Namespace) -> bool {
    let config = namespace_config(ns);
    let mut any_alive = false;
    let _ = Node::<Ipc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => any_alive = true,
            NodeState::Dead(v) => {
                let _ = v.try_remove_stale_resources();
            }
            _ => {}
        }
        CallbackProgression::Continue
    });
    if any_alive {
        return false;
    }
    remove_socket_dir(ns);
    remove_stale_node_files(ns, &config);
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            // The node counter, and what iceoryx2 itself does not clean after a SIGKILL (the
            // semaphore event of a dead listener, `.event_mgmt`).
            if is_namespace_file(ns, &entry.file_name().to_string_lossy()) {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    true
}

/// Removes what a dead node of `ns` whose clean-up was done only in part leaves in iceoryx2's
/// node folder, where [`Node::list`] no longer sees a node (seen when the eight processes of a set
/// exit at once and each cleans up the nodes of processes killed earlier): `{prefix}{node id}.*`
/// monitor files, and in a `{node id}/` folder its details and service tags, every file named
/// with the namespace's prefix. Called only when no node of the namespace is alive.
fn remove_stale_node_files(ns: &Namespace, config: &Config) {
    let nodes =
        std::path::PathBuf::from(config.global.root_path().to_string()).join(config.global.node.directory.to_string());
    let prefix = ns.file_prefix();
    let is_node_id = |id: &str| !id.is_empty() && id.bytes().all(|b| b.is_ascii_digit());
    let Ok(entries) = std::fs::read_dir(&nodes) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        if is_node_id(&name) {
            // A node's folder: ours if it holds files of the namespace, and then removed once
            // empty (an empty one may be another namespace's node being created).
            let mut ours = false;
            if let Ok(files) = std::fs::read_dir(entry.path()) {
                for file in files.flatten() {
                    if file.file_name().to_string_lossy().starts_with(&prefix) {
                        ours |= std::fs::remove_file(file.path()).is_ok();
                    }
                }
            }
            if ours {
                let _ = std::fs::remove_dir(entry.path());
            }
        } else if let Some((id, _)) = name.strip_prefix(&prefix).and_then(|rest| rest.split_once('.'))
            && is_node_id(id)
        {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// True for a file iceoryx2 made for namespace `ns`: the namespace's prefix, then the 40 hex
/// digits of a hash and `_` or `.`. (The prefix alone would also match the files of a namespace
/// whose name starts with this one's and `_`: `a` and `a_b`.)
fn is_namespace_file(ns: &Namespace, name: &str) -> bool {
    const HASH_DIGITS: usize = 40;
    name.strip_prefix(&ns.file_prefix()).is_some_and(|rest| {
        rest.len() > HASH_DIGITS
            && rest.as_bytes()[..HASH_DIGITS].iter().all(u8::is_ascii_hexdigit)
            && matches!(rest.as_bytes()[HASH_DIGITS], b'_' | b'.')
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Guards the clean-up of namespace `a` that removed the files of a running `a_b`.
    #[test]
    fn a_namespace_clean_up_leaves_the_files_of_a_namespace_named_like_it() {
        let ns = Namespace::new(&format!("unit-pfx-{}", std::process::id())).unwrap();
        let hash = "ab8ac41da13d94ecbca0bad6b9dd636261ec071b";
        let ours = format!("{}{hash}_713054036286037006449985470402.event_mgmt", ns.file_prefix());
        let theirs = format!("{}x_{hash}_node.0_10_0.global_mgmt", ns.file_prefix());
        assert!(is_namespace_file(&ns, &ours));
        assert!(!is_namespace_file(&ns, &theirs), "a file of namespace {ns}_x");
        assert!(!is_namespace_file(&ns, &format!("{}{}", ns.file_prefix(), &hash[..20])));
        let dir = std::path::Path::new("/dev/shm");
        std::fs::write(dir.join(&ours), b"").unwrap();
        std::fs::write(dir.join(&theirs), b"").unwrap();
        assert!(remove_namespace_leftovers(&ns));
        assert!(!dir.join(&ours).exists());
        assert!(dir.join(&theirs).exists());
        std::fs::remove_file(dir.join(&theirs)).unwrap();
    }

    /// Guards the clean-up of a node that died and was cleaned up only in part: its files in
    /// iceoryx2's node folder go, another namespace's stay.
    #[test]
    fn a_half_cleaned_dead_node_leaves_nothing_of_its_namespace() {
        let ns = Namespace::new(&format!("unit-node-{}", std::process::id())).unwrap();
        let config = namespace_config(&ns);
        let nodes = std::path::PathBuf::from(config.global.root_path().to_string())
            .join(config.global.node.directory.to_string());
        std::fs::create_dir_all(&nodes).unwrap();
        let id = format!("9{}", std::process::id());
        let monitor = nodes.join(format!("{}{id}.node_monitor", ns.file_prefix()));
        let folder = nodes.join(&id);
        std::fs::create_dir_all(&folder).unwrap();
        let details = folder.join(format!("{}node.details", ns.file_prefix()));
        let other = nodes.join(format!("{}x_{id}.node_monitor", ns.file_prefix()));
        for f in [&monitor, &details, &other] {
            std::fs::write(f, b"").unwrap();
        }
        assert!(remove_namespace_leftovers(&ns));
        assert!(!monitor.exists() && !details.exists() && !folder.exists());
        assert!(other.exists(), "a file of namespace {ns}_x");
        std::fs::remove_file(other).unwrap();
    }

    /// Guards the paced-mode stall: a receive timeout that rounds down to zero blocked forever.
    #[test]
    fn a_wait_shorter_than_a_microsecond_times_out() {
        let ns = Namespace::new(&format!("unit-waker-{}", std::process::id())).unwrap();
        {
            let bus = Bus::open(&ns, "waker-test", Signals::Ignore).unwrap();
            let waker = bus.waker(Wake::MainProc).unwrap();
            assert_eq!(waker.wait(Duration::from_nanos(300)), Woken::TimedOut);
            assert_eq!(waker.wait(Duration::ZERO), Woken::TimedOut);
            let status = bus.outbox::<crate::msg::LegStatus>(Topic::LegStatus).unwrap();
            status.send(crate::msg::LegStatus::default()).unwrap();
            assert_eq!(waker.wait(Duration::from_nanos(300)), Woken::Notified);
            assert_eq!(
                waker.wait(Duration::from_millis(2)),
                Woken::TimedOut,
                "the notification was drained"
            );
        }
        assert!(remove_namespace_leftovers(&ns));
    }

    use crate::msg::{GaitCommand, LegStatus, SensorFrame, ServoCommand, Stamp};
    use crate::transport::{DatagramSocket, socket_dir};

    fn servo(leg: Leg, seq: u64) -> ServoCommand {
        ServoCommand {
            stamp: Stamp {
                seq,
                ..Default::default()
            },
            leg: leg as u8,
            ..Default::default()
        }
    }

    /// Two processes of one namespace over a socket transport: body-sim and leg-proc L1.
    fn socket_pair(transport: Transport, tag: &str) -> (Namespace, Bus, Bus) {
        let ns = Namespace::new(&format!("unit-{tag}-{}", std::process::id())).unwrap();
        let body = Bus::open_with(&ns, "body", Signals::Ignore, transport, Some(Wake::BodySim)).unwrap();
        let leg = Bus::open_with(&ns, "leg-L1", Signals::Ignore, transport, Some(Wake::Leg(Leg::L1))).unwrap();
        (ns, body, leg)
    }

    #[test]
    fn over_sockets_a_message_reaches_and_wakes_its_receiver() {
        for transport in [Transport::Udp, Transport::Unix] {
            let (ns, body, leg) = socket_pair(transport, &format!("sock-{transport}"));
            {
                let body_wake = body.waker(Wake::BodySim).unwrap();
                let servo_in = body.inbox::<ServoCommand>(Topic::Servo).unwrap();
                let frames_out = body.outbox::<SensorFrame>(Topic::Sensor(Leg::L1)).unwrap();
                let leg_wake = leg.waker(Wake::Leg(Leg::L1)).unwrap();
                let frames_in = leg.inbox::<SensorFrame>(Topic::Sensor(Leg::L1)).unwrap();
                let servo_out = leg.outbox::<ServoCommand>(Topic::Servo).unwrap();

                assert_eq!(body_wake.wait(Duration::from_micros(300)), Woken::TimedOut);
                let frame = SensorFrame {
                    leg: 0,
                    ..Default::default()
                };
                frames_out.send(frame).unwrap();
                // A wait without timeout sees what is queued (Unix sockets deliver during the
                // send; over UDP on loopback it may take a moment, so there wait for it).
                if transport == Transport::Unix {
                    assert_eq!(leg_wake.wait(Duration::ZERO), Woken::Notified);
                    frames_out.send(frame).unwrap();
                }
                assert_eq!(leg_wake.wait(Duration::from_secs(5)), Woken::Notified, "{transport}");
                assert_eq!(frames_in.receive().unwrap().map(|f| f.leg), Some(0));
                servo_out.send(servo(Leg::L1, 7)).unwrap();
                assert_eq!(body_wake.wait(Duration::from_secs(5)), Woken::Notified, "{transport}");
                assert_eq!(servo_in.latest().unwrap(), Some(servo(Leg::L1, 7)));
                assert_eq!(body_wake.wait(Duration::from_millis(2)), Woken::TimedOut, "drained");
                // A waker of another process's endpoint is refused.
                assert!(matches!(
                    body.waker(Wake::MainProc),
                    Err(BusError::NotMyEndpoint { .. })
                ));
            }
            drop((body, leg));
            assert!(remove_namespace_leftovers(&ns));
            assert!(!socket_dir(&ns).exists());
        }
    }

    #[test]
    fn over_sockets_the_gait_is_queued_for_a_leg_without_waking_it() {
        let (ns, body, leg) = socket_pair(Transport::Unix, "gait");
        {
            let main = Bus::open_with(&ns, "main", Signals::Ignore, Transport::Unix, Some(Wake::MainProc)).unwrap();
            let gait_out = main.outbox::<GaitCommand>(Topic::Gait).unwrap();
            let leg_wake = leg.waker(Wake::Leg(Leg::L1)).unwrap();
            let leg_gait = leg.inbox::<GaitCommand>(Topic::Gait).unwrap();
            let body_wake = body.waker(Wake::BodySim).unwrap();
            let body_gait = body.inbox::<GaitCommand>(Topic::Gait).unwrap();
            // An observer on iceoryx2 still sees the gait.
            let observer = Bus::open(&ns, "observer", Signals::Ignore).unwrap();
            let observed = observer.inbox::<GaitCommand>(Topic::Gait).unwrap();

            let gait = GaitCommand {
                step_cycles: 3,
                ..Default::default()
            };
            gait_out.send(gait).unwrap();
            assert_eq!(body_wake.wait(Duration::from_secs(5)), Woken::Notified);
            assert_eq!(
                leg_wake.wait(Duration::from_millis(20)),
                Woken::TimedOut,
                "gait does not wake a leg"
            );
            assert_eq!(leg_gait.receive().unwrap(), Some(gait));
            assert_eq!(body_gait.receive().unwrap(), Some(gait));
            assert_eq!(observed.receive().unwrap(), Some(gait));
        }
        drop((body, leg));
        assert!(remove_namespace_leftovers(&ns));
    }

    #[test]
    fn over_sockets_malformed_datagrams_are_dropped_and_full_queues_drop_the_oldest() {
        let (ns, body, leg) = socket_pair(Transport::Udp, "junk");
        {
            let body_wake = body.waker(Wake::BodySim).unwrap();
            let servo_in = body.inbox::<ServoCommand>(Topic::Servo).unwrap();
            let servo_out = leg.outbox::<ServoCommand>(Topic::Servo).unwrap();
            let to = PeerAddress::of(Transport::Udp, &ns, Wake::BodySim).unwrap();
            let raw = DatagramSocket::unbound(Transport::Udp).unwrap();
            // Junk, a truncated servo command, and a leg status where a servo command belongs.
            raw.send_to(&to, b"not a datagram of the stack", false).unwrap();
            let mut buf = [0u8; MAX_DATAGRAM];
            let good = encode(Topic::Servo, &servo(Leg::L2, 1), &mut buf).to_vec();
            raw.send_to(&to, &good[..good.len() - 3], false).unwrap();
            let mut buf2 = [0u8; MAX_DATAGRAM];
            let status = encode(Topic::LegStatus, &LegStatus::default(), &mut buf2).to_vec();
            raw.send_to(&to, &status, false).unwrap();
            raw.send_to(&to, &[0u8; MAX_DATAGRAM + 100], false).unwrap();
            // Then more servo commands than the topic's buffer holds.
            let buffer = Topic::Servo.qos().buffer as u64;
            for seq in 1..=buffer + 3 {
                servo_out.send(servo(Leg::L1, seq)).unwrap();
            }
            assert_eq!(body_wake.wait(Duration::from_secs(5)), Woken::Notified);
            let mut got = Vec::new();
            // UDP on loopback delivers in order; wait until the last one is in.
            let deadline = Instant::now() + Duration::from_secs(5);
            while got.last() != Some(&(buffer + 3)) && Instant::now() < deadline {
                while let Some(c) = servo_in.receive().unwrap() {
                    got.push(c.stamp.seq);
                }
                body_wake.wait(Duration::from_millis(10));
            }
            let expected: Vec<u64> = (4..=buffer + 3).collect();
            assert_eq!(got, expected, "the oldest three were dropped, nothing malformed got in");
            let port = body.socket.as_ref().unwrap();
            assert_eq!(port.rejected.borrow().count(), 4);
        }
        drop((body, leg));
        assert!(remove_namespace_leftovers(&ns));
    }

    #[test]
    fn a_wait_woken_ahead_takes_a_notification_in_before_or_at_the_due_time_and_times_out() {
        for transport in [Transport::Iceoryx2, Transport::Udp] {
            let ns = Namespace::new(&format!("unit-due-{transport}-{}", std::process::id())).unwrap();
            {
                let leg = Bus::open_with(&ns, "leg-L1", Signals::Ignore, transport, Some(Wake::Leg(Leg::L1))).unwrap();
                let waker = leg.waker(Wake::Leg(Leg::L1)).unwrap();
                let inbox = leg.inbox::<SensorFrame>(Topic::Sensor(Leg::L1)).unwrap();
                let ms = Duration::from_millis;
                // Nothing comes: it times out, whether the due time is near or far.
                let (ahead, window) = (Duration::from_micros(200), Duration::from_micros(300));
                let soon = Instant::now() + ms(1);
                assert_eq!(waker.wait_due(soon, ahead, window, ms(3)), Woken::TimedOut);
                let far = Instant::now() + Duration::from_secs(10);
                assert_eq!(waker.wait_due(far, ahead, window, ms(2)), Woken::TimedOut);
                // A frame sent 20 ms from now by another process's bus wakes it while it blocks
                // (due in 100 ms, looked for from 99.8 ms) and while it looks (due in 30 ms,
                // looked for from 5 ms).
                for (due_in, ahead) in [(ms(100), Duration::from_micros(200)), (ms(30), ms(25))] {
                    // The sender's bus stays open until the frame is read (a sample goes with its
                    // publisher).
                    let (done, finished) = std::sync::mpsc::channel::<()>();
                    let sender = {
                        let ns = ns.clone();
                        std::thread::spawn(move || {
                            let body =
                                Bus::open_with(&ns, "body", Signals::Ignore, transport, Some(Wake::BodySim)).unwrap();
                            let out = body.outbox::<SensorFrame>(Topic::Sensor(Leg::L1)).unwrap();
                            std::thread::sleep(Duration::from_millis(20));
                            out.send(SensorFrame::default()).unwrap();
                            let _ = finished.recv();
                        })
                    };
                    let start = Instant::now();
                    let woken = waker.wait_due(start + due_in, ahead, ms(100), Duration::from_secs(5));
                    let elapsed = start.elapsed();
                    let frame = inbox.latest().unwrap();
                    done.send(()).unwrap();
                    sender.join().unwrap();
                    assert_eq!(woken, Woken::Notified, "{transport}");
                    assert!(elapsed >= ms(15), "not before the frame was sent: {elapsed:?}");
                    assert!(frame.is_some(), "{transport}");
                }
            }
            assert!(remove_namespace_leftovers(&ns));
        }
    }

    #[test]
    fn a_sub_millisecond_wait_blocks_on_the_event_and_is_woken_by_it() {
        let ns = Namespace::new(&format!("unit-waker2-{}", std::process::id())).unwrap();
        {
            let bus = Bus::open(&ns, "waker-test", Signals::Ignore).unwrap();
            let waker = bus.waker(Wake::BodySim).unwrap();
            assert_eq!(waker.wait(Duration::from_micros(200)), Woken::TimedOut);
            let out = bus.outbox::<ServoCommand>(Topic::Servo).unwrap();
            out.send(servo(Leg::R3, 1)).unwrap();
            assert_eq!(waker.wait(Duration::from_micros(200)), Woken::Notified);
        }
        assert!(remove_namespace_leftovers(&ns));
    }
}
