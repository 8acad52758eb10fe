//! `hannibal bench [--quick]`: the latency and throughput benchmarks of DESIGN §10, in one run on
//! one machine.
//!
//! 1. The floor ([`crate::floor`]): one hop and the two-hop round trip between two processes for
//!    the sensor-frame payload, over iceoryx2 woken by an event (a Unix datagram, or a semaphore),
//!    iceoryx2 busy-polling, UDP and Unix datagram sockets.
//! 2. The stack on the default world with six leg-procs, over both iceoryx2 wake-ups
//!    ([`SHARED_MEMORY`]) and over the socket peer(s) ([`Transport`]), each in lockstep and paced to real time: the servo loop (sensor
//!    frame published by body-sim → the servo command computed from it taken in by body-sim) and
//!    the upward path (sensor frame → the leg status computed from it taken in by main-proc), from
//!    the CLOCK_MONOTONIC stamps in the frames, each also as a ratio to the two-hop floor; lockstep
//!    speed; CPU and peak RSS of each process paced.
//! 3. Scaling: the same over iceoryx2 with 1, 2, 4 and 6 leg-procs.
//! 4. The physics bound ([`crate::physics_bound`]), CPU placements and priorities paced, and the
//!    lockstep wake-up: every transport with its processes looking for their next input first
//!    (`timing.lockstep_look_first_us`, the default) and blocking at once.
//!
//! Every run skips its first [`WARM_UP_S`] simulated seconds, and every measurement is made in two
//! halves in ABBA order over the transports, so that a change of load during the benchmark weighs
//! on all of them alike. The report is printed as markdown
//! and every figure is written to a JSON file (`bench.json` by default). A missed target is
//! reported, not an error.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use ipc_types::latency::LatencyLog;
use ipc_types::{LEG_COUNT, Leg, Namespace, Transport};
use robot_model::StackConfig;
use serde::Serialize;

use crate::figures::{LatencyFigures, Ratios, cell};
use crate::floor::{self, FloorFigures, FloorMode};
use crate::physics_bound::{self, PhysicsBound};
use crate::placement::Placement;
use crate::procfs;
use crate::stack::{SERVO_LATENCY_LOG, Stack, StackOptions, UPWARD_LATENCY_LOG};

/// Simulated seconds at the start of a run that the measurements skip (start-up).
const WARM_UP_S: f64 = 1.0;
/// Counted round trips per floor mode (full run, quick run).
const FLOOR_SAMPLES: u64 = 2_000;
const QUICK_FLOOR_SAMPLES: u64 = 300;
/// Measured simulated seconds per transport of the six-leg runs, (lockstep, paced), full and quick.
/// Each is measured in two halves, in ABBA order over the transports (see [`measure_interleaved`]).
const SIX_LEG_S: (f64, f64) = (28.0, 20.0);
const QUICK_SIX_LEG_S: (f64, f64) = (7.0, 5.0);
/// Measured simulated seconds of each scaling run with fewer leg-procs, (lockstep, paced).
const SCALING_S: (f64, f64) = (14.0, 10.0);
const QUICK_SCALING_S: (f64, f64) = (4.0, 3.0);
/// Leg-proc counts of the scaling runs.
const SCALING_LEGS: [usize; 4] = [1, 2, 4, 6];
/// The shared-memory transports: iceoryx2 with its default event, and with the semaphore event.
const SHARED_MEMORY: [Transport; 2] = [Transport::Iceoryx2, Transport::Iceoryx2Sem];
/// The socket peers the stack runs over (full run, quick run).
const PEERS: [Transport; 2] = [Transport::Udp, Transport::Unix];
const QUICK_PEERS: [Transport; 1] = [Transport::Udp];
/// How long one stack run may take (wall) before the benchmark gives up on it.
const STACK_RUN_LIMIT: Duration = Duration::from_secs(600);
/// How often the benchmark looks at a running stack.
const POLL: Duration = Duration::from_millis(5);
/// The CPU placements the bench compares, paced with six leg-procs, beside the scheduler's own
/// choice: body-sim with three leg-procs on CPU 0, main-proc with the other three on CPU 1 (where
/// the launcher may use both).
const SPLIT_PLACEMENT: &str = "body=0,L1=0,L2=0,L3=0,main=1,R1=1,R2=1,R3=1";
/// The SCHED_FIFO priorities of the real-time setups, graded along the frame's path: a leg-proc
/// woken by its sensor frame runs before body-sim sends the next leg's, and main-proc's gait
/// command waits for no frame.
const GRADED_PRIORITIES: &str = "body=10,main=15,legs=20";
/// How long before each frame is due the woken-ahead setup wakes its leg-procs and main-proc (µs).
const WAKE_AHEAD_US: u64 = 150;
/// Measured paced simulated seconds per setup of the placement comparison (full, quick).
const PLACEMENT_S: f64 = 10.0;
const QUICK_PLACEMENT_S: f64 = 4.0;
/// Counted round trips of the floor measured in each placement (full, quick).
const PLACEMENT_FLOOR_SAMPLES: u64 = 1_000;
const QUICK_PLACEMENT_FLOOR_SAMPLES: u64 = 300;
/// Measured lockstep simulated seconds per setup of the lockstep wake-up comparison (full, quick).
const LOCKSTEP_WAIT_S: f64 = 14.0;
const QUICK_LOCKSTEP_WAIT_S: f64 = 4.0;
/// Hops of each measured stack path (both go through one process and back out).
const PATH_HOPS: u32 = 2;

/// Target: servo-loop p99 at most this many times the two-hop event floor's p99.
const SERVO_P99_FLOOR_RATIO_TARGET: f64 = 2.0;
/// Target: lockstep at least this many simulated seconds per wall second (six leg-procs)...
const LOCKSTEP_REAL_TIME_TARGET: f64 = 15.0;
/// ... and at least this share of the physics bound (body-sim alone replaying the same drives).
const LOCKSTEP_BOUND_SHARE_TARGET: f64 = 0.8;
/// Target: paced, every process together at most this share of one core (%).
const PACED_CPU_TARGET_PERCENT: f64 = 12.0;

#[derive(Debug, Clone, Serialize)]
pub struct ProcessCost {
    name: String,
    cpu_percent: f64,
    peak_rss_mb: f64,
    /// How often the process blocked and was woken again (voluntary context switches a second).
    wake_ups_per_s: f64,
}

/// A stack path's latencies and their ratios to the floors of the same number of hops.
#[derive(Debug, Clone, Serialize)]
struct PathFigures {
    hops: u32,
    latency: LatencyFigures,
    /// Each figure over the same figure of the two-hop iceoryx2 event floor.
    to_event_floor: Ratios,
    /// Each figure over the same figure of the two-hop floor of the run's own transport.
    to_transport_floor: Ratios,
}

#[derive(Debug, Clone, Serialize)]
struct LockstepFigures {
    /// Measured simulated and wall seconds (both halves, warm-ups excluded).
    sim_seconds: f64,
    wall_seconds: f64,
    real_time_factor: f64,
    servo_loop: Option<PathFigures>,
    upward: Option<PathFigures>,
}

#[derive(Debug, Clone, Serialize)]
struct PacedFigures {
    sim_seconds: f64,
    wall_seconds: f64,
    servo_loop: Option<PathFigures>,
    upward: Option<PathFigures>,
    processes: Vec<ProcessCost>,
    total_cpu_percent: f64,
    largest_peak_rss_mb: f64,
}

fn transport_name<S: serde::Serializer>(t: &Transport, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(t.name())
}

#[derive(Debug, Clone, Serialize)]
struct RunFigures {
    #[serde(serialize_with = "transport_name")]
    transport: Transport,
    leg_procs: usize,
    lockstep: LockstepFigures,
    paced: PacedFigures,
}

#[derive(Debug, Clone, Serialize)]
struct ScalingRow {
    leg_procs: usize,
    lockstep_real_time_factor: f64,
    paced_total_cpu_percent: f64,
    body_cpu_percent: f64,
    main_cpu_percent: f64,
    mean_leg_proc_cpu_percent: f64,
    /// Total paced CPU added per leg-proc added since the previous row (%).
    added_cpu_per_added_leg_proc_percent: Option<f64>,
    servo_loop_paced: Option<LatencyFigures>,
    upward_paced: Option<LatencyFigures>,
    servo_loop_lockstep: Option<LatencyFigures>,
    upward_lockstep: Option<LatencyFigures>,
}

/// One setup of the placement comparison (paced, six leg-procs).
#[derive(Debug, Clone, Serialize)]
struct SetupFigures {
    #[serde(serialize_with = "transport_name")]
    transport: Transport,
    placement: String,
    /// A real-time priority was asked for and the system refused it.
    realtime_refused: bool,
    sim_seconds: f64,
    wall_seconds: f64,
    servo_loop: Option<LatencyFigures>,
    upward: Option<LatencyFigures>,
    total_cpu_percent: f64,
    total_wake_ups_per_s: f64,
    /// Paced: the two-hop floor of the transport's own wake-up, its two processes placed as
    /// body-sim and leg-proc L1 are in this setup.
    floor_round_trip: Option<LatencyFigures>,
}

impl SetupFigures {
    /// The servo loop's p99 over the p99 of the floor of the same placement, if both are known.
    fn servo_p99_over_floor(&self) -> Option<f64> {
        Some(self.servo_loop?.p99_us / self.floor_round_trip?.p99_us.max(1e-9))
    }
}

#[derive(Debug, Clone, Serialize)]
struct TargetCheck {
    target: String,
    measured: String,
    met: bool,
}

#[derive(Debug, Serialize)]
struct Machine {
    description: String,
    cores: usize,
    cpu: String,
    memory_gib: f64,
    kernel: String,
    build: &'static str,
    /// /proc/loadavg at the start of the run (1, 5, 15 minutes).
    load_average_at_start: [f64; 3],
}

#[derive(Debug, Serialize)]
struct BenchReport {
    quick: bool,
    machine: Machine,
    /// /proc/loadavg at the end of the run: with other work on the machine, figures vary.
    load_average_at_end: [f64; 3],
    wall_seconds: f64,
    floor_rate_hz: f64,
    floor: Vec<FloorFigures>,
    /// The six-leg runs of every transport, then the scaling runs.
    runs: Vec<RunFigures>,
    scaling: Vec<ScalingRow>,
    physics_bound: PhysicsBound,
    /// Paced, six leg-procs: each transport with each CPU placement and priority.
    placements: Vec<SetupFigures>,
    /// Lockstep, six leg-procs: each transport looking for inputs first and blocking at once.
    lockstep_waits: Vec<SetupFigures>,
    targets: Vec<TargetCheck>,
}

#[derive(Debug, Serialize)]
struct FloorReport {
    machine: Machine,
    floor_rate_hz: f64,
    floor: Vec<FloorFigures>,
}

fn machine() -> Machine {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let cpu = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let memory_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| (kb / 1024.0 / 1024.0 * 10.0).round() / 10.0)
        .unwrap_or(0.0);
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    let load = load_average();
    let build = if cfg!(debug_assertions) { "debug" } else { "release" };
    Machine {
        description: format!("{cores} cores, {cpu}, {memory_gib} GiB, Linux {kernel}, {build} build"),
        cores,
        cpu,
        memory_gib,
        kernel,
        build,
        load_average_at_start: load,
    }
}

/// /proc/loadavg: runnable tasks averaged over 1, 5 and 15 minutes.
fn load_average() -> [f64; 3] {
    let mut load = [0.0; 3];
    if let Ok(text) = std::fs::read_to_string("/proc/loadavg") {
        for (slot, v) in load.iter_mut().zip(text.split_whitespace()) {
            *slot = v.parse().unwrap_or(0.0);
        }
    }
    load
}

/// Ctrl-C and SIGTERM end the benchmark cleanly: the running stack or floor is stopped.
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("cannot install the signal handler")?;
    Ok(stop)
}

fn options(tag: &str, transport: Transport, legs: usize, lockstep: bool, duration: f64) -> Result<StackOptions> {
    let namespace = Namespace::new(&format!("bench-{}-{tag}", std::process::id()))?;
    Ok(StackOptions {
        run_dir: std::env::temp_dir().join(format!("hannibal-{namespace}")),
        namespace,
        world: None,
        faults: None,
        process_events: Vec::new(),
        config: None,
        lockstep,
        duration: Some(duration),
        seed: 1,
        restart: robot_model::config::RestartParams::default(),
        lockstep_answer_timeout: Duration::from_millis(StackConfig::default().timing.lockstep_answer_timeout_ms),
        legs: Leg::ALL.iter().copied().take(legs).collect(),
        transport,
        latency_logs: true,
        record_drives: None,
        placement: Placement::default(),
    })
}

/// What one process used over a measured time.
#[derive(Debug, Clone, Default)]
struct ProcessUse {
    name: String,
    cpu_s: f64,
    peak_rss_mb: f64,
    /// Voluntary context switches: each time it blocked and was woken again.
    wake_ups: u64,
}

impl ProcessUse {
    /// What the process has used since it started (a figure /proc does not give counts as 0).
    fn so_far(name: &str, pid: i32) -> Self {
        ProcessUse {
            name: name.to_string(),
            cpu_s: procfs::cpu_seconds(pid).unwrap_or(0.0),
            peak_rss_mb: procfs::peak_rss_mb(pid).unwrap_or(0.0),
            wake_ups: procfs::voluntary_switches(pid).unwrap_or(0),
        }
    }

    /// The use between `before` and this (the peak is a peak, not a difference).
    fn since(self, before: &ProcessUse) -> Self {
        ProcessUse {
            cpu_s: (self.cpu_s - before.cpu_s).max(0.0),
            wake_ups: self.wake_ups.saturating_sub(before.wake_ups),
            ..self
        }
    }
}

/// What one measured stack run gives (or several merged).
struct Measured {
    sim_s: f64,
    wall_s: f64,
    /// A real-time priority was asked for and the system refused it for some process.
    realtime_refused: bool,
    processes: Vec<ProcessUse>,
    servo: Vec<u64>,
    upward: Vec<u64>,
}

impl Measured {
    /// Both runs as one: times and CPU seconds added, samples pooled, the larger peak RSS.
    fn merge(mut self, other: Measured) -> Measured {
        self.sim_s += other.sim_s;
        self.wall_s += other.wall_s;
        self.realtime_refused |= other.realtime_refused;
        for (mine, theirs) in self.processes.iter_mut().zip(other.processes) {
            mine.cpu_s += theirs.cpu_s;
            mine.peak_rss_mb = mine.peak_rss_mb.max(theirs.peak_rss_mb);
            mine.wake_ups += theirs.wake_ups;
        }
        self.servo.extend(other.servo);
        self.upward.extend(other.upward);
        self
    }

    fn costs(&self) -> Vec<ProcessCost> {
        self.processes
            .iter()
            .map(|p| ProcessCost {
                name: p.name.clone(),
                cpu_percent: round2(p.cpu_s / self.wall_s.max(1e-9) * 100.0),
                peak_rss_mb: round2(p.peak_rss_mb),
                wake_ups_per_s: (p.wake_ups as f64 / self.wall_s.max(1e-9)).round(),
            })
            .collect()
    }
}

/// The latencies of a log from the end of the warm-up on.
fn read_latencies(path: &Path) -> Result<Vec<u64>> {
    let warm_up_ns = (WARM_UP_S * 1e9) as u64;
    Ok(LatencyLog::read(path)?
        .into_iter()
        .filter(|s| s.sim_time_ns >= warm_up_ns)
        .map(|s| s.latency_ns)
        .collect())
}

/// Runs a stack until its duration and measures it from the end of the warm-up to the end:
/// simulated and wall time, each process's CPU share and peak memory, and both latency logs.
fn measure(options: StackOptions, stop: &AtomicBool) -> Result<Measured> {
    let run_dir = options.run_dir.clone();
    let _ = std::fs::remove_dir_all(&run_dir);
    let mut stack = Stack::start(options)?;
    // SAFETY: sched_getscheduler(2) on the pids of children the stack has started.
    let realtime_refused = stack
        .children
        .iter()
        .filter(|c| stack.options.placement.priority_of(&c.name).is_some())
        .any(|c| unsafe { libc::sched_getscheduler(c.pid) } != libc::SCHED_FIFO);
    let mut start: Option<(f64, Instant, Vec<ProcessUse>)> = None;
    let limit = Instant::now() + STACK_RUN_LIMIT;
    while !stack.finished() {
        stack.poll()?;
        if stop.load(Ordering::SeqCst) {
            stack.stop();
            let _ = std::fs::remove_dir_all(&run_dir);
            bail!("interrupted");
        }
        if stack.ended().is_some() || Instant::now() > limit {
            stack.stop();
            bail!(
                "the benchmark stack did not finish; see the logs in {}",
                run_dir.display()
            );
        }
        if start.is_none() && stack.sim_time_s() >= WARM_UP_S {
            let so_far = stack
                .children
                .iter()
                .map(|c| ProcessUse::so_far(&c.name, c.pid))
                .collect();
            start = Some((stack.sim_time_s(), Instant::now(), so_far));
        }
        std::thread::sleep(POLL);
    }
    let (sim1, wall1) = (stack.sim_time_s(), Instant::now());
    let (sim0, wall0, use0) = start.unwrap_or_else(|| {
        let none = stack
            .children
            .iter()
            .map(|c| ProcessUse {
                name: c.name.clone(),
                ..Default::default()
            })
            .collect();
        (0.0, wall1, none)
    });
    let wall_s = (wall1 - wall0).as_secs_f64();
    let processes = stack
        .children
        .iter()
        .zip(use0)
        .map(|(c, before)| ProcessUse::so_far(&c.name, c.pid).since(&before))
        .collect();
    // The processes write their latency logs as they exit.
    stack.stop();
    let servo = read_latencies(&run_dir.join(SERVO_LATENCY_LOG));
    let upward = read_latencies(&run_dir.join(UPWARD_LATENCY_LOG));
    let (servo, upward) = match (servo, upward) {
        (Ok(s), Ok(u)) => (s, u),
        (Err(e), _) | (_, Err(e)) => {
            return Err(e.context(format!("the run's logs are in {}", run_dir.display())));
        }
    };
    let _ = std::fs::remove_dir_all(&run_dir);
    Ok(Measured {
        sim_s: sim1 - sim0,
        wall_s,
        realtime_refused,
        processes,
        servo,
        upward,
    })
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// The floors the stack's paths are compared with.
struct Floors<'a> {
    all: &'a [FloorFigures],
}

impl Floors<'_> {
    fn round_trip(&self, mode: FloorMode) -> Option<&LatencyFigures> {
        self.all.iter().find(|f| f.mode == mode).map(|f| &f.round_trip)
    }

    fn path(&self, values: &mut [u64], transport: Transport) -> Option<PathFigures> {
        let latency = LatencyFigures::of(values)?;
        let nan = Ratios {
            p50: f64::NAN,
            p90: f64::NAN,
            p99: f64::NAN,
            p999: f64::NAN,
            max: f64::NAN,
        };
        let ratio = |m: FloorMode| self.round_trip(m).map_or(nan, |f| latency.ratio_to(f));
        Some(PathFigures {
            hops: PATH_HOPS,
            latency,
            to_event_floor: ratio(FloorMode::Iceoryx2Event),
            to_transport_floor: ratio(FloorMode::of(transport)),
        })
    }
}

/// One way to run the stack: what carries its topics and where its processes run.
#[derive(Debug, Clone)]
struct Setup {
    transport: Transport,
    placement: Placement,
    /// Paced, the leg-procs and main-proc wake this long before each frame is due and look for
    /// it until it comes (`timing.wake_ahead_us`; 0: they block until it wakes them).
    wake_ahead_us: u64,
    /// Lockstep, how long every process looks for its next input before it blocks
    /// (`timing.lockstep_look_first_us`); `None`: the configured default.
    lockstep_look_first_us: Option<u64>,
}

impl Setup {
    fn plain(transport: Transport) -> Self {
        Setup {
            transport,
            placement: Placement::default(),
            wake_ahead_us: 0,
            lockstep_look_first_us: None,
        }
    }

    fn describe(&self) -> String {
        let mut text = self.placement.to_string();
        if self.wake_ahead_us > 0 {
            text += &format!(", woken {} µs ahead", self.wake_ahead_us);
        }
        match self.lockstep_look_first_us {
            Some(0) => text += ", blocking at once",
            Some(us) => text += &format!(", looking {us} µs first"),
            None => {}
        }
        text
    }

    /// The configuration file lines of this setup's timing, if it changes any.
    fn timing_overrides(&self) -> Option<String> {
        let mut text = String::new();
        if self.wake_ahead_us > 0 {
            text += &format!("wake_ahead_us = {}\n", self.wake_ahead_us);
        }
        if let Some(us) = self.lockstep_look_first_us {
            text += &format!("lockstep_look_first_us = {us}\n");
        }
        (!text.is_empty()).then(|| format!("[timing]\n{text}"))
    }
}

/// Measures every transport of `transports` for `seconds` measured simulated seconds each (see
/// [`measure_setups`]).
fn measure_interleaved(
    transports: &[Transport],
    legs: usize,
    lockstep: bool,
    seconds: f64,
    stop: &AtomicBool,
) -> Result<Vec<Measured>> {
    let setups: Vec<Setup> = transports.iter().copied().map(Setup::plain).collect();
    measure_setups(&setups, legs, lockstep, seconds, stop)
}

/// Measures every setup for `seconds` measured simulated seconds each, in two halves in ABBA
/// order (A B C, then C B A), each half after its own warm-up, and merges the halves: so a change
/// of load on the machine during the run weighs on every setup alike.
fn measure_setups(
    setups: &[Setup],
    legs: usize,
    lockstep: bool,
    seconds: f64,
    stop: &AtomicBool,
) -> Result<Vec<Measured>> {
    let half = WARM_UP_S + seconds / 2.0;
    let order: Vec<usize> = (0..setups.len()).chain((0..setups.len()).rev()).collect();
    let mut merged: Vec<Option<Measured>> = setups.iter().map(|_| None).collect();
    for (pass, i) in order.into_iter().enumerate() {
        let setup = &setups[i];
        let t = setup.transport;
        let mode = if lockstep { "lockstep" } else { "paced to real time" };
        eprintln!(
            "{t} ({}), {legs} leg-procs, {mode}: {half} simulated s ...",
            setup.describe()
        );
        let tag = format!("{}-{legs}-{}{pass}", t.name(), if lockstep { "ls" } else { "pc" });
        let mut o = options(&tag, t, legs, lockstep, half)?;
        o.placement = setup.placement.clone();
        let overrides = setup.timing_overrides();
        let config = overrides.as_ref().map(|_| o.run_dir.with_extension("toml"));
        if let (Some(path), Some(text)) = (&config, &overrides) {
            std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
            o.config = Some(path.clone());
        }
        let m = measure(o, stop);
        if let Some(path) = &config {
            let _ = std::fs::remove_file(path);
        }
        let m = m?;
        merged[i] = Some(match merged[i].take() {
            Some(first) => first.merge(m),
            None => m,
        });
    }
    Ok(merged.into_iter().flatten().collect())
}

/// The figures of one transport and leg-proc count from its lockstep and paced measurements.
fn run_figures(transport: Transport, legs: usize, mut ls: Measured, mut pc: Measured, floors: &Floors) -> RunFigures {
    let processes = pc.costs();
    let total: f64 = processes.iter().map(|p| p.cpu_percent).sum();
    let largest = processes.iter().map(|p| p.peak_rss_mb).fold(0.0, f64::max);
    RunFigures {
        transport,
        leg_procs: legs,
        lockstep: LockstepFigures {
            sim_seconds: round2(ls.sim_s),
            wall_seconds: round2(ls.wall_s),
            real_time_factor: round2(ls.sim_s / ls.wall_s.max(1e-9)),
            servo_loop: floors.path(&mut ls.servo, transport),
            upward: floors.path(&mut ls.upward, transport),
        },
        paced: PacedFigures {
            sim_seconds: round2(pc.sim_s),
            wall_seconds: round2(pc.wall_s),
            servo_loop: floors.path(&mut pc.servo, transport),
            upward: floors.path(&mut pc.upward, transport),
            processes,
            total_cpu_percent: round2(total),
            largest_peak_rss_mb: largest,
        },
    }
}

/// Lockstep and paced runs of `transports` with `legs` leg-procs.
fn run_set(
    transports: &[Transport],
    legs: usize,
    (lockstep_s, paced_s): (f64, f64),
    floors: &Floors,
    stop: &AtomicBool,
) -> Result<Vec<RunFigures>> {
    let ls = measure_interleaved(transports, legs, true, lockstep_s, stop)?;
    let pc = measure_interleaved(transports, legs, false, paced_s, stop)?;
    Ok(transports
        .iter()
        .zip(ls.into_iter().zip(pc))
        .map(|(t, (l, p))| run_figures(*t, legs, l, p, floors))
        .collect())
}

fn scaling(runs: &[RunFigures]) -> Vec<ScalingRow> {
    let mut rows: Vec<ScalingRow> = Vec::new();
    for legs in SCALING_LEGS {
        let Some(r) = runs
            .iter()
            .find(|r| r.transport == Transport::default() && r.leg_procs == legs)
        else {
            continue;
        };
        let cpu = |name: &str| {
            r.paced
                .processes
                .iter()
                .find(|p| p.name == name)
                .map_or(0.0, |p| p.cpu_percent)
        };
        let leg_cpu: Vec<f64> = r
            .paced
            .processes
            .iter()
            .filter(|p| p.name.starts_with("leg-"))
            .map(|p| p.cpu_percent)
            .collect();
        let added = rows.last().map(|prev| {
            round2((r.paced.total_cpu_percent - prev.paced_total_cpu_percent) / (legs - prev.leg_procs) as f64)
        });
        rows.push(ScalingRow {
            leg_procs: legs,
            lockstep_real_time_factor: r.lockstep.real_time_factor,
            paced_total_cpu_percent: r.paced.total_cpu_percent,
            body_cpu_percent: cpu("body"),
            main_cpu_percent: cpu("main"),
            mean_leg_proc_cpu_percent: round2(leg_cpu.iter().sum::<f64>() / leg_cpu.len().max(1) as f64),
            added_cpu_per_added_leg_proc_percent: added,
            servo_loop_paced: r.paced.servo_loop.as_ref().map(|p| p.latency),
            upward_paced: r.paced.upward.as_ref().map(|p| p.latency),
            servo_loop_lockstep: r.lockstep.servo_loop.as_ref().map(|p| p.latency),
            upward_lockstep: r.lockstep.upward.as_ref().map(|p| p.latency),
        });
    }
    rows
}

fn targets(floors: &Floors, runs: &[RunFigures], peers: &[Transport], bound: &PhysicsBound) -> Vec<TargetCheck> {
    let mut checks = Vec::new();
    let six = |t: Transport| runs.iter().find(|r| r.transport == t && r.leg_procs == LEG_COUNT);
    let Some(ice) = six(Transport::default()) else {
        return checks;
    };
    for shm in SHARED_MEMORY.into_iter().filter_map(six) {
        shared_memory_targets(&mut checks, floors, shm, peers, &six);
    }
    let rtf = ice.lockstep.real_time_factor;

    checks.push(TargetCheck {
        target: format!(
            "lockstep ≥ {LOCKSTEP_REAL_TIME_TARGET} × real time ({}, six leg-procs)",
            ice.transport
        ),
        measured: format!("{rtf:.2} × real time"),
        met: rtf >= LOCKSTEP_REAL_TIME_TARGET,
    });
    let share = rtf / bound.bound.real_time_factor.max(1e-9);
    checks.push(TargetCheck {
        target: format!(
            "lockstep ≥ {:.0} % of the physics bound ({}, six leg-procs)",
            LOCKSTEP_BOUND_SHARE_TARGET * 100.0,
            ice.transport
        ),
        measured: format!(
            "{rtf:.2} of {:.2} × real time ({:.0} %)",
            bound.bound.real_time_factor,
            share * 100.0
        ),
        met: share >= LOCKSTEP_BOUND_SHARE_TARGET,
    });
    let cpu = ice.paced.total_cpu_percent;
    checks.push(TargetCheck {
        target: format!(
            "all {} processes together ≤ {PACED_CPU_TARGET_PERCENT} % of one core, paced",
            ice.paced.processes.len()
        ),
        measured: format!("{cpu:.1} %"),
        met: cpu <= PACED_CPU_TARGET_PERCENT,
    });
    checks
}

/// The targets of one shared-memory transport: its servo-loop p99 against its own two-hop event
/// floor, and its latency against each socket peer's.
fn shared_memory_targets<'a>(
    checks: &mut Vec<TargetCheck>,
    floors: &Floors,
    ice: &RunFigures,
    peers: &[Transport],
    six: &dyn Fn(Transport) -> Option<&'a RunFigures>,
) {
    let floor_mode = FloorMode::of(ice.transport);
    let floor_p99 = floors.round_trip(floor_mode).map(|f| f.p99_us);
    for (mode, servo) in [
        ("paced", ice.paced.servo_loop.as_ref()),
        ("lockstep", ice.lockstep.servo_loop.as_ref()),
    ] {
        let (measured, met) = match (servo, floor_p99) {
            (Some(s), Some(f)) => {
                let limit = SERVO_P99_FLOOR_RATIO_TARGET * f;
                (
                    format!(
                        "{:.1} µs vs {SERVO_P99_FLOOR_RATIO_TARGET} × {f:.1} µs = {limit:.1} µs ({:.2} ×)",
                        s.latency.p99_us,
                        s.latency.p99_us / f.max(1e-9)
                    ),
                    s.latency.p99_us <= limit,
                )
            }
            _ => ("not measured".into(), false),
        };
        checks.push(TargetCheck {
            target: format!(
                "{} servo-loop p99 ≤ {SERVO_P99_FLOOR_RATIO_TARGET} × the two-hop {} floor's p99 ({mode})",
                ice.transport,
                floor_mode.name()
            ),
            measured,
            met,
        });
    }
    for peer in peers {
        let Some(p) = six(*peer) else { continue };
        for (mode, ours, theirs) in [
            (
                "paced",
                [&ice.paced.servo_loop, &ice.paced.upward],
                [&p.paced.servo_loop, &p.paced.upward],
            ),
            (
                "lockstep",
                [&ice.lockstep.servo_loop, &ice.lockstep.upward],
                [&p.lockstep.servo_loop, &p.lockstep.upward],
            ),
        ] {
            let mut parts = Vec::new();
            let mut met = true;
            for ((name, a), b) in ["servo loop", "upward path"].iter().zip(ours).zip(theirs) {
                match (a, b) {
                    (Some(a), Some(b)) => {
                        let (a, b) = (a.latency, b.latency);
                        met &= a.p50_us < b.p50_us && a.p99_us < b.p99_us;
                        parts.push(format!(
                            "{name} p50 {:.1} vs {:.1}, p99 {:.1} vs {:.1} µs",
                            a.p50_us, b.p50_us, a.p99_us, b.p99_us
                        ));
                    }
                    _ => {
                        met = false;
                        parts.push(format!("{name} not measured"));
                    }
                }
            }
            checks.push(TargetCheck {
                target: format!("{} p50 and p99 below {peer}'s ({mode})", ice.transport),
                measured: parts.join("; "),
                met,
            });
        }
    }
}

fn row(values: [f64; 5]) -> String {
    values.map(|v| format!("{v:.1}")).join(" | ")
}

fn floor_table(out: &mut String, floors: &[FloorFigures]) {
    use std::fmt::Write;
    let event = |hops: u32| {
        floors.iter().find(|f| f.mode == FloorMode::Iceoryx2Event).map(
            |f| {
                if hops == 1 { f.one_hop } else { f.round_trip }
            },
        )
    };
    let _ = writeln!(
        out,
        "| floor | hops | samples | p50 | p90 | p99 | p99.9 | max | p50 ratio | p99 ratio |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for f in floors {
        for (hops, l) in [(1, f.one_hop), (2, f.round_trip)] {
            let r = event(hops).map(|e| l.ratio_to(&e));
            let lost = if hops == 2 && f.lost > 0 {
                format!(" ({} lost)", f.lost)
            } else {
                String::new()
            };
            let _ = writeln!(
                out,
                "| {} {} | {hops} | {}{lost} | {} | {} | {} |",
                f.mode.name(),
                if hops == 1 { "one hop" } else { "round trip" },
                l.samples,
                row(l.row()),
                cell(r.map(|r| r.p50)),
                cell(r.map(|r| r.p99)),
            );
        }
    }
}

fn render(report: &BenchReport) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let m = &report.machine;
    let (l0, l1) = (m.load_average_at_start, report.load_average_at_end);
    let _ = writeln!(
        out,
        "Hannibal stack benchmark{} on {}; load average {:.2} {:.2} {:.2} at start, {:.2} {:.2} {:.2} at end; {:.0} s",
        if report.quick { " (quick)" } else { "" },
        m.description,
        l0[0],
        l0[1],
        l0[2],
        l1[0],
        l1[1],
        l1[2],
        report.wall_seconds
    );
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Latency in µs. Floor: two processes, one sensor frame each way at {:.0} Hz. Stack: servo loop = \
         sensor frame published by body-sim → servo command taken in by body-sim; upward = sensor frame → \
         leg status taken in by main-proc; both {PATH_HOPS} hops. Ratios: each figure over the same figure \
         of the iceoryx2 event floor of the same number of hops.",
        report.floor_rate_hz
    );
    let _ = writeln!(out);
    floor_table(&mut out, &report.floor);
    for r in report.runs.iter().filter(|r| r.leg_procs == LEG_COUNT) {
        for (path, mode, p) in [
            ("servo loop", "paced", &r.paced.servo_loop),
            ("servo loop", "lockstep", &r.lockstep.servo_loop),
            ("upward", "paced", &r.paced.upward),
            ("upward", "lockstep", &r.lockstep.upward),
        ] {
            match p {
                Some(p) => {
                    let _ = writeln!(
                        out,
                        "| stack {path}, {}, {mode} | {} | {} | {} | {} | {} |",
                        r.transport,
                        p.hops,
                        p.latency.samples,
                        row(p.latency.row()),
                        cell(Some(p.to_event_floor.p50)),
                        cell(Some(p.to_event_floor.p99)),
                    );
                }
                None => {
                    let _ = writeln!(
                        out,
                        "| stack {path}, {}, {mode} | {PATH_HOPS} | 0 | - | - | - | - | - | - | - |",
                        r.transport
                    );
                }
            }
        }
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "Throughput and cost, six leg-procs (CPU: user + system time over wall time of the paced run, % of one core; wake-ups: voluntary context switches a second, paced):"
    );
    let _ = writeln!(out);
    let six: Vec<&RunFigures> = report.runs.iter().filter(|r| r.leg_procs == LEG_COUNT).collect();
    let mut header = "| process |".to_string();
    let mut rule = "|---|".to_string();
    for r in &six {
        let _ = write!(
            header,
            " {} CPU % | {} wake-ups/s | {} peak RSS MB |",
            r.transport, r.transport, r.transport
        );
        rule.push_str("---|---|---|");
    }
    let _ = writeln!(out, "{header}");
    let _ = writeln!(out, "{rule}");
    if let Some(first) = six.first() {
        for (i, p) in first.paced.processes.iter().enumerate() {
            let mut line = format!("| {} |", p.name);
            for r in &six {
                match r.paced.processes.get(i) {
                    Some(q) => {
                        let _ = write!(
                            line,
                            " {:.2} | {:.0} | {:.1} |",
                            q.cpu_percent, q.wake_ups_per_s, q.peak_rss_mb
                        );
                    }
                    None => line.push_str(" - | - | - |"),
                }
            }
            let _ = writeln!(out, "{line}");
        }
    }
    let mut total = "| **total paced** |".to_string();
    let mut speed = "| **lockstep, x real time** |".to_string();
    for r in &six {
        let _ = write!(
            total,
            " {:.2} | {:.0} | {:.1} (largest) |",
            r.paced.total_cpu_percent,
            r.paced.processes.iter().map(|p| p.wake_ups_per_s).sum::<f64>(),
            r.paced.largest_peak_rss_mb
        );
        let _ = write!(speed, " {:.2} | | |", r.lockstep.real_time_factor);
    }
    let _ = writeln!(out, "{total}");
    let _ = writeln!(out, "{speed}");
    let _ = writeln!(out);
    let lockstep_rtf = six
        .iter()
        .find(|r| r.transport == Transport::default())
        .map(|r| r.lockstep.real_time_factor);
    physics_bound::render(&mut out, &report.physics_bound, lockstep_rtf);
    placement_table(&mut out, &report.placements);
    lockstep_wait_table(&mut out, &report.lockstep_waits);
    let _ = writeln!(out, "Scaling over {} (latency paced, µs):", Transport::default());
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "| leg-procs | lockstep x real time | paced CPU total % | body % | main % | per leg-proc % | added CPU per added leg-proc % | servo p50 | servo p99 | upward p50 | upward p99 |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|");
    for s in &report.scaling {
        let _ = writeln!(
            out,
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} | {} |",
            s.leg_procs,
            s.lockstep_real_time_factor,
            s.paced_total_cpu_percent,
            s.body_cpu_percent,
            s.main_cpu_percent,
            s.mean_leg_proc_cpu_percent,
            s.added_cpu_per_added_leg_proc_percent
                .map_or("-".into(), |v| format!("{v:.2}")),
            cell(s.servo_loop_paced.map(|l| l.p50_us)),
            cell(s.servo_loop_paced.map(|l| l.p99_us)),
            cell(s.upward_paced.map(|l| l.p50_us)),
            cell(s.upward_paced.map(|l| l.p99_us)),
        );
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "Targets:");
    let _ = writeln!(out);
    let _ = writeln!(out, "| target | measured | met |");
    let _ = writeln!(out, "|---|---|---|");
    for t in &report.targets {
        let _ = writeln!(
            out,
            "| {} | {} | {} |",
            t.target,
            t.measured,
            if t.met { "yes" } else { "**no**" }
        );
    }
    out
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))
}

fn frame_rate_hz() -> f64 {
    StackConfig::default().rates.sensor_hz as f64
}

fn measure_floors(samples: u64, stop: &AtomicBool) -> Result<Vec<FloorFigures>> {
    let rate = frame_rate_hz();
    let stopped = || stop.load(Ordering::SeqCst);
    FloorMode::ALL
        .iter()
        .map(|m| {
            eprintln!("floor {}: {samples} round trips at {rate} Hz ...", m.name());
            floor::measure(*m, samples, rate, &Placement::default(), &stopped)
        })
        .collect()
}

/// Every transport of `transports` with each placement (the scheduler's choice and
/// [`SPLIT_PLACEMENT`], each at normal priority and at [`GRADED_PRIORITIES`]), and left to the
/// scheduler but woken [`WAKE_AHEAD_US`] ahead of each frame, paced with six leg-procs.
fn measure_placements(
    transports: &[Transport],
    seconds: f64,
    floor_samples: u64,
    stop: &AtomicBool,
) -> Result<Vec<SetupFigures>> {
    let cpus = crate::placement::allowed_cpus();
    let mut maps = vec![("any CPU", "")];
    if cpus.starts_with(&[0, 1]) {
        maps.push(("split", SPLIT_PLACEMENT));
    }
    let mut setups = Vec::new();
    for t in transports {
        for (name, map) in &maps {
            for (realtime, label) in [("", ""), (GRADED_PRIORITIES, ", graded SCHED_FIFO")] {
                let placement = Placement::parse(map, realtime, &cpus)
                    .map_err(anyhow::Error::msg)?
                    .named(&format!("{name}{label}"));
                setups.push(Setup {
                    placement,
                    ..Setup::plain(*t)
                });
            }
        }
        setups.push(Setup {
            wake_ahead_us: WAKE_AHEAD_US,
            ..Setup::plain(*t)
        });
    }
    let mut figures = setup_figures(&setups, false, seconds, stop)?;
    // The floor of each transport in each placement (a setup woken ahead is placed as the
    // scheduler's choice, and shares its floor).
    let rate = frame_rate_hz();
    let mut measured: Vec<(Transport, String, LatencyFigures)> = Vec::new();
    for (f, placement) in figures.iter_mut().zip(setups.iter().map(|s| &s.placement)) {
        let key = placement.to_string();
        let known = measured.iter().find(|(t, k, _)| *t == f.transport && *k == key);
        f.floor_round_trip = match known {
            Some((_, _, l)) => Some(*l),
            None => {
                let mode = FloorMode::of(f.transport);
                eprintln!(
                    "floor {} ({key}): {floor_samples} round trips at {rate} Hz ...",
                    mode.name()
                );
                let l =
                    floor::measure(mode, floor_samples, rate, placement, &|| stop.load(Ordering::SeqCst))?.round_trip;
                measured.push((f.transport, key, l));
                Some(l)
            }
        };
    }
    Ok(figures)
}

/// The target of the best placement: its servo-loop p99 at most [`SERVO_P99_FLOOR_RATIO_TARGET`]
/// times the two-hop floor of the same placement, paced, over the default transport.
fn placement_target(setups: &[SetupFigures]) -> Option<TargetCheck> {
    let best = setups
        .iter()
        .filter(|f| f.transport == Transport::default())
        .filter_map(|f| f.servo_p99_over_floor().map(|r| (f, r)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let (f, r) = best;
    Some(TargetCheck {
        target: format!(
            "best placement's servo-loop p99 ≤ {SERVO_P99_FLOOR_RATIO_TARGET} × the two-hop floor of the same placement ({}, paced)",
            f.transport
        ),
        measured: format!(
            "{}: {:.1} µs vs {SERVO_P99_FLOOR_RATIO_TARGET} × {:.1} µs ({r:.2} ×)",
            f.placement,
            f.servo_loop.map_or(0.0, |l| l.p99_us),
            f.floor_round_trip.map_or(0.0, |l| l.p99_us)
        ),
        met: r <= SERVO_P99_FLOOR_RATIO_TARGET,
    })
}

/// Every transport of `transports` in lockstep with six leg-procs, its processes looking for
/// their next input first (the default) and blocking at once.
fn measure_lockstep_waits(transports: &[Transport], seconds: f64, stop: &AtomicBool) -> Result<Vec<SetupFigures>> {
    let looking = StackConfig::default().timing.lockstep_look_first_us;
    let mut setups = Vec::new();
    for t in transports {
        for look_first_us in [looking, 0] {
            setups.push(Setup {
                lockstep_look_first_us: Some(look_first_us),
                ..Setup::plain(*t)
            });
        }
    }
    setup_figures(&setups, true, seconds, stop)
}

/// Measures `setups` with six leg-procs (see [`measure_setups`]), each summed up over its
/// processes.
fn setup_figures(setups: &[Setup], lockstep: bool, seconds: f64, stop: &AtomicBool) -> Result<Vec<SetupFigures>> {
    let measured = measure_setups(setups, LEG_COUNT, lockstep, seconds, stop)?;
    Ok(setups
        .iter()
        .zip(measured)
        .map(|(setup, mut m)| {
            let costs = m.costs();
            SetupFigures {
                transport: setup.transport,
                placement: setup.describe(),
                realtime_refused: m.realtime_refused,
                sim_seconds: round2(m.sim_s),
                wall_seconds: round2(m.wall_s),
                servo_loop: LatencyFigures::of(&mut m.servo),
                upward: LatencyFigures::of(&mut m.upward),
                total_cpu_percent: round2(costs.iter().map(|c| c.cpu_percent).sum()),
                total_wake_ups_per_s: costs.iter().map(|c| c.wake_ups_per_s).sum(),
                floor_round_trip: None,
            }
        })
        .collect())
}

fn placement_table(out: &mut String, setups: &[SetupFigures]) {
    let caption = format!(
        "Wake-up, CPU placement and priority, paced, six leg-procs (latency in µs; split: \
         `{SPLIT_PLACEMENT}`; graded SCHED_FIFO: `{GRADED_PRIORITIES}`; woken ahead: the leg-procs and main-proc \
         wake before each frame is due and look for it until it comes):"
    );
    setup_table(out, &caption, "placement", setups, false);
}

fn lockstep_wait_table(out: &mut String, setups: &[SetupFigures]) {
    let caption = "Lockstep wake-up, six leg-procs (latency in µs; looking first, the default: every process \
                   looks for its next input without blocking, yielding the CPU between looks, for up to \
                   `timing.lockstep_look_first_us` before it blocks; CPU: user + system time over wall time, \
                   % of one core):";
    setup_table(out, caption, "wait", setups, true);
}

/// A table of setups, one a row: how each was set up (the column `setup_column`), its speed if
/// `with_speed`, its latencies, CPU and wake-ups, and the floor of its placement where measured.
fn setup_table(out: &mut String, caption: &str, setup_column: &str, setups: &[SetupFigures], with_speed: bool) {
    use std::fmt::Write;
    let _ = writeln!(out, "{caption}");
    let _ = writeln!(out);
    let speed_column = if with_speed { " x real time |" } else { "" };
    let with_floor = setups.iter().any(|f| f.floor_round_trip.is_some());
    let floor_columns = if with_floor {
        " floor p99 | servo p99 over floor p99 |"
    } else {
        ""
    };
    let _ = writeln!(
        out,
        "| transport | {setup_column} |{speed_column} servo p50 | servo p99 | upward p50 | upward p99 | CPU total % | wake-ups/s |{floor_columns}"
    );
    let _ = writeln!(
        out,
        "|---|---|{}---|---|---|---|---|---|{}",
        if with_speed { "---|" } else { "" },
        if with_floor { "---|---|" } else { "" }
    );
    for f in setups {
        let refused = if f.realtime_refused {
            " (refused: normal priority)"
        } else {
            ""
        };
        let speed = if with_speed {
            format!(" {:.2} |", f.sim_seconds / f.wall_seconds.max(1e-9))
        } else {
            String::new()
        };
        let floor = if with_floor {
            format!(
                " {} | {} |",
                cell(f.floor_round_trip.map(|l| l.p99_us)),
                cell(f.servo_p99_over_floor())
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "| {} | {}{refused} |{speed} {} | {} | {} | {} | {:.2} | {:.0} |{floor}",
            f.transport,
            f.placement,
            cell(f.servo_loop.map(|l| l.p50_us)),
            cell(f.servo_loop.map(|l| l.p99_us)),
            cell(f.upward.map(|l| l.p50_us)),
            cell(f.upward.map(|l| l.p99_us)),
            f.total_cpu_percent,
            f.total_wake_ups_per_s
        );
    }
    let _ = writeln!(out);
}

/// A lockstep run over iceoryx2 with six leg-procs for `seconds` measured simulated seconds that
/// records its drives, then body-sim alone replaying them ([`physics_bound`]).
fn measure_physics_bound(seconds: f64, stop: &AtomicBool) -> Result<PhysicsBound> {
    let mut recording = options("record", Transport::default(), LEG_COUNT, true, WARM_UP_S + seconds)?;
    let scratch = std::env::temp_dir().join(format!("hannibal-bench-{}-drives", std::process::id()));
    std::fs::create_dir_all(&scratch).with_context(|| format!("cannot create {}", scratch.display()))?;
    let log = scratch.join("drives.csv");
    recording.record_drives = Some(log.clone());
    eprintln!(
        "physics bound: {}, {LEG_COUNT} leg-procs, lockstep, recording the drives ...",
        Transport::default()
    );
    let result = measure(recording, stop).and_then(|recorded| {
        let rtf = recorded.sim_s / recorded.wall_s.max(1e-9);
        physics_bound::measure(&log, recorded.sim_s, rtf, &scratch)
    });
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

/// `hannibal bench [--quick]`.
pub fn run(quick: bool, json: &Path) -> Result<ExitCode> {
    let stop = stop_flag()?;
    let started = Instant::now();
    let machine = machine();
    let floor = measure_floors(if quick { QUICK_FLOOR_SAMPLES } else { FLOOR_SAMPLES }, &stop)?;
    let floors = Floors { all: &floor };
    let (six, fewer) = if quick {
        (QUICK_SIX_LEG_S, QUICK_SCALING_S)
    } else {
        (SIX_LEG_S, SCALING_S)
    };
    let peers: &[Transport] = if quick { &QUICK_PEERS } else { &PEERS };
    let transports: Vec<Transport> = SHARED_MEMORY.iter().chain(peers).copied().collect();
    let mut runs = run_set(&transports, LEG_COUNT, six, &floors, &stop)?;
    for legs in SCALING_LEGS.into_iter().filter(|n| *n != LEG_COUNT) {
        runs.extend(run_set(&[Transport::default()], legs, fewer, &floors, &stop)?);
    }
    let physics_bound = measure_physics_bound(six.0 / 2.0, &stop)?;
    let placement_s = if quick { QUICK_PLACEMENT_S } else { PLACEMENT_S };
    let placement_floor = if quick {
        QUICK_PLACEMENT_FLOOR_SAMPLES
    } else {
        PLACEMENT_FLOOR_SAMPLES
    };
    let placements = measure_placements(&transports, placement_s, placement_floor, &stop)?;
    let lockstep_wait_s = if quick { QUICK_LOCKSTEP_WAIT_S } else { LOCKSTEP_WAIT_S };
    let lockstep_waits = measure_lockstep_waits(&transports, lockstep_wait_s, &stop)?;
    let report = BenchReport {
        quick,
        machine,
        load_average_at_end: load_average(),
        wall_seconds: round2(started.elapsed().as_secs_f64()),
        floor_rate_hz: frame_rate_hz(),
        scaling: scaling(&runs),
        targets: targets(&floors, &runs, peers, &physics_bound)
            .into_iter()
            .chain(placement_target(&placements))
            .collect(),
        physics_bound,
        placements,
        lockstep_waits,
        floor: floor.clone(),
        runs,
    };
    print!("{}", render(&report));
    write_json(json, &report)?;
    eprintln!("figures written to {}", json.display());
    Ok(ExitCode::SUCCESS)
}

/// The hidden `hannibal floor`: the floor alone.
pub fn floor_only(samples: u64, json: &Path) -> Result<ExitCode> {
    if samples == 0 {
        bail!(crate::BadInput("--samples must be at least 1".into()));
    }
    let stop = stop_flag()?;
    let machine = machine();
    let floor = measure_floors(samples, &stop)?;
    let mut out = format!("Floor on {}\n\n", machine.description);
    floor_table(&mut out, &floor);
    print!("{out}");
    write_json(
        json,
        &FloorReport {
            machine,
            floor_rate_hz: frame_rate_hz(),
            floor,
        },
    )?;
    eprintln!("figures written to {}", json.display());
    Ok(ExitCode::SUCCESS)
}

/// The default JSON file of `bench`.
pub fn default_json() -> PathBuf {
    PathBuf::from("bench.json")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lat(p50: f64, p99: f64) -> LatencyFigures {
        LatencyFigures {
            samples: 100,
            p50_us: p50,
            p90_us: p50,
            p99_us: p99,
            p999_us: p99,
            max_us: p99,
        }
    }

    fn floor(mode: FloorMode, rt: LatencyFigures) -> FloorFigures {
        FloorFigures {
            mode,
            namespace: "unit".into(),
            one_hop: rt,
            round_trip: rt,
            lost: 0,
        }
    }

    fn run(t: Transport, legs: usize, floors: &Floors, servo: LatencyFigures, cpu: f64, rtf: f64) -> RunFigures {
        let path = |l: LatencyFigures| {
            let mut v: Vec<u64> = vec![(l.p50_us * 1000.0) as u64; 98];
            v.extend([(l.p99_us * 1000.0) as u64; 2]);
            floors.path(&mut v, t)
        };
        let processes: Vec<ProcessCost> = std::iter::once("body".to_string())
            .chain((0..legs).map(|i| format!("leg-{}", Leg::ALL[i])))
            .chain(std::iter::once("main".to_string()))
            .map(|name| ProcessCost {
                name,
                cpu_percent: cpu / (legs + 2) as f64,
                peak_rss_mb: 8.0,
                wake_ups_per_s: 400.0,
            })
            .collect();
        RunFigures {
            transport: t,
            leg_procs: legs,
            lockstep: LockstepFigures {
                sim_seconds: 10.0,
                wall_seconds: 10.0 / rtf,
                real_time_factor: rtf,
                servo_loop: path(servo),
                upward: path(servo),
            },
            paced: PacedFigures {
                sim_seconds: 10.0,
                wall_seconds: 10.0,
                servo_loop: path(servo),
                upward: path(servo),
                processes,
                total_cpu_percent: cpu,
                largest_peak_rss_mb: 8.0,
            },
        }
    }

    #[test]
    fn two_halves_merge_into_one_measurement() {
        let half = |sim: f64, wall: f64, cpu: f64, rss: f64, lat: u64| Measured {
            sim_s: sim,
            wall_s: wall,
            realtime_refused: false,
            processes: vec![
                ProcessUse {
                    name: "body".into(),
                    cpu_s: cpu,
                    peak_rss_mb: rss,
                    wake_ups: 1000,
                },
                ProcessUse {
                    name: "main".into(),
                    cpu_s: cpu / 10.0,
                    peak_rss_mb: 5.0,
                    wake_ups: 200,
                },
            ],
            servo: vec![lat; 3],
            upward: vec![lat; 2],
        };
        let m = half(10.0, 1.0, 0.05, 9.0, 100).merge(half(10.0, 3.0, 0.15, 11.0, 300));
        assert_eq!((m.sim_s, m.wall_s), (20.0, 4.0));
        assert_eq!(m.servo, vec![100, 100, 100, 300, 300, 300]);
        assert_eq!(m.upward.len(), 4);
        let costs = m.costs();
        assert_eq!(costs[0].cpu_percent, 5.0, "0.2 CPU s over 4 wall s");
        assert_eq!(costs[0].peak_rss_mb, 11.0);
        assert_eq!(costs[1].cpu_percent, 0.5);
        assert_eq!(costs[0].wake_ups_per_s, 500.0, "2000 wake-ups over 4 wall s");
    }

    #[test]
    fn targets_compare_the_stack_with_the_floor_and_the_peer() {
        let all = [
            floor(FloorMode::Iceoryx2Event, lat(50.0, 100.0)),
            floor(FloorMode::Iceoryx2SemEvent, lat(40.0, 80.0)),
            floor(FloorMode::Udp, lat(80.0, 150.0)),
        ];
        let floors = Floors { all: &all };
        let runs = vec![
            run(Transport::Iceoryx2, 6, &floors, lat(120.0, 190.0), 10.0, 16.0),
            run(Transport::Iceoryx2Sem, 6, &floors, lat(100.0, 150.0), 10.0, 16.0),
            run(Transport::Udp, 6, &floors, lat(150.0, 400.0), 25.0, 7.0),
            run(Transport::Iceoryx2Sem, 1, &floors, lat(60.0, 90.0), 8.0, 12.0),
        ];
        let bound = physics_bound::example(18.0);
        let checks = targets(&floors, &runs, &[Transport::Udp], &bound);
        let met: Vec<bool> = checks.iter().map(|c| c.met).collect();
        // Each shared-memory transport: servo p99 190 ≤ 2 × 100 and 150 ≤ 2 × 80 (paced,
        // lockstep), below udp (paced, lockstep); then 16 ≥ 15; 16 of 18 is 89 % of the bound;
        // 10 ≤ 12.
        assert_eq!(met, vec![true; 11], "{checks:?}");
        assert!(
            checks[4].target.contains("iceoryx2-sem servo-loop")
                && checks[4].target.contains("iceoryx2-sem-event floor"),
            "the semaphore transport is held to its own floor: {}",
            checks[4].target
        );
        // Against its own floor, not the datagram event's: 170 is within 2 × 100 but not 2 × 80.
        let sem_slow = vec![
            run(Transport::Iceoryx2, 6, &floors, lat(120.0, 190.0), 10.0, 16.0),
            run(Transport::Iceoryx2Sem, 6, &floors, lat(100.0, 170.0), 10.0, 16.0),
        ];
        let met: Vec<bool> = targets(&floors, &sem_slow, &[], &bound).iter().map(|c| c.met).collect();
        assert_eq!(met, vec![true, true, false, false, true, true, true]);
        let s = &runs[0].paced.servo_loop.as_ref().unwrap();
        assert_eq!(s.to_event_floor.p50, 2.4);
        assert_eq!(s.to_transport_floor.p50, 2.4, "iceoryx2's own floor is the event floor");
        let u = &runs[2].paced.servo_loop.as_ref().unwrap();
        assert_eq!(u.to_transport_floor.p99, 2.67);

        let slow = vec![
            run(Transport::Iceoryx2Sem, 6, &floors, lat(120.0, 250.0), 30.0, 5.0),
            run(Transport::Udp, 6, &floors, lat(100.0, 400.0), 25.0, 7.0),
        ];
        let met: Vec<bool> = targets(&floors, &slow, &[Transport::Udp], &bound)
            .iter()
            .map(|c| c.met)
            .collect();
        assert_eq!(met, vec![false; 7]);

        let rows = scaling(&runs);
        assert_eq!(rows.iter().map(|r| r.leg_procs).collect::<Vec<_>>(), vec![1, 6]);
        assert_eq!(rows[1].added_cpu_per_added_leg_proc_percent, Some(0.4));
        assert_eq!(rows[0].added_cpu_per_added_leg_proc_percent, None);

        let report = BenchReport {
            quick: true,
            machine: machine(),
            load_average_at_end: load_average(),
            wall_seconds: 1.0,
            floor_rate_hz: 200.0,
            floor: all.to_vec(),
            scaling: rows,
            targets: checks,
            physics_bound: bound,
            placements: vec![SetupFigures {
                transport: Transport::Iceoryx2,
                placement: "body=0, SCHED_FIFO 10".into(),
                realtime_refused: true,
                sim_seconds: 4.0,
                wall_seconds: 4.0,
                servo_loop: Some(lat(100.0, 200.0)),
                upward: None,
                total_cpu_percent: 15.0,
                total_wake_ups_per_s: 2000.0,
                floor_round_trip: Some(lat(40.0, 80.0)),
            }],
            lockstep_waits: vec![SetupFigures {
                transport: Transport::Iceoryx2Sem,
                placement: Setup {
                    lockstep_look_first_us: Some(0),
                    ..Setup::plain(Transport::Iceoryx2Sem)
                }
                .describe(),
                realtime_refused: false,
                sim_seconds: 30.0,
                wall_seconds: 2.0,
                servo_loop: Some(lat(50.0, 250.0)),
                upward: None,
                total_cpu_percent: 120.0,
                total_wake_ups_per_s: 9000.0,
                floor_round_trip: None,
            }],
            runs,
        };
        let text = render(&report);
        for needle in [
            "| iceoryx2-event round trip | 2 |",
            "| stack servo loop, iceoryx2, paced | 2 | 100 |",
            "| **total paced** | 10.00 |",
            "| 6 | 16.00 | 10.00 |",
            "| lockstep ≥ 15 × real time (iceoryx2-sem, six leg-procs) | 16.00 × real time | yes |",
            "| lockstep, iceoryx2-sem, six leg-procs (above) | 16.00 | 0.89 |",
            "| iceoryx2 | body=0, SCHED_FIFO 10 (refused: normal priority) | 100.0 | 200.0 | - | - | 15.00 | 2000 | 80.0 | 2.5 |",
            "| iceoryx2-sem | any CPU, blocking at once | 15.00 | 50.0 | 250.0 | - | - | 120.00 | 9000 |",
        ] {
            assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
        }
    }

    #[test]
    fn the_best_placement_is_held_to_the_floor_of_its_own_placement() {
        let setup = |t: Transport, placement: &str, servo_p99: f64, floor_p99: Option<f64>| SetupFigures {
            transport: t,
            placement: placement.into(),
            realtime_refused: false,
            sim_seconds: 4.0,
            wall_seconds: 4.0,
            servo_loop: Some(lat(50.0, servo_p99)),
            upward: None,
            total_cpu_percent: 10.0,
            total_wake_ups_per_s: 2000.0,
            floor_round_trip: floor_p99.map(|p| lat(20.0, p)),
        };
        let sem = Transport::Iceoryx2Sem;
        // UDP's 1.0 × is another transport's; of the default's, the split at 1.5 × is the best.
        let setups = [
            setup(sem, "any CPU", 250.0, Some(100.0)),
            setup(sem, "split", 120.0, Some(80.0)),
            setup(sem, "any CPU, woken 150 µs ahead", 100.0, None),
            setup(Transport::Udp, "any CPU", 100.0, Some(100.0)),
        ];
        let check = placement_target(&setups).expect("a check");
        assert!(check.met, "{check:?}");
        assert!(check.measured.starts_with("split: 120.0 µs"), "{}", check.measured);
        assert!(check.measured.contains("(1.50 ×)"), "{}", check.measured);
        let worse = [setup(sem, "split", 250.0, Some(80.0))];
        assert!(!placement_target(&worse).unwrap().met);
        assert!(placement_target(&[setup(sem, "split", 250.0, None)]).is_none());
    }
}
