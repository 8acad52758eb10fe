//! Which leg-procs main-proc hears from (DESIGN §7, paper §7.5): a leg-proc whose status for a
//! frame comes late is not a dead one. Each frame main-proc waits (at most
//! `timing.paced_status_timeout_ms`, or the lockstep timeout) for the status of every leg-proc
//! that answered the frame before; a leg-proc that misses the wait is not waited for again until
//! it has caught up, and its newest status stands in for it. Only a leg-proc whose newest status
//! is older than `timing.paced_silent_after_s` of simulation time counts as silent, the same
//! threshold after which body-sim takes its leg's drive away.

use ipc_types::LEG_COUNT;

/// What main-proc knows of each leg-proc's newest status: its frame's `seq` and simulation time.
pub type Newest = [Option<(u64, f64)>; LEG_COUNT];

#[derive(Debug, Clone)]
pub struct Liveness {
    /// The leg-proc answered the last frame on time: main-proc waits for it.
    on_time: [bool; LEG_COUNT],
    /// The leg-proc is heard from: its newest status is recent enough to stand in.
    alive: [bool; LEG_COUNT],
    silent_after_s: f64,
}

/// What changed for one leg on a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// Its newest status is too old: the leg-proc is silent.
    Silent,
    /// A silent leg-proc is heard from again.
    Back,
}

impl Liveness {
    /// The leg-procs `started` are waited for from the first frame.
    pub fn new(started: [bool; LEG_COUNT], silent_after_s: f64) -> Self {
        Liveness {
            on_time: started,
            alive: started,
            silent_after_s,
        }
    }

    /// True once every leg-proc that is waited for has answered frame `seq`.
    pub fn ready(&self, newest: &Newest, seq: u64) -> bool {
        (0..LEG_COUNT).all(|i| !self.on_time[i] || newest[i].is_some_and(|(s, _)| s >= seq))
    }

    /// Frame `seq` at `sim_s` goes ahead (every awaited answer is in, or the wait timed out);
    /// returns what changed.
    pub fn frame(&mut self, newest: &Newest, seq: u64, sim_s: f64) -> [Option<Change>; LEG_COUNT] {
        std::array::from_fn(|i| {
            self.on_time[i] = newest[i].is_some_and(|(s, _)| s >= seq);
            let alive = newest[i].is_some_and(|(_, t)| sim_s - t <= self.silent_after_s + 1e-9);
            let change = match (self.alive[i], alive) {
                (true, false) => Some(Change::Silent),
                (false, true) => Some(Change::Back),
                _ => None,
            };
            self.alive[i] = alive;
            change
        })
    }

    /// True while leg `i`'s leg-proc is heard from.
    pub fn alive(&self, i: usize) -> bool {
        self.alive[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn newest(of: impl Fn(usize) -> Option<u64>) -> Newest {
        std::array::from_fn(|i| of(i).map(|s| (s, s as f64 * DT)))
    }

    #[test]
    fn a_late_status_is_not_a_dead_leg_and_is_not_waited_for_again_until_it_catches_up() {
        let mut l = Liveness::new([true; LEG_COUNT], 0.05);
        // Frame 10: L1's status is one frame late.
        let n = newest(|i| Some(if i == 0 { 9 } else { 10 }));
        assert!(!l.ready(&n, 10), "main-proc waits for it");
        assert_eq!(
            l.frame(&n, 10, 10.0 * DT),
            [None; LEG_COUNT],
            "after the wait, nothing is dead"
        );
        assert!(l.alive(0), "its newest status stands in");
        // Frame 11: L1 is still behind; main-proc does not wait for it.
        let n = newest(|i| Some(if i == 0 { 10 } else { 11 }));
        assert!(l.ready(&n, 11));
        l.frame(&n, 11, 11.0 * DT);
        // Frame 12: it caught up, and is waited for again.
        let n = newest(|_| Some(12));
        l.frame(&n, 12, 12.0 * DT);
        let n = newest(|i| Some(if i == 0 { 12 } else { 13 }));
        assert!(!l.ready(&n, 13));
    }

    #[test]
    fn a_silent_leg_proc_is_dead_after_the_silence_time_and_back_when_it_answers() {
        let mut l = Liveness::new([true; LEG_COUNT], 0.05);
        let mut changes = Vec::new();
        for seq in 1..=30u64 {
            // L2's leg-proc answers up to frame 5, then is silent until frame 25.
            let n = newest(|i| Some(if i == 1 && (6..25).contains(&seq) { 5 } else { seq }));
            for (i, c) in l.frame(&n, seq, seq as f64 * DT).into_iter().enumerate() {
                if let Some(c) = c {
                    changes.push((seq, i, c));
                }
            }
        }
        // 0.05 s is ten frames: silent from frame 16, back at frame 25.
        assert_eq!(changes, [(16, 1, Change::Silent), (25, 1, Change::Back)]);
    }

    #[test]
    fn a_leg_proc_never_started_is_not_waited_for() {
        let mut started = [true; LEG_COUNT];
        started[4] = false;
        let l = Liveness::new(started, 0.05);
        let n = newest(|i| (i != 4).then_some(1));
        assert!(l.ready(&n, 1));
    }
}
