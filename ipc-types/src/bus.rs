//! The thin iceoryx2 layer every process uses: one [`Bus`] (an iceoryx2 node in the stack's
//! namespace), [`Outbox`]es that publish a topic and wake its receiver, [`Inbox`]es that read a
//! topic, and one [`Waker`] per process that it blocks on.
//!
//! Every process blocks on exactly one event service, its own wake-up ([`Wake`]); whoever
//! publishes something that process must react to notifies it. A process therefore waits on one
//! Listener and then drains every subscriber it reads (iceoryx2 subscribers cannot be waited on).
//!
//! Stop signals: processes use iceoryx2's own SIGINT/SIGTERM handling. [`Bus::open`] installs it,
//! a signal interrupts a blocking [`Waker::wait`], and [`Bus::stop_requested`] reports it.

use std::cell::Cell;
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::names::Leg;
use crate::service::{MAX_LISTENERS, MAX_NODES_PER_SERVICE, MAX_NOTIFIERS, Namespace, Topic};

/// The iceoryx2 service flavour of the stack (single-threaded ports).
pub type Ipc = ipc::Service;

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
    #[error("cannot create a port on `{service}`: {detail}")]
    Port { service: String, detail: String },
    #[error("cannot send on `{service}`: {detail}")]
    Send { service: String, detail: String },
    #[error("cannot receive on `{service}`: {detail}")]
    Receive { service: String, detail: String },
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
}

impl Topic {
    /// The process a message on this topic wakes, if any.
    pub fn wakes(self) -> Option<Wake> {
        match self {
            Topic::Sensor(leg) => Some(Wake::Leg(leg)),
            Topic::Servo | Topic::Gait | Topic::Fault => Some(Wake::BodySim),
            Topic::LegStatus | Topic::Body => Some(Wake::MainProc),
            Topic::Injury | Topic::Truth => None,
        }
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

/// One process's connection to the stack: an iceoryx2 node in the stack's namespace.
pub struct Bus {
    node: Node<Ipc>,
    ns: Namespace,
    stop: Cell<bool>,
}

impl Bus {
    /// Creates the node `hannibal/{ns}/{process}`.
    pub fn open(ns: &Namespace, process: &str, signals: Signals) -> Result<Self, BusError> {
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
        let bus = Bus {
            node,
            ns: ns.clone(),
            stop: Cell::new(false),
        };
        if signals == Signals::Handle {
            // The first wait installs iceoryx2's signal handler.
            let _ = bus.stop_requested();
        }
        Ok(bus)
    }

    pub fn namespace(&self) -> &Namespace {
        &self.ns
    }

    /// True once SIGINT or SIGTERM has been received (stays true).
    pub fn stop_requested(&self) -> bool {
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

    /// Removes what dead nodes of this namespace left behind (after a SIGKILL).
    pub fn cleanup_dead_nodes(&self) -> usize {
        self.node.try_cleanup_dead_nodes().cleanups as usize
    }

    fn pubsub<T: Debug + ZeroCopySend + Copy + 'static>(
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

    fn wake_notifier(&self, wake: Wake) -> Result<Notifier<Ipc>, BusError> {
        let service = self.ns.path_name(&wake.path());
        let e = |detail: String| BusError::Open {
            service: service.clone(),
            detail,
        };
        let factory = self.event(&service)?;
        factory.notifier_builder().create().map_err(|x| e(format!("{x:?}")))
    }

    fn event(&self, service: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, BusError> {
        let e = |detail: String| BusError::Open {
            service: service.to_string(),
            detail,
        };
        let name = ServiceName::new(service).map_err(|x| e(format!("{x:?}")))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(MAX_NOTIFIERS)
            .max_listeners(MAX_LISTENERS)
            .max_nodes(MAX_NODES_PER_SERVICE)
            .open_or_create()
            .map_err(|x| e(format!("{x:?}")))
    }

    /// A publisher on `topic` that also wakes the topic's receiver.
    pub fn outbox<T: Debug + ZeroCopySend + Copy + 'static>(&self, topic: Topic) -> Result<Outbox<T>, BusError> {
        let (service, factory) = self.pubsub::<T>(topic)?;
        let publisher = factory.publisher_builder().create().map_err(|e| BusError::Port {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        let notifier = topic.wakes().map(|w| self.wake_notifier(w)).transpose()?;
        Ok(Outbox {
            publisher,
            notifier,
            service,
        })
    }

    /// A subscriber on `topic`.
    pub fn inbox<T: Debug + ZeroCopySend + Copy + 'static>(&self, topic: Topic) -> Result<Inbox<T>, BusError> {
        let (service, factory) = self.pubsub::<T>(topic)?;
        let subscriber = factory.subscriber_builder().create().map_err(|e| BusError::Port {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        Ok(Inbox { subscriber, service })
    }

    /// The wake-up event this process blocks on.
    pub fn waker(&self, wake: Wake) -> Result<Waker, BusError> {
        let service = self.ns.path_name(&wake.path());
        let factory = self.event(&service)?;
        let listener = factory.listener_builder().create().map_err(|e| BusError::Port {
            service: service.clone(),
            detail: format!("{e:?}"),
        })?;
        Ok(Waker { listener })
    }
}

/// Publishes one topic and wakes its receiver.
pub struct Outbox<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<Ipc, T, ()>,
    notifier: Option<Notifier<Ipc>>,
    service: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// Publishes `message` and notifies the receiver.
    pub fn send(&self, message: T) -> Result<(), BusError> {
        self.publish(message)?;
        self.wake()
    }

    /// Publishes `message` without waking anyone (several messages, then one [`Self::wake`]).
    pub fn publish(&self, message: T) -> Result<(), BusError> {
        self.publisher
            .send_copy(message)
            .map(|_| ())
            .map_err(|e| BusError::Send {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })
    }

    /// Wakes the receiver.
    pub fn wake(&self) -> Result<(), BusError> {
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| BusError::Send {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            })?;
        }
        Ok(())
    }
}

/// Reads one topic.
pub struct Inbox<T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<Ipc, T, ()>,
    service: String,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// The next queued message, if any.
    pub fn receive(&self) -> Result<Option<T>, BusError> {
        match self.subscriber.receive() {
            Ok(sample) => Ok(sample.map(|s| *s.payload())),
            Err(e) => Err(BusError::Receive {
                service: self.service.clone(),
                detail: format!("{e:?}"),
            }),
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

/// Shorter waits poll instead of blocking in the kernel (see [`Waker::wait`]).
const MIN_BLOCKING_WAIT: Duration = Duration::from_millis(1);

/// The one event a process blocks on.
pub struct Waker {
    listener: Listener<Ipc>,
}

impl Waker {
    /// Blocks until notified or `timeout`; drains every pending notification.
    pub fn wait(&self, timeout: Duration) -> Woken {
        if timeout < MIN_BLOCKING_WAIT {
            // A socket receive timeout that rounds down to zero blocks forever: sleep and poll.
            if let Some(w) = self.poll() {
                return w;
            }
            std::thread::sleep(timeout);
            return self.poll().unwrap_or(Woken::TimedOut);
        }
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(0) => Woken::TimedOut,
            Ok(_) => Woken::Notified,
            Err(_) => Woken::Interrupted,
        }
    }

    fn poll(&self) -> Option<Woken> {
        match self.listener.try_wait(|_| {}) {
            Ok(0) => None,
            Ok(_) => Some(Woken::Notified),
            Err(_) => Some(Woken::Interrupted),
        }
    }

    /// Drains pending notifications without blocking.
    pub fn drain(&self) {
        let _ = self.listener.try_wait(|_| {});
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
            if let Some(process) = name.strip_prefix(&prefix) {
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

/// After the last process of a namespace is gone: removes what dead nodes left behind and the
/// namespace's persistent node counter in /dev/shm, so nothing of the namespace remains.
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
    let prefix = ns.file_prefix();
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
