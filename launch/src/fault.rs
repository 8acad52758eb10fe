//! `hannibal fault LEG TARGET MODE [VALUE]` and `hannibal clear LEG TARGET` (DESIGN §9.1): send a
//! fault command to the body-sim of a running stack and wait until body-sim reports that it
//! carried it out, so that the command's exit status says whether the fault is in.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use ipc_types::bus::{Bus, Signals, list_nodes};
use ipc_types::msg::{AppliedFault, FaultAction, FaultCommand, FaultRequest, FaultTarget, Stamp};
use ipc_types::process::parse_namespace;
use ipc_types::service::DEFAULT_NAMESPACE;
use ipc_types::{FaultMode, Leg, Namespace, Topic, monotonic_ns};

use crate::BadInput;

/// How long a fault command waits for body-sim to report it carried out.
const CONFIRM_TIMEOUT: Duration = Duration::from_secs(5);
/// How often it looks for the report.
const CONFIRM_POLL: Duration = Duration::from_millis(2);

#[derive(Debug, Clone, clap::Args)]
pub struct FaultArgs {
    /// The leg: L1 L2 L3 R1 R2 R3.
    leg: Leg,
    /// A channel (hip-pos ... ankle) or a joint (hip shoulder knee).
    target: FaultTarget,
    /// disconnect, stuck, offset N, drift R, noise P (motor-off and shaft-shear on a joint).
    mode: FaultMode,
    /// Counts for `offset`, counts/s for `drift`, a probability for `noise`.
    #[arg(allow_negative_numbers = true)]
    value: Option<f32>,
    /// The stack's namespace.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    namespace: Namespace,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ClearArgs {
    /// The leg: L1 L2 L3 R1 R2 R3.
    leg: Leg,
    /// A channel (hip-pos ... ankle) or a joint (hip shoulder knee).
    target: FaultTarget,
    /// The stack's namespace.
    #[arg(long = "ns", default_value = DEFAULT_NAMESPACE, value_parser = parse_namespace)]
    namespace: Namespace,
}

/// `hannibal fault`.
pub fn inject(args: FaultArgs) -> Result<ExitCode> {
    let action = FaultAction::Inject {
        mode: args.mode,
        value: args.value,
    };
    send(&args.namespace, args.leg, args.target, action)
}

/// `hannibal clear`.
pub fn clear(args: ClearArgs) -> Result<ExitCode> {
    send(&args.namespace, args.leg, args.target, FaultAction::Clear)
}

fn send(ns: &Namespace, leg: Leg, target: FaultTarget, action: FaultAction) -> Result<ExitCode> {
    let request = FaultRequest::new(leg, target, action).map_err(|e| BadInput(e.to_string()))?;
    if !list_nodes(ns).iter().any(|n| n.process == "body" && n.alive) {
        bail!("no body-sim runs in namespace `{ns}` (start one with `hannibal run --ns {ns}`)");
    }
    let bus = Bus::open(ns, "fault-command", Signals::Ignore)?;
    let reports = bus.inbox::<AppliedFault>(Topic::AppliedFault)?;
    let commands = bus.outbox::<FaultCommand>(Topic::Fault)?;
    // The command's own stamp tells its report from any other command's.
    let stamp = Stamp {
        seq: u64::from(std::process::id()),
        sim_time_ns: 0,
        mono_ns: monotonic_ns(),
    };
    let command = FaultCommand::new(stamp, &request);
    commands.send(command)?;
    let deadline = Instant::now() + CONFIRM_TIMEOUT;
    loop {
        while let Some(report) = reports.receive()? {
            if report.command.stamp != stamp {
                continue;
            }
            let at = report.stamp.sim_seconds();
            if report.applied == 0 {
                bail!("body-sim refused {request} at {at:.3} s (its log, body.log, says why)");
            }
            match (action, report.had_fault) {
                (FaultAction::Clear, 0) => println!("{leg} {target} had no fault (at {at:.3} s simulated)"),
                (FaultAction::Clear, _) => println!("{request}: cleared at {at:.3} s simulated"),
                (FaultAction::Inject { .. }, _) => println!("{request}: injected at {at:.3} s simulated"),
            }
            return Ok(ExitCode::SUCCESS);
        }
        // A body-sim that subscribes only now (it is starting) gets the command from the history.
        commands.connect_late_receivers()?;
        if Instant::now() >= deadline {
            bail!(
                "body-sim in namespace `{ns}` did not confirm {request} within {} s",
                CONFIRM_TIMEOUT.as_secs()
            );
        }
        std::thread::sleep(CONFIRM_POLL);
    }
}
