//! A stop signal followed by another signal iceoryx2 catches is still a stop (its own test
//! binary: the stop it raises is the whole process's).

use ipc_types::Namespace;
use ipc_types::bus::{Bus, Signals, remove_namespace_leftovers};

/// Guards the stop lost when the launcher's SIGCONT (sent after each SIGTERM, for a stopped
/// process) was caught before the process looked: iceoryx2 keeps only the last signal it caught.
#[test]
fn a_sigterm_followed_by_a_sigcont_is_still_a_stop_request() {
    let ns = Namespace::new(&format!("unit-stop-{}", std::process::id())).unwrap();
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
    }
    remove_namespace_leftovers(&ns);
}
