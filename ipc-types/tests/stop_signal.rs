//! A stop signal followed by another signal iceoryx2 catches is still a stop, and a run it cut
//! short exits 0 (its own test binary: the stop it raises is the whole process's).

use ipc_types::Namespace;
use ipc_types::bus::{Bus, Signals, remove_namespace_leftovers};
use ipc_types::process::exit_status;
use std::process::ExitCode;

/// Guards the stop lost when the launcher's SIGCONT (sent after each SIGTERM, for a stopped
/// process) was caught before the process looked: iceoryx2 keeps only the last signal it caught.
#[test]
fn a_sigterm_followed_by_a_sigcont_is_a_stop_and_a_run_it_interrupts_exits_0() {
    let ns = Namespace::new(&format!("unit-stop-{}", std::process::id())).unwrap();
    assert_eq!(exit_status(Err("a failure")), ExitCode::FAILURE);
    {
        let bus = Bus::open(&ns, "stop-test", Signals::Handle).unwrap();
        assert!(!bus.stop_requested());
        // SAFETY: raising a signal with a handler installed is well-defined.
        unsafe {
            libc::raise(libc::SIGTERM);
            libc::raise(libc::SIGCONT);
        }
        assert!(bus.stop_requested(), "the SIGTERM before the SIGCONT is a stop");
        assert!(bus.stop_requested(), "and stays one");
        // Guards a leg-proc restarted just before the set was stopped, whose service open the
        // SIGTERM interrupted: it was stopped as asked, not failed.
        assert_eq!(
            exit_status(Err("cannot open service: EventOpenError(Interrupt)")),
            ExitCode::SUCCESS
        );
    }
    remove_namespace_leftovers(&ns);
}
