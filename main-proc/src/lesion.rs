//! The lesion mechanism of each leg (DESIGN §7, paper §7.5.3 and §7.5.4, Figs 13 and 15).
//!
//! Every critical potentiometer of a leg (hip, shoulder and knee: a leg that cannot sense one of
//! its joints cannot place its foot) has a leg-pain level and a leg-injury agent. The agent reads
//! the leg-proc's potentiometer injury message every 0.1 s; each "broken" excites the pain.
//! Every pain decays on a fixed period of simulation time. A leg-proc that is silent counts as
//! all of its potentiometers broken, so the same mechanism lesions a leg whose processor failed.
//!
//! - **Lesion**: a pain above `lesion_above` lesions the leg. From then on its agents are blocked
//!   (they excite no more) and its pains decay.
//! - **Retry**: once every pain has decayed to `retry_at`, the leg is tried again (it walks) and
//!   its agents may excite again. A leg still broken is lesioned again.
//! - **Reintegration**: a retried leg whose pains decay to zero works: its lesion ends.

use ipc_types::{JOINTS_PER_LEG, LEG_COUNT};
use robot_model::config::LesionParams;

/// Where a leg stands in the lesion mechanism.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LesionState {
    /// In use, nothing found.
    #[default]
    Working,
    /// Lesioned: out of the walk, its agents blocked.
    Lesioned,
    /// Being tried again after a lesion: in the walk, its agents listening.
    Retrying,
}

pub use ipc_types::LesionEvent;

/// The leg-pain levels, leg-injury agents and lesion state of one leg.
#[derive(Debug, Clone)]
pub struct LegLesion {
    params: LesionParams,
    /// Per critical potentiometer: its leg-pain level.
    pain: [u8; JOINTS_PER_LEG],
    state: LesionState,
    /// Simulation time of the next decay (s); set on the first message or tick.
    next_decay_s: Option<f64>,
    /// The newest message declared a critical potentiometer broken.
    reported_broken: bool,
}

impl LegLesion {
    pub fn new(params: &LesionParams) -> Self {
        LegLesion {
            params: params.clone(),
            pain: [0; JOINTS_PER_LEG],
            state: LesionState::Working,
            next_decay_s: None,
            reported_broken: false,
        }
    }

    pub fn state(&self) -> LesionState {
        self.state
    }

    /// The leg is part of the walk (working, or being tried again).
    pub fn in_use(&self) -> bool {
        self.state != LesionState::Lesioned
    }

    /// The newest injury message declared one of the leg's critical potentiometers broken (or
    /// its leg-proc is silent): the leg does not know where its foot is, so its ground-contact
    /// and step-in-hole outputs mean nothing, whatever its pain.
    pub fn reported_broken(&self) -> bool {
        self.reported_broken
    }

    /// The highest of the leg's leg-pain levels.
    pub fn leg_pain(&self) -> u8 {
        self.pain.iter().copied().max().unwrap_or(0)
    }

    /// One injury message at `now_s`: per critical potentiometer, whether its low-level injury
    /// agent declares it broken. A silent leg-proc is `[true; 3]` every 0.1 s.
    /// What changed, in order.
    pub fn message(&mut self, now_s: f64, broken: [bool; JOINTS_PER_LEG]) -> Vec<LesionEvent> {
        let mut events = self.tick(now_s);
        self.reported_broken = broken.iter().any(|b| *b);
        if self.state != LesionState::Lesioned {
            for (pain, _) in self.pain.iter_mut().zip(broken).filter(|(_, b)| *b) {
                *pain = pain.saturating_add(self.params.excite).min(self.params.max_pain);
            }
        }
        events.extend(self.judge());
        events
    }

    /// The passing of time to `now_s`: every decay due by then, and what each changed.
    pub fn tick(&mut self, now_s: f64) -> Vec<LesionEvent> {
        let period = self.params.decay_period_s;
        let mut events = Vec::new();
        let next = *self.next_decay_s.get_or_insert(now_s + period);
        let mut next = next;
        while now_s + 1e-9 >= next {
            next += period;
            for pain in &mut self.pain {
                *pain = pain.saturating_sub(self.params.decay_step);
            }
            events.extend(self.judge());
        }
        self.next_decay_s = Some(next);
        events
    }

    fn judge(&mut self) -> Option<LesionEvent> {
        let p = &self.params;
        let pain = self.leg_pain();
        let (state, event) = match self.state {
            LesionState::Working | LesionState::Retrying if pain > p.lesion_above => {
                (LesionState::Lesioned, LesionEvent::Lesioned)
            }
            LesionState::Lesioned if pain <= p.retry_at => (LesionState::Retrying, LesionEvent::Retried),
            LesionState::Retrying if pain == 0 => (LesionState::Working, LesionEvent::Reintegrated),
            _ => return None,
        };
        self.state = state;
        Some(event)
    }
}

/// The lesion mechanisms of the six legs, fed with the injury messages as they come: a leg-proc
/// whose message is overdue (`lesion.message_deadline_s` after the last) counts as all its
/// potentiometers broken, once each injury period, until it is heard again.
#[derive(Debug, Clone)]
pub struct Lesions {
    legs: [LegLesion; LEG_COUNT],
    /// Per leg: simulation time of its newest injury message; before the first, of the first
    /// frame seen (`None` until then), so a main-proc started in the middle of a run (restarted)
    /// gives every leg-proc its deadline from then, not from the start of the run.
    heard_s: [Option<f64>; LEG_COUNT],
    /// Per leg while silent: when its next "all broken" is due.
    silent_next_s: [Option<f64>; LEG_COUNT],
    period_s: f64,
    deadline_s: f64,
}

impl Lesions {
    /// `period_s`: the injury message period; `started`: the leg-procs that were started (the
    /// others are silent from the start).
    pub fn new(params: &LesionParams, period_s: f64, started: [bool; LEG_COUNT]) -> Self {
        Lesions {
            legs: std::array::from_fn(|_| LegLesion::new(params)),
            heard_s: started.map(|s| if s { None } else { Some(f64::NEG_INFINITY) }),
            silent_next_s: [None; LEG_COUNT],
            period_s,
            deadline_s: params.message_deadline_s,
        }
    }

    pub fn leg(&self, i: usize) -> &LegLesion {
        &self.legs[i]
    }

    /// Per leg: the walk may use it: in use, and its newest message declares no critical
    /// potentiometer broken. A leg declared broken leaves the walk at once (the walk must not
    /// lean on a leg that does not know where its foot is); its lesion decides when it is tried
    /// again, and a leg tried again while still declared broken is not put down.
    pub fn walkable(&self) -> [bool; LEG_COUNT] {
        std::array::from_fn(|i| self.legs[i].in_use() && !self.legs[i].reported_broken())
    }

    /// Leg `i`'s injury message, sent at `sim_s`.
    pub fn message(&mut self, i: usize, sim_s: f64, broken: [bool; JOINTS_PER_LEG]) -> Vec<(usize, LesionEvent)> {
        self.heard_s[i] = Some(self.heard_s[i].map_or(sim_s, |h| h.max(sim_s)));
        self.silent_next_s[i] = None;
        self.legs[i]
            .message(sim_s, broken)
            .into_iter()
            .map(|e| (i, e))
            .collect()
    }

    /// The frame at `now_s`: every silent leg's "all broken" due by then, and every decay.
    pub fn frame(&mut self, now_s: f64) -> Vec<(usize, LesionEvent)> {
        let mut events = Vec::new();
        for i in 0..LEG_COUNT {
            let heard_s = *self.heard_s[i].get_or_insert(now_s);
            if now_s - heard_s > self.deadline_s + 1e-9 {
                let next = self.silent_next_s[i].get_or_insert(now_s);
                while *next <= now_s + 1e-9 {
                    let at = *next;
                    *next += self.period_s;
                    events.extend(
                        self.legs[i]
                            .message(at, [true; JOINTS_PER_LEG])
                            .into_iter()
                            .map(|e| (i, e)),
                    );
                }
            }
            events.extend(self.legs[i].tick(now_s).into_iter().map(|e| (i, e)));
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_leg_proc_is_lesioned_like_a_broken_potentiometer_and_retried_once_heard() {
        let p = LesionParams::default();
        let mut lesions = Lesions::new(&p, 0.1, [true; LEG_COUNT]);
        let mut events = Vec::new();
        // Every leg answers every 0.1 s until 2 s; L2 (index 1) then falls silent until 12 s.
        for k in 0..400 {
            let t = k as f64 * 0.05;
            if k % 2 == 0 {
                for i in (0..LEG_COUNT).filter(|&i| i != 1 || !(2.0..12.0).contains(&t)) {
                    events.extend(lesions.message(i, t, [false; 3]).into_iter().map(|e| (t, e)));
                }
            }
            events.extend(lesions.frame(t).into_iter().map(|e| (t, e)));
        }
        let of_l2: Vec<(f64, LesionEvent)> = events
            .iter()
            .filter(|(_, (i, _))| *i == 1)
            .map(|(t, (_, e))| (*t, *e))
            .collect();
        assert!(events.iter().all(|(_, (i, _))| *i == 1), "only L2: {events:?}");
        assert_eq!(of_l2[0].1, LesionEvent::Lesioned);
        // Silent from 2.0 s: overdue after the deadline, then five "all broken" a period apart.
        assert!(
            of_l2[0].0 > 2.0 && of_l2[0].0 <= 2.0 + p.message_deadline_s + 0.5 + 1e-9,
            "{of_l2:?}"
        );
        assert!(of_l2.iter().any(|(_, e)| *e == LesionEvent::Reintegrated), "{of_l2:?}");
        assert!(lesions.leg(1).in_use());
    }

    #[test]
    fn a_main_proc_started_in_the_middle_of_a_run_counts_each_deadline_from_its_first_frame() {
        let p = LesionParams::default();
        let mut lesions = Lesions::new(&p, 0.1, [true; LEG_COUNT]);
        // Restarted at 30 s: its first frame comes before any injury message.
        assert!(lesions.frame(30.0).is_empty());
        assert_eq!(lesions.walkable(), [true; LEG_COUNT]);
        for i in 0..LEG_COUNT {
            lesions.message(i, 30.05, [false; 3]);
        }
        assert!(lesions.frame(30.1).is_empty());
        assert_eq!(lesions.walkable(), [true; LEG_COUNT]);
        // A leg-proc that never speaks is still overdue after the deadline.
        let mut lesions = Lesions::new(&p, 0.1, [true; LEG_COUNT]);
        lesions.frame(30.0);
        let t = 30.0 + p.message_deadline_s + 0.01;
        for i in 1..LEG_COUNT {
            lesions.message(i, t, [false; 3]);
        }
        lesions.frame(t);
        assert!(lesions.leg(0).leg_pain() > 0, "L1 never heard from");
        assert!((1..LEG_COUNT).all(|i| lesions.leg(i).leg_pain() == 0));
    }

    const BROKEN: [bool; 3] = [false, true, false];
    const FINE: [bool; 3] = [false; 3];

    /// Messages every 0.1 s from `from_s` for `seconds`; the events they caused, with times.
    fn run(l: &mut LegLesion, from_s: f64, seconds: f64, broken: [bool; 3]) -> Vec<(f64, LesionEvent)> {
        let n = (seconds / 0.1).round() as usize;
        (0..n)
            .flat_map(|k| {
                let t = from_s + 0.1 * k as f64;
                l.message(t, broken).into_iter().map(move |e| (t, e))
            })
            .collect()
    }

    #[test]
    fn a_broken_potentiometer_lesions_its_leg_after_half_a_second() {
        let p = LesionParams::default();
        let mut l = LegLesion::new(&p);
        let events = run(&mut l, 0.0, 1.0, BROKEN);
        assert_eq!(events.len(), 1);
        let (t, e) = events[0];
        assert_eq!(e, LesionEvent::Lesioned);
        assert!((t - 0.4).abs() < 1e-9, "the fifth message: {t}");
        assert!(!l.in_use());
    }

    #[test]
    fn a_lesioned_leg_is_retried_after_its_pain_decays_and_lesioned_again_if_still_broken() {
        let p = LesionParams::default();
        let mut l = LegLesion::new(&p);
        let events = run(&mut l, 0.0, 30.0, BROKEN);
        let kinds: Vec<LesionEvent> = events.iter().map(|e| e.1).collect();
        assert_eq!(
            &kinds[..4],
            &[
                LesionEvent::Lesioned,
                LesionEvent::Retried,
                LesionEvent::Lesioned,
                LesionEvent::Retried
            ]
        );
        assert!(!kinds.contains(&LesionEvent::Reintegrated));
        // Blocked while lesioned: the pain only decays, from 5 to 1 in four periods.
        let retry = events[1].0 - events[0].0;
        assert!((retry - 4.0 * p.decay_period_s).abs() <= p.decay_period_s, "{retry}");
    }

    #[test]
    fn a_repaired_leg_is_reintegrated_one_decay_after_its_retry() {
        let p = LesionParams::default();
        let mut l = LegLesion::new(&p);
        run(&mut l, 0.0, 1.0, BROKEN);
        let events = run(&mut l, 1.0, 20.0, FINE);
        assert_eq!(events[0].1, LesionEvent::Retried);
        assert_eq!(events[1].1, LesionEvent::Reintegrated);
        let after = events[1].0 - events[0].0;
        assert!(after <= p.decay_period_s + 1e-9, "{after}");
        assert!(l.in_use());
        assert_eq!(l.leg_pain(), 0);
    }

    #[test]
    fn a_brief_false_verdict_does_not_lesion_a_leg() {
        let p = LesionParams::default();
        let mut l = LegLesion::new(&p);
        // Two broken messages, then quiet, then two more ten seconds later.
        run(&mut l, 0.0, 0.2, BROKEN);
        run(&mut l, 0.2, 10.0, FINE);
        let events = run(&mut l, 10.2, 0.2, BROKEN);
        assert!(events.is_empty());
        assert_eq!(l.state(), LesionState::Working);
    }

    #[test]
    fn pain_never_exceeds_its_maximum() {
        let p = LesionParams {
            lesion_above: 14,
            ..LesionParams::default()
        };
        let mut l = LegLesion::new(&p);
        run(&mut l, 0.0, 1.0, [true; 3]);
        assert_eq!(l.leg_pain(), 10);
        run(&mut l, 1.0, 0.5, [true; 3]);
        assert!(l.leg_pain() <= p.max_pain);
    }
}
