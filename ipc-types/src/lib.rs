//! The one message crate of the Hannibal stack (DESIGN §8): every payload, every service name,
//! every QoS limit, and the thin iceoryx2 [`bus`] that opens them.
//!
//! Payloads are `#[repr(C)]`, fixed-size and made of plain arrays, so they travel zero-copy
//! through shared memory. Service names carry the stack's namespace and a layout version. The same
//! payloads can also travel as datagrams over loopback sockets ([`transport`], [`wire`]), behind
//! the same bus interface, for comparison with a socket-based stack.

pub mod bus;
pub mod latency;
pub mod msg;
pub mod names;
pub mod process;
pub mod semaphore;
pub mod service;
pub mod transport;
pub mod wire;

pub use names::{
    CHANNELS_PER_LEG, Channel, FaultMode, Finding, JOINTS_PER_LEG, Joint, LEG_COUNT, Leg, LesionEvent, StepPhase,
    WalkState,
};
pub use service::{Namespace, Topic};
pub use transport::Transport;

/// A name that does not exist (a leg, a channel, a namespace, ...).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("unknown {what} `{given}` (expected one of: {expected})")]
    Unknown {
        what: &'static str,
        given: String,
        expected: String,
    },
    #[error("bad namespace `{0}`: use 1 to 32 characters of A-Z a-z 0-9 _ -")]
    BadNamespace(String),
}

/// CLOCK_MONOTONIC now, in nanoseconds: the clock all processes on one host share, carried in
/// every [`msg::Stamp`] for latency measurements.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid clock id and a valid pointer to a timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The [`std::time::Instant`] of a CLOCK_MONOTONIC time in nanoseconds (as [`monotonic_ns`]
/// gives); a time already past is now.
pub fn instant_at_monotonic_ns(ns: u64) -> std::time::Instant {
    std::time::Instant::now() + std::time::Duration::from_nanos(ns.saturating_sub(monotonic_ns()))
}
