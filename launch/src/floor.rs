//! The floor: what one hop between two processes costs, for the stack's [`SensorFrame`] payload,
//! with nothing of the stack around it.
//!
//! Two child processes of the launcher's own executable (the hidden `floor-peer` subcommand): a
//! *source* sends a frame stamped with CLOCK_MONOTONIC at the stack's frame rate (so caches and
//! sleeping behave as in the stack), an *echo* takes it in, records the one-hop latency and sends
//! it straight back, and the source records the two-hop round trip. Over:
//!
//! - `iceoryx2-event`: an iceoryx2 publish-subscribe service per direction, the receiver blocked on
//!   an iceoryx2 event (Listener) that the sender notifies, as every stack process waits;
//! - `iceoryx2-sem-event`: the same, the event a semaphore in shared memory (the wake-up of
//!   `--transport iceoryx2-sem`);
//! - `iceoryx2-poll`: the same services, the receiver busy-polling its subscriber (no event),
//!   yielding the CPU between polls;
//! - `udp`, `unix`: the stack's socket transport code (framing, demultiplexer, `ppoll(2)`), the
//!   source bound as body-sim, the echo as a leg-proc.
//!
//! Each run has its own namespace, cleaned up afterwards. The first [`FLOOR_WARM_UP_SAMPLES`]
//! round trips are not counted.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::bus::{
    EventNode, Ipc, SEMAPHORE_NODE_SUFFIX, Wake, WakeListener, WakeNotifier, Woken, namespace_config,
    remove_namespace_leftovers,
};
use ipc_types::msg::{SensorFrame, Stamp};
use ipc_types::process::parse_namespace;
use ipc_types::semaphore::SemIpc;
use ipc_types::service::MAX_NODES_PER_SERVICE;
use ipc_types::transport::{DatagramSocket, PeerAddress, Readiness, Sent};
use ipc_types::wire::{Demux, MAX_DATAGRAM, encode};
use ipc_types::{Leg, Namespace, Topic, Transport, monotonic_ns};
use serde::Serialize;

use crate::figures::LatencyFigures;
use crate::placement::Placement;

/// Round trips sent before the counted ones (first-touch of caches and pages).
pub const FLOOR_WARM_UP_SAMPLES: u64 = 20;
/// How often the source sends a probe until the echo answers.
const FLOOR_PROBE_PERIOD: Duration = Duration::from_millis(10);
/// How long a peer waits for the other to come up, or an echo for the next frame.
const FLOOR_PEER_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the source waits for the echo of one frame before counting it lost.
const FLOOR_REPLY_TIMEOUT: Duration = Duration::from_millis(200);
/// Time allowed beyond the expected duration of a floor run before its processes are killed.
const FLOOR_RUN_SLACK: Duration = Duration::from_secs(30);
/// The sequence number of the probe frames.
const PROBE_SEQ: u64 = 0;
/// The sequence number of the frame that ends a run.
const STOP_SEQ: u64 = u64::MAX;
/// The topic whose payload and framing the socket floor uses.
const FLOOR_TOPIC: Topic = Topic::Sensor(Leg::L1);

/// How the two processes of a floor run talk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FloorMode {
    /// iceoryx2, the receiver woken by an event.
    Iceoryx2Event,
    /// iceoryx2, the receiver woken by a semaphore event.
    Iceoryx2SemEvent,
    /// iceoryx2, the receiver busy-polling.
    Iceoryx2Poll,
    /// UDP datagrams on loopback.
    Udp,
    /// Unix-domain datagram sockets.
    Unix,
}

impl FloorMode {
    pub const ALL: [FloorMode; 5] = [
        FloorMode::Iceoryx2Event,
        FloorMode::Iceoryx2SemEvent,
        FloorMode::Iceoryx2Poll,
        FloorMode::Udp,
        FloorMode::Unix,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FloorMode::Iceoryx2Event => "iceoryx2-event",
            FloorMode::Iceoryx2SemEvent => "iceoryx2-sem-event",
            FloorMode::Iceoryx2Poll => "iceoryx2-poll",
            FloorMode::Udp => "udp",
            FloorMode::Unix => "unix",
        }
    }

    /// A short tag for namespaces.
    fn tag(self) -> &'static str {
        match self {
            FloorMode::Iceoryx2Event => "ev",
            FloorMode::Iceoryx2SemEvent => "sem",
            FloorMode::Iceoryx2Poll => "poll",
            FloorMode::Udp => "udp",
            FloorMode::Unix => "unix",
        }
    }

    /// The floor mode of a stack transport: how the stack's processes wait on it.
    pub fn of(transport: Transport) -> FloorMode {
        match transport {
            Transport::Iceoryx2 => FloorMode::Iceoryx2Event,
            Transport::Iceoryx2Sem => FloorMode::Iceoryx2SemEvent,
            Transport::Udp => FloorMode::Udp,
            Transport::Unix => FloorMode::Unix,
        }
    }
}

/// Which end of a floor run a process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    Source,
    Echo,
}

/// The hidden `floor-peer` subcommand: one end of a floor run.
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    role: Role,
    #[arg(long, value_enum)]
    mode: FloorMode,
    #[arg(long = "ns", value_parser = parse_namespace)]
    namespace: Namespace,
    /// Counted round trips.
    #[arg(long)]
    samples: u64,
    /// Frames per second.
    #[arg(long)]
    rate_hz: f64,
    /// Where to write the measured latencies (ns, one per line).
    #[arg(long)]
    out: PathBuf,
}

/// One direction-pair link between the two processes.
trait Link {
    fn send(&mut self, frame: &SensorFrame) -> Result<()>;
    /// The next frame, waiting at most `timeout`.
    fn receive(&mut self, timeout: Duration) -> Result<Option<SensorFrame>>;
}

/// How the receiver of an [`Iceoryx2Link`] learns of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wakeup {
    /// iceoryx2's default event (a Unix datagram).
    Datagram,
    /// A semaphore event.
    Semaphore,
    /// None: it busy-polls.
    Poll,
}

/// Raw iceoryx2: a service per direction, and an event per direction when not polling.
struct Iceoryx2Link {
    _node: Node<Ipc>,
    _semaphore_node: Option<Node<SemIpc>>,
    publisher: Publisher<Ipc, SensorFrame, ()>,
    subscriber: Subscriber<Ipc, SensorFrame, ()>,
    notifier: Option<WakeNotifier>,
    listener: Option<WakeListener>,
}

fn ice<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{what}: {e:?}")
}

impl Iceoryx2Link {
    fn open(ns: &Namespace, role: Role, wakeup: Wakeup) -> Result<Self> {
        let node_name = ns.node_name(&format!("floor-{role:?}").to_lowercase());
        let node = NodeBuilder::new()
            .name(&NodeName::new(&node_name).map_err(ice("node name"))?)
            .config(&namespace_config(ns))
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(ice("iceoryx2 node"))?;
        let semaphore_node = match wakeup {
            Wakeup::Semaphore => Some(
                NodeBuilder::new()
                    .name(&NodeName::new(&format!("{node_name}{SEMAPHORE_NODE_SUFFIX}")).map_err(ice("node name"))?)
                    .config(&namespace_config(ns))
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<SemIpc>()
                    .map_err(ice("iceoryx2 node"))?,
            ),
            _ => None,
        };
        let (out_path, in_path) = match role {
            Role::Source => ("floor/ping", "floor/pong"),
            Role::Echo => ("floor/pong", "floor/ping"),
        };
        let qos = FLOOR_TOPIC.qos();
        let pubsub = |path: &str| {
            let name = ns.path_name(path);
            node.service_builder(&ServiceName::new(&name).map_err(ice("service name"))?)
                .publish_subscribe::<SensorFrame>()
                .max_publishers(qos.publishers)
                .max_subscribers(qos.subscribers)
                .max_nodes(MAX_NODES_PER_SERVICE)
                .history_size(0)
                .subscriber_max_buffer_size(qos.buffer)
                .enable_safe_overflow(true)
                .open_or_create()
                .map_err(ice(path))
        };
        let event_node = match &semaphore_node {
            Some(n) => EventNode::Semaphore(n),
            None => EventNode::Datagram(&node),
        };
        let event_service = |path: &str| format!("{}/event/{wakeup:?}", ns.path_name(path)).to_lowercase();
        let publisher = pubsub(out_path)?
            .publisher_builder()
            .create()
            .map_err(ice("publisher"))?;
        let subscriber = pubsub(in_path)?
            .subscriber_builder()
            .create()
            .map_err(ice("subscriber"))?;
        let (notifier, listener) = if wakeup == Wakeup::Poll {
            (None, None)
        } else {
            (
                Some(event_node.notifier(&event_service(out_path))?),
                Some(event_node.listener(&event_service(in_path))?),
            )
        };
        Ok(Iceoryx2Link {
            _semaphore_node: semaphore_node,
            _node: node,
            publisher,
            subscriber,
            notifier,
            listener,
        })
    }

    fn take(&self) -> Result<Option<SensorFrame>> {
        Ok(self.subscriber.receive().map_err(ice("receive"))?.map(|s| *s.payload()))
    }
}

impl Link for Iceoryx2Link {
    fn send(&mut self, frame: &SensorFrame) -> Result<()> {
        self.publisher.send_copy(*frame).map_err(ice("send"))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| anyhow::anyhow!("notify: {e}"))?;
        }
        Ok(())
    }

    fn receive(&mut self, timeout: Duration) -> Result<Option<SensorFrame>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(f) = self.take()? {
                return Ok(Some(f));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            match &self.listener {
                // As the stack's waker waits.
                Some(l) => {
                    if l.wait(left) == Woken::Interrupted {
                        bail!("interrupted by a signal");
                    }
                }
                // Busy-polling, yielding between polls: on an idle core the yield returns at once;
                // on a machine with fewer free cores than spinning processes it lets the peer run
                // instead of starving it until the scheduler's next tick.
                None => std::thread::yield_now(),
            }
        }
    }
}

/// The stack's socket transport: one bound socket per process, the stack's framing and demux.
struct SocketLink {
    socket: DatagramSocket,
    peer: PeerAddress,
    demux: Demux,
    rejected: u64,
}

impl SocketLink {
    fn open(ns: &Namespace, role: Role, transport: Transport) -> Result<Self> {
        let (me, other) = match role {
            Role::Source => (Wake::BodySim, Wake::Leg(Leg::L1)),
            Role::Echo => (Wake::Leg(Leg::L1), Wake::BodySim),
        };
        let socket = DatagramSocket::bind(transport, ns, me)?;
        let peer = PeerAddress::of(transport, ns, other)?;
        let mut demux = Demux::default();
        demux.register::<SensorFrame>(FLOOR_TOPIC, FLOOR_TOPIC.qos().buffer)?;
        Ok(SocketLink {
            socket,
            peer,
            demux,
            rejected: 0,
        })
    }

    fn pump(&mut self) -> Result<()> {
        let rejected = &mut self.rejected;
        self.socket.receive_all(&mut self.demux, |accepted| {
            if let Err(e) = accepted {
                *rejected += 1;
                tracing::warn!("floor: {e}");
            }
        })?;
        Ok(())
    }
}

impl Link for SocketLink {
    fn send(&mut self, frame: &SensorFrame) -> Result<()> {
        let mut buf = [0u8; MAX_DATAGRAM];
        let bytes = encode(FLOOR_TOPIC, frame, &mut buf);
        if self.socket.send_to(&self.peer, bytes, false)? == Sent::Full {
            self.socket.send_to(&self.peer, bytes, true)?;
        }
        Ok(())
    }

    fn receive(&mut self, timeout: Duration) -> Result<Option<SensorFrame>> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(f) = self.demux.pop::<SensorFrame>(FLOOR_TOPIC) {
                return Ok(Some(f));
            }
            self.pump()?;
            if let Some(f) = self.demux.pop::<SensorFrame>(FLOOR_TOPIC) {
                return Ok(Some(f));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if self.socket.wait_readable(left) == Readiness::Interrupted {
                bail!("interrupted by a signal");
            }
        }
    }
}

fn frame(seq: u64) -> SensorFrame {
    SensorFrame {
        stamp: Stamp {
            seq,
            sim_time_ns: 0,
            mono_ns: monotonic_ns(),
        },
        leg: Leg::L1 as u8,
        ..Default::default()
    }
}

fn open_link(args: &PeerArgs) -> Result<Box<dyn Link>> {
    Ok(match args.mode {
        FloorMode::Iceoryx2Event => Box::new(Iceoryx2Link::open(&args.namespace, args.role, Wakeup::Datagram)?),
        FloorMode::Iceoryx2SemEvent => Box::new(Iceoryx2Link::open(&args.namespace, args.role, Wakeup::Semaphore)?),
        FloorMode::Iceoryx2Poll => Box::new(Iceoryx2Link::open(&args.namespace, args.role, Wakeup::Poll)?),
        FloorMode::Udp => Box::new(SocketLink::open(&args.namespace, args.role, Transport::Udp)?),
        FloorMode::Unix => Box::new(SocketLink::open(&args.namespace, args.role, Transport::Unix)?),
    })
}

/// The source: probes until the echo answers, then one frame per period, each waited for.
fn source(link: &mut dyn Link, samples: u64, period: Duration) -> Result<(Vec<u64>, u64)> {
    let start = Instant::now();
    loop {
        link.send(&frame(PROBE_SEQ))?;
        if let Some(f) = link.receive(FLOOR_PROBE_PERIOD)?
            && f.stamp.seq == PROBE_SEQ
        {
            break;
        }
        if start.elapsed() > FLOOR_PEER_TIMEOUT {
            bail!("the echo did not answer within {FLOOR_PEER_TIMEOUT:?}");
        }
    }
    let mut round_trips = Vec::with_capacity(samples as usize);
    let mut lost = 0;
    let mut next = Instant::now();
    for seq in 1..=FLOOR_WARM_UP_SAMPLES + samples {
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        link.send(&frame(seq))?;
        let deadline = Instant::now() + FLOOR_REPLY_TIMEOUT;
        loop {
            match link.receive(deadline.saturating_duration_since(Instant::now()))? {
                Some(f) if f.stamp.seq == seq => {
                    let now = monotonic_ns();
                    if seq > FLOOR_WARM_UP_SAMPLES {
                        round_trips.push(now.saturating_sub(f.stamp.mono_ns));
                    }
                    break;
                }
                // A late echo of an earlier frame, or of a probe.
                Some(_) => continue,
                None => {
                    if seq > FLOOR_WARM_UP_SAMPLES {
                        lost += 1;
                    }
                    break;
                }
            }
        }
    }
    link.send(&frame(STOP_SEQ))?;
    Ok((round_trips, lost))
}

/// The echo: sends every frame straight back; records the one-hop latency of the counted ones.
fn echo(link: &mut dyn Link, samples: u64) -> Result<Vec<u64>> {
    let mut one_hop = Vec::with_capacity(samples as usize);
    let mut heard = Instant::now();
    loop {
        match link.receive(FLOOR_PEER_TIMEOUT)? {
            Some(f) => {
                let now = monotonic_ns();
                if f.stamp.seq == STOP_SEQ {
                    return Ok(one_hop);
                }
                link.send(&f)?;
                if f.stamp.seq > FLOOR_WARM_UP_SAMPLES && f.stamp.seq != PROBE_SEQ {
                    one_hop.push(now.saturating_sub(f.stamp.mono_ns));
                }
                heard = Instant::now();
            }
            None if heard.elapsed() >= FLOOR_PEER_TIMEOUT => {
                bail!("no frame from the source for {FLOOR_PEER_TIMEOUT:?}")
            }
            None => {}
        }
    }
}

fn write_samples(path: &Path, lost: u64, values: &[u64]) -> Result<()> {
    let mut text = format!("lost {lost}\n");
    for v in values {
        text.push_str(&v.to_string());
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

fn read_samples(path: &Path) -> Result<(Vec<u64>, u64)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let lost = lines
        .next()
        .and_then(|l| l.strip_prefix("lost "))
        .and_then(|n| n.parse().ok())
        .with_context(|| format!("{}: no `lost N` first line", path.display()))?;
    let values = lines
        .map(|l| l.parse::<u64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: a line that is not a number", path.display()))?;
    Ok((values, lost))
}

/// Runs the `floor-peer` subcommand.
pub fn peer(args: PeerArgs) -> Result<std::process::ExitCode> {
    if args.samples == 0 || !(args.rate_hz.is_finite() && args.rate_hz > 0.0) {
        bail!(crate::BadInput("--samples and --rate-hz must be positive".into()));
    }
    let mut link = open_link(&args)?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    match args.role {
        Role::Source => {
            let (values, lost) = source(link.as_mut(), args.samples, period)?;
            write_samples(&args.out, lost, &values)?;
        }
        Role::Echo => {
            let values = echo(link.as_mut(), args.samples)?;
            write_samples(&args.out, 0, &values)?;
        }
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// The figures of one floor run.
#[derive(Debug, Clone, Serialize)]
pub struct FloorFigures {
    pub mode: FloorMode,
    /// The namespace the run had (removed afterwards).
    pub namespace: String,
    /// One hop (source → echo).
    pub one_hop: LatencyFigures,
    /// Two hops (source → echo → source).
    pub round_trip: LatencyFigures,
    /// Counted frames whose echo did not come back in time.
    pub lost: u64,
}

fn spawn_peer(
    exe: &Path,
    role: Role,
    mode: FloorMode,
    ns: &Namespace,
    samples: u64,
    rate_hz: f64,
    dir: &Path,
) -> Result<Child> {
    let name = format!("{role:?}").to_lowercase();
    let log = File::create(dir.join(format!("{name}.log")))?;
    let mut cmd = Command::new(exe);
    cmd.args([
        "floor-peer",
        "--role",
        &name,
        "--mode",
        mode.name(),
        "--ns",
        ns.as_str(),
    ])
    .args(["--samples", &samples.to_string(), "--rate-hz", &rate_hz.to_string()])
    .arg("--out")
    .arg(dir.join(format!("{name}.txt")))
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(log)
    // Its own process group: a terminal's Ctrl-C reaches the launcher, which ends the run.
    .process_group(0);
    cmd.spawn().with_context(|| format!("cannot start {}", exe.display()))
}

/// Waits for `child` until `deadline`; kills it past the deadline or on `stop`.
fn wait_child(child: &mut Child, deadline: Instant, stop: &dyn Fn() -> bool) -> Result<std::process::ExitStatus> {
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        if Instant::now() > deadline || stop() {
            let _ = child.kill();
            let _ = child.wait();
            bail!(if stop() {
                "interrupted"
            } else {
                "did not finish in time"
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Measures one floor mode with `samples` counted round trips at `rate_hz`, in its own namespace,
/// the source placed as body-sim and the echo as leg-proc L1 are by `placement`.
pub fn measure(
    mode: FloorMode,
    samples: u64,
    rate_hz: f64,
    placement: &Placement,
    stop: &dyn Fn() -> bool,
) -> Result<FloorFigures> {
    let ns = Namespace::new(&format!("floor-{}-{}", std::process::id(), mode.tag()))?;
    let dir = std::env::temp_dir().join(format!("hannibal-{ns}"));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    remove_namespace_leftovers(&ns);
    let exe = std::env::current_exe().context("cannot find the launcher's own executable")?;
    let expected = Duration::from_secs_f64((samples + FLOOR_WARM_UP_SAMPLES) as f64 / rate_hz);
    let deadline = Instant::now() + expected + FLOOR_RUN_SLACK;
    let result = (|| {
        let mut echo = spawn_peer(&exe, Role::Echo, mode, &ns, samples, rate_hz, &dir)?;
        let mut source = match spawn_peer(&exe, Role::Source, mode, &ns, samples, rate_hz, &dir) {
            Ok(s) => s,
            Err(e) => {
                let _ = echo.kill();
                let _ = echo.wait();
                return Err(e);
            }
        };
        for (name, child) in [("body", &source), ("leg-L1", &echo)] {
            for warning in placement.apply(name, child.id() as i32) {
                eprintln!("floor {}: {warning}", mode.name());
            }
        }
        let s = wait_child(&mut source, deadline, stop);
        let e = wait_child(&mut echo, deadline, stop);
        for (what, status) in [("source", s), ("echo", e)] {
            let log = dir.join(format!("{what}.log"));
            let status = status.with_context(|| format!("floor {} {what}", mode.name()))?;
            if !status.success() {
                let tail = std::fs::read_to_string(&log).unwrap_or_default();
                bail!("floor {} {what} failed ({status}): {}", mode.name(), tail.trim());
            }
        }
        let (mut round_trips, lost) = read_samples(&dir.join("source.txt"))?;
        let (mut one_hop, _) = read_samples(&dir.join("echo.txt"))?;
        Ok(FloorFigures {
            mode,
            namespace: ns.to_string(),
            one_hop: LatencyFigures::of(&mut one_hop).context("the echo measured nothing")?,
            round_trip: LatencyFigures::of(&mut round_trips).context("the source measured nothing")?,
            lost,
        })
    })();
    remove_namespace_leftovers(&ns);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_files_round_trip_and_bad_ones_are_named() {
        let path = std::env::temp_dir().join(format!("hannibal-floor-unit-{}.txt", std::process::id()));
        write_samples(&path, 2, &[5, 6, 7]).unwrap();
        assert_eq!(read_samples(&path).unwrap(), (vec![5, 6, 7], 2));
        std::fs::write(&path, "lost 0\n12\nabc\n").unwrap();
        let err = format!("{:#}", read_samples(&path).unwrap_err());
        assert!(err.contains("not a number"), "{err}");
        std::fs::write(&path, "12\n").unwrap();
        assert!(read_samples(&path).is_err());
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn every_transport_has_the_floor_of_the_way_its_processes_wait() {
        assert_eq!(FloorMode::of(Transport::Iceoryx2), FloorMode::Iceoryx2Event);
        assert_eq!(FloorMode::of(Transport::Iceoryx2Sem), FloorMode::Iceoryx2SemEvent);
        assert_eq!(FloorMode::of(Transport::Udp), FloorMode::Udp);
        assert_eq!(FloorMode::of(Transport::Unix), FloorMode::Unix);
        for m in FloorMode::ALL {
            assert!(Namespace::new(&format!("floor-{}-{}", u32::MAX, m.tag())).is_ok());
        }
    }
}
