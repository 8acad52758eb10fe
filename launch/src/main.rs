//! `hannibal`: the launcher of the Hannibal stack (DESIGN §9.1).
//!
//! `hannibal run` starts body-sim, six leg-procs and main-proc, shows each leg live, and on exit
//! (duration reached, Ctrl-C, SIGTERM) stops every process and writes `summary.json` in the run
//! folder beside each process's log. `hannibal ps` lists a running set. `hannibal bench` measures
//! the latency of the stack's paths beside the raw iceoryx2 floor and a socket-based peer, lockstep
//! speed, the per-process cost of a paced run, and how it all scales with the number of leg-procs.
//! `hannibal sweep` walks a world once per sensor-noise seed and tabulates how each run ended.
//! `hannibal fault` and `hannibal clear` inject and clear faults in a running stack; `hannibal
//! kill|stop|cont` signal one of its processes.

mod bench;
mod fault;
mod figures;
mod floor;
mod physics_bound;
mod placement;
mod procfs;
mod signal;
mod stack;
mod status;
mod summary;
mod sweep;
mod view;

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use ipc_types::bus::list_nodes;
use ipc_types::process::{init_tracing, parse_namespace};
use ipc_types::service::DEFAULT_NAMESPACE;
use ipc_types::{Leg, Namespace, Transport};
use robot_model::schedule::{FaultSchedule, ProcessAction};
use robot_model::{StackConfig, World};

use crate::placement::Placement;
use crate::stack::{DRIVE_LOG, Stack, StackOptions};
use crate::summary::Summary;

/// How often the launcher looks at its children and the bus.
const POLL: Duration = Duration::from_millis(20);
/// How often the live view refreshes.
const VIEW_PERIOD: Duration = Duration::from_secs(1);

#[derive(Debug, Parser)]
#[command(
    name = "hannibal",
    version,
    about = "Start, watch and measure the Hannibal robot stack"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Start the process set; live status unless --headless; stop on duration, Ctrl-C or SIGTERM.
    Run(RunArgs),
    /// Inject a fault (DESIGN §5) into a running stack: LEG TARGET MODE [VALUE].
    Fault(fault::FaultArgs),
    /// Clear (repair) the fault of a channel or joint in a running stack: LEG TARGET.
    Clear(fault::ClearArgs),
    /// SIGKILL to one process of a running stack (a leg-proc: a local-processor failure).
    Kill(signal::SignalArgs),
    /// SIGSTOP to one process of a running stack (hangs it).
    Stop(signal::SignalArgs),
    /// SIGCONT to a stopped process of a running stack.
    Cont(signal::SignalArgs),
    /// Restart one process of a running stack (the launcher stops it if it runs and starts it
    /// again): the repair of a killed leg-proc.
    Restart(signal::SignalArgs),
    /// Every leg's health in a running stack: its leg-proc, lesion, and each sensor's pain,
    /// injury state and recalibrated offset (`--json`: DESIGN §9.3).
    Status(status::StatusArgs),
    /// List the processes of a running set, with their PIDs and state.
    Ps {
        #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
        namespace: Namespace,
    },
    /// Measure latency (beside the iceoryx2 floor and a socket peer), lockstep speed, and the CPU
    /// and memory of each process paced to real time, with 1, 2, 4 and 6 leg-procs.
    Bench {
        /// A shorter run.
        #[arg(long)]
        quick: bool,
        /// Where to write every figure as JSON.
        #[arg(long, default_value_os_t = bench::default_json())]
        json: PathBuf,
    },
    /// Walk a world once per sensor-noise seed (lockstep, one run after another) and print how
    /// each run ended: fell or not, where it stopped, holes, pauses.
    Sweep(sweep::SweepArgs),
    /// The floor alone: one hop and the round trip between two processes over each transport.
    #[command(hide = true)]
    Floor {
        /// Counted round trips per transport.
        #[arg(long, default_value_t = 1000)]
        samples: u64,
        /// Where to write the figures as JSON.
        #[arg(long, default_value = "floor.json")]
        json: PathBuf,
    },
    /// One end of a floor measurement (started by `bench` and `floor`).
    #[command(hide = true)]
    FloorPeer(floor::PeerArgs),
}

#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// World file (TOML); the built-in default world (holes and a cliff) if not given.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Configuration file (TOML) overriding the stack's defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run in lockstep, as fast as the processes allow, instead of paced to real time.
    #[arg(long)]
    lockstep: bool,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// The stack's namespace.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    namespace: Namespace,
    /// No live view.
    #[arg(long)]
    headless: bool,
    /// Run folder for the logs and summary.json (default: runs/<time>-<ns>).
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Restart a process that dies (every process without a policy of its own in the config's
    /// `[restart.processes]`).
    #[arg(long, overrides_with = "no_respawn")]
    respawn: bool,
    /// Do not restart a process that dies (the default).
    #[arg(long)]
    no_respawn: bool,
    /// Restarts after which a process that keeps dying stays down (default: restart.max_restarts).
    #[arg(long)]
    max_restarts: Option<u32>,
    /// Wall-clock seconds from a death to the restart (default: restart.restart_delay_s).
    #[arg(long)]
    restart_delay: Option<f64>,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Which leg processors to start, comma-separated (default: all six).
    #[arg(long, value_delimiter = ',')]
    legs: Option<Vec<Leg>>,
    /// What carries the control topics: iceoryx2 shared memory (the stack's design), or
    /// datagrams on loopback (udp, unix) for comparison.
    #[arg(long, value_enum, default_value_t = Transport::default())]
    transport: Transport,
    /// Write every servo-loop and upward-path latency sample into the run folder
    /// (servo-latency.csv, upward-latency.csv).
    #[arg(long)]
    latency_logs: bool,
    /// Record every frame's joint drives into the run folder (drives.csv); `body-sim
    /// --replay-drives` steps the same physics from it with no other process.
    #[arg(long)]
    record_drives: bool,
    /// A fault timeline (TOML, DESIGN §9.2) that body-sim plays: faults injected and cleared at
    /// simulation times.
    #[arg(long)]
    faults: Option<PathBuf>,
    /// CPU placement of the processes, e.g. `body=0,main=1,legs=0-1` (see the README).
    #[arg(long, default_value = "")]
    cpus: String,
    /// SCHED_FIFO real-time priorities (1-99), where the system allows them: one for every
    /// process (`10`) or a map (`body=10,main=15,legs=20`, see the README).
    #[arg(long, default_value = "")]
    realtime: String,
}

/// An error in the user's input: exit status 2.
#[derive(Debug)]
pub struct BadInput(pub String);

impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadInput {}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing();
    let span = tracing::info_span!("launcher");
    let _guard = span.enter();
    let result = match cli.command {
        Cmd::Run(args) => run(args),
        Cmd::Ps { namespace } => ps(&namespace),
        Cmd::Status(args) => status::run(args),
        Cmd::Fault(args) => fault::inject(args),
        Cmd::Clear(args) => fault::clear(args),
        Cmd::Kill(args) => signal::send(ProcessAction::Kill, args),
        Cmd::Stop(args) => signal::send(ProcessAction::Stop, args),
        Cmd::Cont(args) => signal::send(ProcessAction::Cont, args),
        Cmd::Restart(args) => signal::send(ProcessAction::Restart, args),
        Cmd::Bench { quick, json } => bench::run(quick, &json),
        Cmd::Sweep(args) => stop_flag()
            .and_then(|stop| sweep::run(args, stop))
            .map(|_| ExitCode::SUCCESS),
        Cmd::Floor { samples, json } => bench::floor_only(samples, &json),
        Cmd::FloorPeer(args) => floor::peer(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("hannibal: {e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Checks the inputs of `run` before anything starts.
fn options(args: &RunArgs) -> Result<StackOptions> {
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(BadInput(format!("--duration must be a positive number of seconds, not {d}")).into());
    }
    World::load_or_default(args.world.as_deref()).map_err(|e| BadInput(e.to_string()))?;
    let schedule = match &args.faults {
        Some(path) => FaultSchedule::load(path).map_err(|e| BadInput(e.to_string()))?,
        None => FaultSchedule::default(),
    };
    if let (Some((at_s, line)), Some(d), Some(path)) = (schedule.last(), args.duration, &args.faults)
        && at_s > d
    {
        return Err(BadInput(format!(
            "fault timeline {}, line {line}: the event at {at_s} s comes after the run's --duration {d} s",
            path.display()
        ))
        .into());
    }
    let config = StackConfig::load_or_default(args.config.as_deref()).map_err(|e| BadInput(e.to_string()))?;
    let placement = Placement::parse(&args.cpus, &args.realtime, &placement::allowed_cpus()).map_err(BadInput)?;
    if placement.realtime() && config.timing.wake_ahead_us > 0 && !args.lockstep {
        return Err(BadInput(
            "--realtime cannot be combined with timing.wake_ahead_us: a real-time process looking for its frame \
             would keep a lower-priority body-sim from sending it"
                .into(),
        )
        .into());
    }
    let mut restart = config.restart.clone();
    if args.respawn || args.no_respawn {
        restart.respawn = args.respawn && !args.no_respawn;
    }
    if let Some(n) = args.max_restarts {
        restart.max_restarts = n;
    }
    if let Some(d) = args.restart_delay {
        if !(d.is_finite() && d >= 0.0) {
            return Err(BadInput(format!("--restart-delay must be a number of seconds >= 0, not {d}")).into());
        }
        restart.restart_delay_s = d;
    }
    let run_dir = match &args.run_dir {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("{}-{}", now_s(), args.namespace)),
    };
    let absolute = |p: &PathBuf| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
    Ok(StackOptions {
        namespace: args.namespace.clone(),
        world: args.world.as_ref().map(absolute),
        faults: args.faults.as_ref().map(absolute),
        process_events: schedule.process_events,
        config: args.config.as_ref().map(absolute),
        lockstep: args.lockstep,
        duration: args.duration,
        seed: args.seed,
        restart,
        lockstep_answer_timeout: Duration::from_millis(config.timing.lockstep_answer_timeout_ms),
        legs: args.legs.clone().unwrap_or_else(|| Leg::ALL.to_vec()),
        transport: args.transport,
        latency_logs: args.latency_logs,
        record_drives: args.record_drives.then(|| run_dir.join(DRIVE_LOG)),
        placement,
        run_dir,
    })
}

/// Seconds since the Unix epoch (names of run folders).
fn now_s() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Ctrl-C and SIGTERM set this flag.
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("cannot install the signal handler")?;
    Ok(stop)
}

/// How a run ended.
struct Finished {
    summary: Summary,
    run_dir: PathBuf,
    /// Why the set stopped before its end (body-sim or main-proc lost), if it did.
    ended: Option<String>,
}

/// Starts the set, runs it until its duration, a stop signal or the loss of body-sim (live view
/// unless headless), stops it and writes `summary.json`.
fn run_stack(options: StackOptions, headless: bool, stop: &AtomicBool) -> Result<Finished> {
    let run_dir = options.run_dir.clone();
    let mut stack = Stack::start(options)?;
    let mut next_view = Instant::now() + VIEW_PERIOD;
    let mut stdout = std::io::stdout();
    loop {
        stack.poll()?;
        if stop.load(Ordering::SeqCst) || stack.finished() {
            break;
        }
        if stack.ended().is_some() {
            break;
        }
        if !headless && Instant::now() >= next_view {
            next_view += VIEW_PERIOD;
            // On a terminal the view refreshes in place; into a file it appends one block a second.
            let clear = if stdout.is_terminal() { "\x1b[H\x1b[2J" } else { "" };
            let _ = writeln!(stdout, "{clear}{}", view::render(&stack));
            let _ = stdout.flush();
        }
        std::thread::sleep(POLL);
    }
    stack.poll()?;
    stack.stop();
    let summary = Summary::of(&stack);
    summary.write(&run_dir)?;
    let ended = stack.ended().map(str::to_string);
    if let Some(why) = &ended {
        eprintln!("hannibal: {why}; the set was stopped (logs in {})", run_dir.display());
    }
    Ok(Finished {
        summary,
        run_dir,
        ended,
    })
}

fn run(args: RunArgs) -> Result<ExitCode> {
    let stop = stop_flag()?;
    let Finished {
        summary,
        run_dir,
        ended,
    } = run_stack(options(&args)?, args.headless, &stop)?;
    println!(
        "stopped after {:.1} simulated s ({:.1} wall s): walked {:.2} m, {} step cycles, {} pauses, {}; summary in {}",
        summary.sim_seconds,
        summary.wall_seconds,
        summary.distance_m,
        summary.step_cycles,
        summary.pauses,
        if summary.fell { "FELL" } else { "did not fall" },
        run_dir.join("summary.json").display()
    );
    Ok(if ended.is_some() {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn ps(ns: &Namespace) -> Result<ExitCode> {
    use std::fmt::Write as _;
    let nodes = list_nodes(ns);
    let mut table = String::new();
    if nodes.is_empty() {
        writeln!(table, "no processes in namespace `{ns}`")?;
    } else {
        writeln!(table, "{:<10} {:>8}  STATE", "PROCESS", "PID")?;
        for n in nodes {
            let state = if n.alive { procfs::state(n.pid) } else { "dead" };
            writeln!(table, "{:<10} {:>8}  {state}", n.process, n.pid)?;
        }
    }
    // A reader that stops early (`hannibal ps | head -1`) is not an error.
    match std::io::Write::write_all(&mut std::io::stdout().lock(), table.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(ExitCode::SUCCESS),
    }
}
