//! What every stack process does the same way at start-up: the common command-line options and
//! the `tracing` set-up (one line per event on stderr, which the launcher writes to the process's
//! log file in the run folder).

use std::path::PathBuf;

use crate::bus::{Bus, BusError, Signals, Wake};
use crate::service::{DEFAULT_NAMESPACE, Namespace};
use crate::transport::Transport;

/// Options every stack process takes.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// The stack's namespace: processes of different namespaces never see each other.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    pub namespace: Namespace,
    /// A TOML file overriding the stack's default configuration.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Lockstep: run as fast as the slowest process allows instead of paced to real time.
    #[arg(long)]
    pub lockstep: bool,
    /// What carries the control topics: iceoryx2 shared memory, or datagrams on loopback (udp,
    /// unix) for comparison. Every process of a stack must use the same.
    #[arg(long, value_enum, default_value_t = Transport::default())]
    pub transport: Transport,
}

impl CommonArgs {
    /// Opens the bus of the stack process that receives as `me`, over the chosen transport,
    /// with iceoryx2's SIGINT/SIGTERM handling.
    pub fn open_bus(&self, me: Wake) -> Result<Bus, BusError> {
        Bus::open_with(
            &self.namespace,
            &me.process_name(),
            Signals::Handle,
            self.transport,
            Some(me),
        )
    }
}

/// Parses a namespace for clap.
pub fn parse_namespace(s: &str) -> Result<Namespace, String> {
    Namespace::new(s).map_err(|e| e.to_string())
}

/// Sets up `tracing` to stderr, filtered by `RUST_LOG` (default `info`), and iceoryx2's own
/// log level to warnings.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
}

/// Logs once when body-sim's frames stop coming for a while (wall clock: the simulation's clock
/// stops with them), and once when they come again; a process that waits for frames stays
/// blocked on its event meanwhile, and a stop signal still ends it.
#[derive(Debug)]
pub struct FrameSilence {
    last: std::time::Instant,
    after: std::time::Duration,
    silent: bool,
}

impl FrameSilence {
    pub fn new(after: std::time::Duration) -> Self {
        FrameSilence {
            last: std::time::Instant::now(),
            after,
            silent: false,
        }
    }

    /// A frame came.
    pub fn frame(&mut self) {
        self.last = std::time::Instant::now();
        if std::mem::take(&mut self.silent) {
            tracing::info!("body frames again");
        }
    }

    /// No frame this time round.
    pub fn none(&mut self) {
        if !self.silent && self.last.elapsed() > self.after {
            self.silent = true;
            tracing::warn!(
                after_s = self.after.as_secs_f64(),
                "no body frame: body-sim is silent (stopped, hung or gone); waiting"
            );
        }
    }
}

/// Logs rejected messages without flooding the log: the first few, then every hundredth.
#[derive(Debug, Default)]
pub struct RejectLog {
    count: u64,
}

impl RejectLog {
    pub fn reject(&mut self, what: &dyn std::fmt::Display) {
        self.count += 1;
        if self.count <= 5 || self.count.is_multiple_of(100) {
            tracing::warn!(rejected = self.count, "rejected message: {what}");
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }
}

/// The exit status of a stack process's run: 0, or 1 with the error (its whole chain) logged. A
/// run that fails once SIGINT or SIGTERM has come in was stopped as asked, and exits 0 with the
/// error logged as a warning: a stop during start-up interrupts the wait for a service being
/// opened (iceoryx2's `Interrupt`; a leg-proc restarted just before the whole set is stopped).
pub fn exit_status<E: std::fmt::Display>(result: Result<(), E>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if crate::bus::stop_signalled() => {
            tracing::warn!("stopped as asked, in the middle of: {e:#}");
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Reports bad input (a config or world file that cannot be used) and gives exit status 2.
pub fn bad_input(process: &str, error: &dyn std::fmt::Display) -> std::process::ExitCode {
    tracing::error!("{error}");
    eprintln!("{process}: {error}");
    std::process::ExitCode::from(2)
}
