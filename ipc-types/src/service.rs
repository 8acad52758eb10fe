//! Service names and QoS limits.
//!
//! Every service is named `hannibal/v{LAYOUT_VERSION}/{namespace}/{topic}` and every stack
//! instance also gets its own iceoryx2 file prefix ([`Namespace::file_prefix`]), so two stacks
//! (or two parallel tests) never see each other's services, and a process built against an older
//! payload layout never opens a service of the current one.

use crate::NameError;
use crate::names::Leg;

/// Bumped whenever a payload's layout changes (see the size test in `msg`).
pub const LAYOUT_VERSION: u32 = 9;

/// The namespace used when none is given.
pub const DEFAULT_NAMESPACE: &str = "default";

/// Longest namespace accepted (the iceoryx2 file prefix must stay short).
pub const MAX_NAMESPACE_LEN: usize = 32;

/// A validated stack namespace.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Namespace(String);

impl Namespace {
    /// Checks that `name` is 1..=32 characters of `[A-Za-z0-9_-]`.
    pub fn new(name: &str) -> Result<Self, NameError> {
        let ok = !name.is_empty()
            && name.len() <= MAX_NAMESPACE_LEN
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if ok {
            Ok(Namespace(name.to_string()))
        } else {
            Err(NameError::BadNamespace(name.to_string()))
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 file prefix of this stack: every file it puts in /dev/shm and in the
    /// iceoryx2 root folder starts with it.
    pub fn file_prefix(&self) -> String {
        format!("hannibal_{}_", self.0)
    }

    /// The full name of a service of this stack.
    pub fn service_name(&self, topic: Topic) -> String {
        self.path_name(&topic.path())
    }

    /// The full name of any service of this stack, from its path under the namespace.
    pub fn path_name(&self, path: &str) -> String {
        format!("hannibal/v{LAYOUT_VERSION}/{}/{path}", self.0)
    }

    /// The name of the event service paired with a data service.
    pub fn event_name(&self, topic: Topic) -> String {
        format!("{}/event", self.service_name(topic))
    }

    /// The iceoryx2 node name of one of this stack's processes.
    pub fn node_name(&self, process: &str) -> String {
        format!("hannibal/{}/{process}", self.0)
    }
}

impl Default for Namespace {
    fn default() -> Self {
        Namespace(DEFAULT_NAMESPACE.to_string())
    }
}

impl std::fmt::Display for Namespace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The data services of DESIGN §3. Each is paired with an event service of the same name
/// plus `/event`, on which receivers block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// [`crate::msg::SensorFrame`] for one leg: body-sim → that leg's leg-proc.
    Sensor(Leg),
    /// [`crate::msg::ServoCommand`]: every leg-proc → body-sim.
    Servo,
    /// [`crate::msg::LegStatus`]: every leg-proc → main-proc (and observers).
    LegStatus,
    /// [`crate::msg::InjuryMessage`]: every leg-proc → main-proc.
    Injury,
    /// [`crate::msg::GaitCommand`]: main-proc → every leg-proc (and body-sim, for lockstep).
    Gait,
    /// [`crate::msg::BodyFrame`]: body-sim → main-proc.
    Body,
    /// [`crate::msg::GroundTruth`]: body-sim → evaluators.
    Truth,
    /// [`crate::msg::FaultCommand`]: commands → body-sim.
    Fault,
    /// [`crate::msg::AppliedFault`]: body-sim → evaluators (a fault command as carried out).
    AppliedFault,
    /// [`crate::msg::ProcessRequest`]: commands → the launcher (restart a process).
    ProcessRequest,
    /// [`crate::msg::WalkFinding`]: main-proc → body-sim, which judges it against ground truth.
    Finding,
    /// [`crate::msg::JudgedFinding`]: body-sim → evaluators (a walk finding and whether truth
    /// agrees with it).
    FindingVerdict,
    /// [`crate::msg::SensorInjury`]: every leg-proc → evaluators (a sensor declared broken or
    /// working again).
    SensorInjury,
    /// [`crate::msg::LegLesion`]: main-proc → evaluators (a leg lesioned, retried, reintegrated).
    LegLesion,
}

impl Topic {
    pub fn path(self) -> String {
        match self {
            Topic::Sensor(leg) => format!("leg/{leg}/sensor"),
            Topic::Servo => "servo".into(),
            Topic::LegStatus => "leg-status".into(),
            Topic::Injury => "injury".into(),
            Topic::Gait => "gait".into(),
            Topic::Body => "body".into(),
            Topic::Truth => "truth".into(),
            Topic::Fault => "fault".into(),
            Topic::AppliedFault => "truth/fault".into(),
            Topic::ProcessRequest => "launcher/request".into(),
            Topic::Finding => "walk-finding".into(),
            Topic::FindingVerdict => "truth/finding".into(),
            Topic::SensorInjury => "sensor-injury".into(),
            Topic::LegLesion => "leg-lesion".into(),
        }
    }

    /// The QoS limits of this topic.
    pub fn qos(self) -> Qos {
        match self {
            Topic::Sensor(_) | Topic::Body => Qos {
                publishers: 2,
                subscribers: 8,
                buffer: 4,
                history: 0,
            },
            Topic::Servo | Topic::LegStatus | Topic::Injury => Qos {
                publishers: 16,
                subscribers: 8,
                buffer: 32,
                history: 0,
            },
            Topic::Gait => Qos {
                publishers: 4,
                subscribers: 16,
                buffer: 4,
                history: 1,
            },
            Topic::Truth => Qos {
                publishers: 2,
                subscribers: 8,
                buffer: 4,
                history: 1,
            },
            // A fault command sent while body-sim is still starting (its node up, its subscriber
            // not yet) reaches it from the history when it subscribes.
            Topic::Fault => Qos {
                publishers: 8,
                subscribers: 4,
                buffer: 32,
                history: 4,
            },
            // Findings are rare (a few per second at most), but none may be lost: the buffer
            // holds far more than arrive between two drains of body-sim, or between two polls of
            // the launcher in a lockstep run at many times real time.
            Topic::Finding => Qos {
                publishers: 4,
                subscribers: 4,
                buffer: FINDING_BUFFER,
                history: 0,
            },
            Topic::FindingVerdict => Qos {
                publishers: 2,
                subscribers: 8,
                buffer: FINDING_BUFFER,
                history: 0,
            },
            // Sent by a command that may come before the launcher subscribes: kept in history.
            Topic::ProcessRequest => Qos {
                publishers: 8,
                subscribers: 2,
                buffer: 16,
                history: 4,
            },
            // As rare as findings, and none may be lost either.
            Topic::AppliedFault => Qos {
                publishers: 2,
                subscribers: 8,
                buffer: FINDING_BUFFER,
                history: 0,
            },
            // One publisher a leg-proc (and one of a restarted leg-proc before the dead one is
            // cleaned up).
            Topic::SensorInjury => Qos {
                publishers: 16,
                subscribers: 8,
                buffer: FINDING_BUFFER,
                history: 0,
            },
            // Rarer still; a restarted main-proc may publish beside its dead one.
            Topic::LegLesion => Qos {
                publishers: 4,
                subscribers: 8,
                buffer: FINDING_BUFFER,
                history: 0,
            },
        }
    }
}

/// Samples of walk findings (and of their verdicts) a receiver buffers: a launcher polling every
/// 20 ms of a lockstep run at 10x real time sees 0.2 simulated seconds per poll, in which the walk
/// makes a few findings at most.
pub const FINDING_BUFFER: usize = 64;

/// QoS limits of one service. Explicit, because iceoryx2's defaults are too small for a stack of
/// eight processes that restarts some of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Most publishers at once (dead ones count until they are cleaned up).
    pub publishers: usize,
    /// Most subscribers at once.
    pub subscribers: usize,
    /// Samples a subscriber buffers before the oldest is overwritten (safe overflow is on).
    pub buffer: usize,
    /// Samples a late-joining subscriber receives.
    pub history: usize,
}

/// Most nodes (processes and commands) that may open one service.
pub const MAX_NODES_PER_SERVICE: usize = 48;
/// Most notifiers on one event service.
pub const MAX_NOTIFIERS: usize = 24;
/// Most listeners on one event service.
pub const MAX_LISTENERS: usize = 12;
/// The greatest event id of a wake-up event. Every notification carries id 0 (a wake-up says
/// only "look at your inboxes"), and a listener's wait scans one counter per possible id, so
/// iceoryx2's default of 255 would cost 256 atomic swaps at every wait.
pub const EVENT_ID_MAX: usize = 0;

/// Processes that receive over a socket transport: body-sim, main-proc and six leg-procs.
pub const SOCKET_ENDPOINTS: usize = 8;
/// UDP transport: the first port of the range the namespaces' ports are spread over. The range
/// ends below Linux's default ephemeral ports (32768 and up).
pub const UDP_PORT_BASE: u16 = 20_000;
/// UDP transport: how many namespaces' port blocks ([`SOCKET_ENDPOINTS`] ports each) fit the range.
pub const UDP_NAMESPACE_SLOTS: u16 = 1_500;
/// Socket transports: when a receiver's socket queue is full, how long a sender waits for room
/// once, before it drops datagrams to that receiver until one goes through again.
pub const SOCKET_SEND_WAIT: std::time::Duration = std::time::Duration::from_millis(5);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_carry_namespace_and_layout_version() {
        let ns = Namespace::new("t-42").unwrap();
        assert_eq!(
            ns.service_name(Topic::Sensor(Leg::R2)),
            "hannibal/v9/t-42/leg/R2/sensor"
        );
        assert_eq!(ns.event_name(Topic::Servo), "hannibal/v9/t-42/servo/event");
        assert_eq!(ns.service_name(Topic::FindingVerdict), "hannibal/v9/t-42/truth/finding");
        assert_eq!(ns.service_name(Topic::Finding), "hannibal/v9/t-42/walk-finding");
        assert_eq!(ns.service_name(Topic::AppliedFault), "hannibal/v9/t-42/truth/fault");
        assert_eq!(ns.file_prefix(), "hannibal_t-42_");
        assert_eq!(ns.node_name("leg-L1"), "hannibal/t-42/leg-L1");
    }

    #[test]
    fn a_bad_namespace_is_rejected_by_name() {
        for bad in ["", "a/b", "with space", &"x".repeat(33)] {
            let err = Namespace::new(bad).unwrap_err().to_string();
            assert!(err.contains("namespace"), "{err}");
        }
    }

    #[test]
    fn every_topic_has_room_for_six_legs_and_their_restarts() {
        for topic in [Topic::Servo, Topic::LegStatus, Topic::Injury] {
            assert!(topic.qos().publishers >= 12);
        }
        assert!(Topic::Gait.qos().subscribers >= 8);
    }

    #[test]
    fn findings_are_buffered_so_a_slow_evaluator_loses_none() {
        for topic in [Topic::Finding, Topic::FindingVerdict] {
            assert!(topic.qos().buffer >= 64, "{topic:?}");
        }
    }
}
