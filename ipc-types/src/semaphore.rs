//! The semaphore wake-up: iceoryx2 events whose trigger is a POSIX semaphore in shared memory
//! instead of a Unix datagram socket ([`crate::Transport::Iceoryx2Sem`]).
//!
//! [`SemIpc`] is iceoryx2's inter-process service flavour with one change, its `Event`: notifying
//! is a `sem_post` and waking a futex, no system call into the socket layer. Only the stack's
//! wake-up events use it; every topic stays on the default flavour.
//!
//! Timeouts. iceoryx2 0.10's semaphore `timed_wait` polls and yields in a loop (its semaphore
//! uses the monotonic clock, which `sem_timedwait` does not take), so an idle process would spin.
//! [`SemaphoreListener::wait`] blocks in `sem_wait` instead and bounds the wait with a timer of
//! its own thread ([`WaitTimer`]: `timer_create` with `SIGEV_THREAD_ID`), whose signal
//! ([`TIMER_SIGNAL`], a no-op handler without `SA_RESTART`) makes `sem_wait` return. A timer that
//! fires in the moment between arming and entering `sem_wait` would be lost, so after its first
//! expiry it repeats every [`TIMER_REPEAT`] until the wait disarms it.
//!
//! Stop signals. iceoryx2 installs its SIGINT/SIGTERM handler without `SA_RESTART`, so a stop
//! signal ends a semaphore wait at once, as it ends a `ppoll` (a handler with `SA_RESTART` would
//! let the kernel restart the futex wait, and the stop would wait for the timer).

use std::fmt::Debug;
use std::sync::Once;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::{
    arc_sync_policy, bag, dynamic_storage, event, hash, monitoring, reactor, resizable_shared_memory, serialize,
    shared_memory, static_storage, zero_copy_connection,
};

use crate::bus::{MIN_BLOCKING_WAIT, Woken};

/// iceoryx2's inter-process, single-threaded service flavour with a shared-memory semaphore as
/// the event trigger.
#[derive(Debug, Clone)]
pub struct SemIpc {}

impl iceoryx2::service::Service for SemIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    /// The one difference to `ipc::Service`.
    type Event = event::SemaphoreShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = arc_sync_policy::single_threaded::SingleThreaded<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<SemIpc> for SemIpc {}

/// The signal a [`WaitTimer`] sends to its thread.
pub const TIMER_SIGNAL: libc::c_int = libc::SIGALRM;

/// How often an expired [`WaitTimer`] fires again until it is disarmed.
pub const TIMER_REPEAT: Duration = Duration::from_millis(1);

extern "C" fn on_timer_signal(_: libc::c_int) {}

/// Installs the no-op handler of [`TIMER_SIGNAL`] (once per process), without `SA_RESTART`.
fn install_timer_handler() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: a zeroed sigaction with a valid handler and an empty mask is well-formed; the
        // handler does nothing, so it is async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_timer_signal as *const () as usize;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = 0;
            if libc::sigaction(TIMER_SIGNAL, &action, std::ptr::null_mut()) != 0 {
                tracing::warn!(
                    "cannot install the semaphore wait timer's signal handler: {}",
                    std::io::Error::last_os_error()
                );
            }
        }
    });
}

/// What went wrong setting up a semaphore wait.
#[derive(Debug, thiserror::Error)]
#[error("cannot create the semaphore wait timer: {0}")]
pub struct TimerError(std::io::Error);

/// A POSIX timer that signals the thread that created it: the deadline of a semaphore wait.
pub struct WaitTimer {
    timer: libc::timer_t,
}

impl WaitTimer {
    /// A disarmed timer on CLOCK_MONOTONIC that signals the calling thread.
    pub fn new() -> Result<Self, TimerError> {
        install_timer_handler();
        // SAFETY: a zeroed sigevent is valid; we fill in the fields of SIGEV_THREAD_ID, and the
        // thread id is the caller's own.
        unsafe {
            let mut event: libc::sigevent = std::mem::zeroed();
            event.sigev_notify = libc::SIGEV_THREAD_ID;
            event.sigev_signo = TIMER_SIGNAL;
            event.sigev_notify_thread_id = libc::gettid();
            let mut timer: libc::timer_t = std::ptr::null_mut();
            if libc::timer_create(libc::CLOCK_MONOTONIC, &mut event, &mut timer) != 0 {
                return Err(TimerError(std::io::Error::last_os_error()));
            }
            Ok(WaitTimer { timer })
        }
    }

    fn set(&self, first: Duration, repeat: Duration) {
        let spec = |d: Duration| libc::timespec {
            tv_sec: d.as_secs() as libc::time_t,
            tv_nsec: d.subsec_nanos() as libc::c_long,
        };
        let value = libc::itimerspec {
            it_interval: spec(repeat),
            it_value: spec(first),
        };
        // SAFETY: the timer is ours and alive; a valid itimerspec.
        unsafe { libc::timer_settime(self.timer, 0, &value, std::ptr::null_mut()) };
    }

    /// Fires after `after` (at least a nanosecond), then every [`TIMER_REPEAT`] until disarmed.
    pub fn arm(&self, after: Duration) {
        self.set(after.max(Duration::from_nanos(1)), TIMER_REPEAT);
    }

    pub fn disarm(&self) {
        self.set(Duration::ZERO, Duration::ZERO);
    }
}

impl Drop for WaitTimer {
    fn drop(&mut self) {
        // SAFETY: the timer is ours and deleted once.
        unsafe { libc::timer_delete(self.timer) };
    }
}

/// A listener of a semaphore event with the timer that bounds its waits. It must be waited on by
/// the thread that created it (the timer signals that thread).
pub struct SemaphoreListener {
    listener: Listener<SemIpc>,
    timer: WaitTimer,
}

impl SemaphoreListener {
    pub fn new(listener: Listener<SemIpc>) -> Result<Self, TimerError> {
        Ok(SemaphoreListener {
            listener,
            timer: WaitTimer::new()?,
        })
    }

    /// Takes in pending notifications without blocking: `None` if there were none.
    pub fn poll(&self) -> Option<Woken> {
        match self.listener.try_wait(|_| {}) {
            Ok(0) => None,
            Ok(_) => Some(Woken::Notified),
            Err(_) => Some(Woken::Interrupted),
        }
    }

    /// Blocks until notified, `timeout`, or a stop signal; drains every pending notification.
    pub fn wait(&self, timeout: Duration) -> Woken {
        if let Some(w) = self.poll() {
            return w;
        }
        if timeout < MIN_BLOCKING_WAIT {
            std::thread::sleep(timeout);
            return self.poll().unwrap_or(Woken::TimedOut);
        }
        let deadline = Instant::now() + timeout;
        self.timer.arm(timeout);
        let woken = loop {
            // The wait takes in (drains) what woke it.
            let mut events = 0usize;
            let waited = self.listener.blocking_wait(|_| events += 1);
            if events > 0 {
                break Woken::Notified;
            }
            match (waited, self.poll()) {
                (_, Some(w)) => break w,
                // Woken without an event (a notification already taken in): wait on.
                (Ok(_), None) if Instant::now() < deadline => {}
                (Ok(_), None) => break Woken::TimedOut,
                // A signal: the timer's (past the deadline), or another one.
                (Err(_), None) if Instant::now() >= deadline => break Woken::TimedOut,
                (Err(_), None) => break Woken::Interrupted,
            }
        };
        self.timer.disarm();
        woken
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CPU time this process has used.
    fn cpu_time() -> Duration {
        // SAFETY: a valid pointer to a rusage we own.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
        let t = |tv: libc::timeval| Duration::new(tv.tv_sec as u64, tv.tv_usec as u32 * 1000);
        t(usage.ru_utime) + t(usage.ru_stime)
    }

    /// Guards against the semaphore wait of iceoryx2 0.10 that spins until its timeout.
    #[test]
    fn a_semaphore_wait_times_out_on_time_without_spinning() {
        let ns = crate::Namespace::new(&format!("unit-sem-{}", std::process::id())).unwrap();
        {
            let bus = crate::bus::Bus::open_with(
                &ns,
                "sem-test",
                crate::bus::Signals::Ignore,
                crate::Transport::Iceoryx2Sem,
                None,
            )
            .unwrap();
            let waker = bus.waker(crate::bus::Wake::MainProc).unwrap();
            let cpu = cpu_time();
            let start = Instant::now();
            assert_eq!(waker.wait(Duration::from_millis(60)), Woken::TimedOut);
            let took = start.elapsed();
            let used = cpu_time() - cpu;
            assert!(took >= Duration::from_millis(60), "returned early, after {took:?}");
            assert!(
                used < Duration::from_millis(20),
                "the 60 ms wait used {used:?} of CPU: it spins"
            );
            // Woken from another thread's node while blocked.
            let sender_ns = ns.clone();
            let sender = std::thread::spawn(move || {
                let bus = crate::bus::Bus::open_with(
                    &sender_ns,
                    "sem-sender",
                    crate::bus::Signals::Ignore,
                    crate::Transport::Iceoryx2Sem,
                    None,
                )
                .unwrap();
                let status = bus.outbox::<crate::msg::LegStatus>(crate::Topic::LegStatus).unwrap();
                std::thread::sleep(Duration::from_millis(30));
                status.send(crate::msg::LegStatus::default()).unwrap();
            });
            let start = Instant::now();
            assert_eq!(waker.wait(Duration::from_secs(20)), Woken::Notified);
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "woken only after {:?}",
                start.elapsed()
            );
            sender.join().unwrap();
            assert_eq!(
                waker.wait(Duration::from_millis(2)),
                Woken::TimedOut,
                "the notification was drained"
            );
        }
        assert!(crate::bus::remove_namespace_leftovers(&ns));
    }
}
