//! `hannibal kill|stop|cont|restart PROCESS [--ns NAME]` (DESIGN §9.1): SIGKILL, SIGSTOP or
//! SIGCONT to one process of a running stack, found by its iceoryx2 node, or a restart, which the
//! launcher carries out (it owns the processes) on a request over `launcher/request`. `kill` of a
//! leg-proc is the paper's local-processor failure; `stop` hangs it and `cont` lets it run on;
//! `restart` is the repair. The launcher records each in `summary.json` (`process-died`,
//! `process-stopped`, `process-continued`, `process-restarted`).

use std::process::ExitCode;

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use ipc_types::bus::{Bus, Signals, Wake, list_nodes};
use ipc_types::msg::{ProcessRequest, Stamp};
use ipc_types::process::parse_namespace;
use ipc_types::service::DEFAULT_NAMESPACE;
use ipc_types::{Namespace, Topic, monotonic_ns};
use robot_model::schedule::{ProcessAction, process_names};

use crate::BadInput;

/// The signal of an action, and its name (`None` for a restart, which is the launcher's).
pub fn signal_of(action: ProcessAction) -> Option<(libc::c_int, &'static str)> {
    match action {
        ProcessAction::Kill => Some((libc::SIGKILL, "SIGKILL")),
        ProcessAction::Stop => Some((libc::SIGSTOP, "SIGSTOP")),
        ProcessAction::Cont => Some((libc::SIGCONT, "SIGCONT")),
        ProcessAction::Restart => None,
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct SignalArgs {
    /// The process: leg-L1 ... leg-R3, main or body.
    process: String,
    /// The stack's namespace.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    namespace: Namespace,
}

/// Sends `action`'s signal to the process.
pub fn send(action: ProcessAction, args: SignalArgs) -> Result<ExitCode> {
    let names = process_names();
    if !names.contains(&args.process) {
        bail!(BadInput(format!(
            "unknown process `{}` (expected one of: {})",
            args.process,
            names.join(" ")
        )));
    }
    if action == ProcessAction::Restart
        && let Err(e) = robot_model::schedule::restartable(&args.process)
    {
        bail!(BadInput(e));
    }
    let ns = &args.namespace;
    let Some((signal, name)) = signal_of(action) else {
        return restart(ns, &args.process);
    };
    let Some(node) = list_nodes(ns)
        .into_iter()
        .find(|n| n.process == args.process && n.alive)
    else {
        bail!("no {} runs in namespace `{ns}`", args.process);
    };
    // SAFETY: kill(2) with a pid read from the process's own iceoryx2 node, which is alive.
    if unsafe { libc::kill(node.pid, signal) } != 0 {
        bail!(
            "cannot send {name} to {} (pid {}): {}",
            args.process,
            node.pid,
            std::io::Error::last_os_error()
        );
    }
    println!("{name} sent to {} (pid {})", args.process, node.pid);
    Ok(ExitCode::SUCCESS)
}

/// How long `hannibal restart` waits for the restarted process to come up.
const RESTART_TIMEOUT: Duration = Duration::from_secs(20);

/// `hannibal restart PROCESS`: asks the launcher (which owns the processes) to restart it, and
/// waits until its new node is up.
fn restart(ns: &Namespace, process: &str) -> Result<ExitCode> {
    let nodes = list_nodes(ns);
    if !nodes.iter().any(|n| n.process == "launcher" && n.alive) {
        bail!("no launcher runs in namespace `{ns}` (`hannibal run --ns {ns}` starts one)");
    }
    let old_pid = nodes.iter().find(|n| n.process == process && n.alive).map(|n| n.pid);
    let index = Wake::all()
        .position(|w| w.process_name() == process)
        .expect("the name was checked");
    let bus = Bus::open(ns, "restart-command", Signals::Ignore)?;
    let requests = bus.outbox::<ProcessRequest>(Topic::ProcessRequest)?;
    requests.send(ProcessRequest {
        stamp: Stamp {
            mono_ns: monotonic_ns(),
            ..Default::default()
        },
        process: index as u8,
        ..Default::default()
    })?;
    let deadline = Instant::now() + RESTART_TIMEOUT;
    loop {
        if let Some(new) = list_nodes(ns)
            .into_iter()
            .find(|n| n.process == process && n.alive && Some(n.pid) != old_pid)
        {
            match old_pid {
                Some(old) => println!("{process} restarted (pid {old} → {})", new.pid),
                None => println!("{process} started again (pid {})", new.pid),
            }
            return Ok(ExitCode::SUCCESS);
        }
        if Instant::now() >= deadline {
            bail!("{process} did not come up again within {} s", RESTART_TIMEOUT.as_secs());
        }
        // A launcher that subscribes only now gets the request from the history.
        requests.connect_late_receivers()?;
        std::thread::sleep(Duration::from_millis(10));
    }
}
