//! `hannibal kill|stop|cont PROCESS [--ns NAME]` (DESIGN §9.1): SIGKILL, SIGSTOP or SIGCONT to one
//! process of a running stack, found by its iceoryx2 node. `kill` of a leg-proc is the paper's
//! local-processor failure; `stop` hangs it and `cont` lets it run on. The launcher sees each and
//! records it in `summary.json` (`process-died`, `process-stopped`, `process-continued`).

use std::process::ExitCode;

use anyhow::{Result, bail};
use ipc_types::Namespace;
use ipc_types::bus::list_nodes;
use ipc_types::process::parse_namespace;
use ipc_types::service::DEFAULT_NAMESPACE;
use robot_model::schedule::{ProcessAction, process_names};

use crate::BadInput;

/// The signal of an action, and its name.
pub fn signal_of(action: ProcessAction) -> (libc::c_int, &'static str) {
    match action {
        ProcessAction::Kill => (libc::SIGKILL, "SIGKILL"),
        ProcessAction::Stop => (libc::SIGSTOP, "SIGSTOP"),
        ProcessAction::Cont => (libc::SIGCONT, "SIGCONT"),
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
    let ns = &args.namespace;
    let Some(node) = list_nodes(ns)
        .into_iter()
        .find(|n| n.process == args.process && n.alive)
    else {
        bail!("no {} runs in namespace `{ns}`", args.process);
    };
    let (signal, name) = signal_of(action);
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
