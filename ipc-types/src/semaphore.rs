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
//! expiry it repeats every [`TIMER_REPEAT`] until it is set again. Setting a timer is a system
//! call (two a wait, arming and disarming, were a tenth of a leg-proc's CPU in lockstep), so a
//! wait that ends early leaves its timer armed, and the next wait keeps it if it fires before that
//! wait's deadline but not within [`TIMER_KEPT_AHEAD`]: a leg-proc waiting for its frame with a
//! long timeout sets its timer about once in that time, and the kept timer fires early only if the
//! process waits that long; it is then set to the deadline again and the wait goes on.
//!
//! Stop signals. iceoryx2 installs its SIGINT/SIGTERM handler without `SA_RESTART`, so a stop
//! signal ends a semaphore wait at once, as it ends a `ppoll` (a handler with `SA_RESTART` would
//! let the kernel restart the futex wait, and the stop would wait for the timer).

use std::cell::Cell;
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

/// How often an expired [`WaitTimer`] fires again until it is set again.
pub const TIMER_REPEAT: Duration = Duration::from_millis(1);

/// A wait keeps the timer an earlier wait left armed (instead of setting it to its own deadline)
/// only if it fires no earlier than this from now, so a kept timer rarely cuts a wait short.
pub const TIMER_KEPT_AHEAD: Duration = Duration::from_millis(20);

extern "C" fn on_timer_signal(_: libc::c_int) {}

/// Installs `handler` for `signal`, without `SA_RESTART` (a blocking wait the signal comes in
/// ends with EINTR); `what` names the handler in the warning should the system refuse. The handler
/// must be async-signal-safe.
pub(crate) fn install_signal_handler(signal: libc::c_int, handler: extern "C" fn(libc::c_int), what: &str) {
    // SAFETY: a zeroed sigaction with a valid handler and an empty mask is well-formed; the
    // caller's handler is async-signal-safe.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = handler as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        action.sa_flags = 0;
        if libc::sigaction(signal, &action, std::ptr::null_mut()) != 0 {
            tracing::warn!(signal, "cannot install {what}: {}", std::io::Error::last_os_error());
        }
    }
}

/// Installs the no-op handler of [`TIMER_SIGNAL`] (once per process), without `SA_RESTART`.
fn install_timer_handler() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        install_signal_handler(
            TIMER_SIGNAL,
            on_timer_signal,
            "the semaphore wait timer's signal handler",
        )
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
    /// An unarmed timer on CLOCK_MONOTONIC that signals the calling thread.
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

    /// Fires after `after` (at least a nanosecond), then every [`TIMER_REPEAT`] until set again.
    pub fn arm(&self, after: Duration) {
        let spec = |d: Duration| libc::timespec {
            tv_sec: d.as_secs() as libc::time_t,
            tv_nsec: d.subsec_nanos() as libc::c_long,
        };
        let value = libc::itimerspec {
            it_interval: spec(TIMER_REPEAT),
            it_value: spec(after.max(Duration::from_nanos(1))),
        };
        // SAFETY: the timer is ours and alive; a valid itimerspec.
        unsafe { libc::timer_settime(self.timer, 0, &value, std::ptr::null_mut()) };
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
    /// When the timer fires (first), if it is armed; it stays armed after a wait.
    timer_fires_at: Cell<Option<Instant>>,
}

impl SemaphoreListener {
    pub fn new(listener: Listener<SemIpc>) -> Result<Self, TimerError> {
        Ok(SemaphoreListener {
            listener,
            timer: WaitTimer::new()?,
            timer_fires_at: Cell::new(None),
        })
    }

    /// Bounds a wait that ends at `deadline`: keeps the armed timer if it fires before the
    /// deadline and at least [`TIMER_KEPT_AHEAD`] from `now`, else sets it to the deadline.
    fn bound_wait(&self, now: Instant, deadline: Instant) {
        let kept = self
            .timer_fires_at
            .get()
            .is_some_and(|at| at <= deadline && at >= now + TIMER_KEPT_AHEAD);
        if !kept {
            self.timer.arm(deadline.saturating_duration_since(now));
            self.timer_fires_at.set(Some(deadline));
        }
    }

    /// True if the timer has fired (so a signal before the deadline may be its own).
    fn timer_fired(&self, now: Instant) -> bool {
        self.timer_fires_at.get().is_some_and(|at| at <= now)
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
        let now = Instant::now();
        let deadline = now + timeout;
        self.bound_wait(now, deadline);
        loop {
            // The wait takes in (drains) what woke it.
            let mut events = 0usize;
            let waited = self.listener.blocking_wait(|_| events += 1);
            if events > 0 {
                return Woken::Notified;
            }
            let now = Instant::now();
            match (waited, self.poll()) {
                (_, Some(w)) => return w,
                // Woken without an event (a notification already taken in): wait on.
                (Ok(_), None) if now < deadline => {}
                (Ok(_), None) => return Woken::TimedOut,
                // A signal: the timer's past the deadline, a kept timer's before it (wait on to
                // the deadline), or another one.
                (Err(_), None) if now >= deadline => return Woken::TimedOut,
                (Err(_), None) if self.timer_fired(now) => self.bound_wait(now, deadline),
                (Err(_), None) => return Woken::Interrupted,
            }
        }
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

    /// A bus of node `name` in `ns` over the semaphore wake-up.
    fn semaphore_bus(ns: &crate::Namespace, name: &str) -> crate::bus::Bus {
        crate::bus::Bus::open_with(
            ns,
            name,
            crate::bus::Signals::Ignore,
            crate::Transport::Iceoryx2Sem,
            None,
        )
        .unwrap()
    }

    /// Asserts that `waker`, waiting up to 20 s, is woken by a leg status that node `sender` of
    /// another thread sends `after` from now.
    fn woken_by_status_from_another_node(
        ns: &crate::Namespace,
        sender: &'static str,
        waker: &crate::bus::Waker,
        after: Duration,
    ) {
        let sender_ns = ns.clone();
        let sender = std::thread::spawn(move || {
            let bus = semaphore_bus(&sender_ns, sender);
            let status = bus.outbox::<crate::msg::LegStatus>(crate::Topic::LegStatus).unwrap();
            std::thread::sleep(after);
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
    }

    /// Guards against the semaphore wait of iceoryx2 0.10 that spins until its timeout.
    #[test]
    fn a_semaphore_wait_times_out_on_time_without_spinning() {
        let ns = crate::Namespace::new(&format!("unit-sem-{}", std::process::id())).unwrap();
        {
            let bus = semaphore_bus(&ns, "sem-test");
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
            woken_by_status_from_another_node(&ns, "sem-sender", &waker, Duration::from_millis(30));
            assert_eq!(
                waker.wait(Duration::from_millis(2)),
                Woken::TimedOut,
                "the notification was drained"
            );
        }
        assert!(crate::bus::remove_namespace_leftovers(&ns));
    }

    /// Guards the lockstep wait that looks for its input first: a notification that comes while
    /// it looks is taken, and once its look is over it blocks instead of spinning to the timeout.
    #[test]
    fn a_wait_that_looks_first_is_woken_while_looking_and_then_blocks_without_spinning() {
        let ns = crate::Namespace::new(&format!("unit-sem-look-{}", std::process::id())).unwrap();
        {
            let bus = semaphore_bus(&ns, "sem-look-test");
            let ms = Duration::from_millis;
            let waker = bus.waker(crate::bus::Wake::MainProc).unwrap().looking_first(ms(2));
            let cpu = cpu_time();
            let start = Instant::now();
            assert_eq!(waker.wait(ms(80)), Woken::TimedOut);
            let (took, used) = (start.elapsed(), cpu_time() - cpu);
            assert!(took >= ms(80), "returned early, after {took:?}");
            assert!(
                used < ms(30),
                "the 80 ms wait used {used:?} of CPU: it looked to the end"
            );
            // Looking for up to 10 s, woken by another thread's node 20 ms in.
            let waker = waker.looking_first(Duration::from_secs(10));
            woken_by_status_from_another_node(&ns, "sem-look-sender", &waker, Duration::from_millis(20));
        }
        assert!(crate::bus::remove_namespace_leftovers(&ns));
    }

    /// Guards the timer a wait woken early leaves armed: a later wait ends at its own deadline,
    /// neither at the kept timer's (earlier) one nor interrupted by it.
    #[test]
    fn a_wait_after_one_woken_early_ends_at_its_own_deadline() {
        let ns = crate::Namespace::new(&format!("unit-sem-kept-{}", std::process::id())).unwrap();
        {
            let bus = semaphore_bus(&ns, "sem-kept-test");
            let waker = bus.waker(crate::bus::Wake::MainProc).unwrap();
            let sender_bus = semaphore_bus(&ns, "sem-kept-sender");
            let status = sender_bus
                .outbox::<crate::msg::LegStatus>(crate::Topic::LegStatus)
                .unwrap();
            let timed_out_after = |timeout: Duration| {
                let start = Instant::now();
                assert_eq!(waker.wait(timeout), Woken::TimedOut, "a wait of {timeout:?}");
                start.elapsed()
            };
            // Woken at once: its 300 ms timer stays armed.
            status.send(crate::msg::LegStatus::default()).unwrap();
            assert_eq!(waker.wait(Duration::from_millis(300)), Woken::Notified);
            // A shorter wait is not left to the longer timer.
            let took = timed_out_after(Duration::from_millis(40));
            assert!(took < Duration::from_millis(250), "a 40 ms wait took {took:?}");
            assert!(took >= Duration::from_millis(40), "a 40 ms wait took {took:?}");
            // Woken at once again, then a longer wait: the kept timer fires within it, and it
            // waits on to its own deadline.
            status.send(crate::msg::LegStatus::default()).unwrap();
            assert_eq!(waker.wait(Duration::from_millis(100)), Woken::Notified);
            let took = timed_out_after(Duration::from_millis(250));
            assert!(took >= Duration::from_millis(250), "a 250 ms wait took {took:?}");
            // After a timeout, the next wait is bounded afresh.
            let took = timed_out_after(Duration::from_millis(30));
            assert!(took >= Duration::from_millis(30), "a 30 ms wait took {took:?}");
        }
        assert!(crate::bus::remove_namespace_leftovers(&ns));
    }
}
