//! The step-cycle clock and the gait: each leg's phase from its place in the gait, the clock
//! held at a touch-down that lacks contact (a pause, paper Fig 8), the gait of the legs in use
//! and its change at a safe moment (a leg lost or back), and the stride per side that holds the
//! heading.

use ipc_types::msg::LegCommand;
use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};

use crate::gait::{Gait, leg_bits};
use crate::gait_change::{GaitChange, Stage};

use super::{LegObservation, Walker};

impl Walker {
    /// The legs the lesion mechanisms leave in use (lesioned legs are not): the gait follows
    /// them, changing at the next safe moment. A leg that leaves the walk counts as having ground
    /// contact from now on (paper §7.5.2, masking).
    pub fn set_legs_in_use(&mut self, in_use: [bool; LEG_COUNT]) {
        if in_use == self.legs_in_use {
            return;
        }
        self.legs_in_use = in_use;
        let now_s = self.last_s.unwrap_or(0.0);
        let target = Gait::for_legs(in_use, &self.params, &self.neutral);
        match target {
            Some(g) => tracing::info!(
                usable = ?in_use, duty_factor = g.duty_factor, margin_m = g.stability_margin_m,
                shift_m = ?g.foot_shift_m, "gait change planned"
            ),
            None => {
                tracing::warn!(usable = ?in_use, "no statically stable gait on the legs in use: the robot will stand")
            }
        }
        let unchanged = !self.standing_safe
            && target.is_some_and(|g| g.usable == self.gait.usable && g.foot_shift_m == self.foot_shift);
        if unchanged {
            self.change = None;
            return;
        }
        let stage = match self.change {
            // Already stopped with every foot down: on from there.
            Some(c) if !matches!(c.stage, Stage::ToSafeMoment { .. }) => {
                GaitChange::next_stage(&in_use, &self.gait.usable, self.foot_shift, now_s)
            }
            Some(c) => c.stage,
            // A leg whose leg-proc fell silent is limp, and one that gave way cannot carry the
            // body: the old gait must not walk on to its next touch-down on the legs that share
            // the ground with it. The walk holds for it with every other foot down
            // (`check_silent_legs`, `check_legs_giving_way`), and the change starts from there.
            None if (0..LEG_COUNT).any(|i| !in_use[i] && self.lost_in_walk(i)) => {
                Stage::ToSafeMoment { stop_at: self.clock }
            }
            None => Stage::ToSafeMoment {
                stop_at: self.next_touch_down(self.clock),
            },
        };
        self.change = Some(GaitChange {
            usable: in_use,
            target,
            stage,
        });
    }

    /// A gait change waits at its safe moment: the clock has reached it.
    pub(super) fn at_safe_moment(&self) -> bool {
        matches!(self.change, Some(GaitChange { stage: Stage::ToSafeMoment { stop_at }, .. }) if self.clock >= stop_at - 1e-9)
    }

    /// A leg has left the walk while the gait is still one with it in (the change to a gait
    /// without it waits for its safe moment). The leg took its share of the body off its corner at
    /// once (a lost actuator folding or lifted again, a limp leg), the loaded legs give, the body
    /// tips towards that corner and the foot diagonally opposite rises off the ground, so the
    /// plane of the feet down is no ground to judge a touch-down by: it is taken as it is (R3's
    /// shoulder motor cut at 6 s, flat ground: the middle foot that landed then was taken for a
    /// perch on every seed, 1-8).
    pub(super) fn a_leg_leaves_the_walk(&self) -> bool {
        (0..LEG_COUNT).any(|j| self.gait.usable[j] && !self.legs_in_use[j])
    }

    /// A gait change holds the walk: a leg is being put down, or the body shifts.
    pub(super) fn holding_for_change(&self) -> bool {
        self.change
            .is_some_and(|c| !matches!(c.stage, Stage::ToSafeMoment { .. }))
    }

    /// Leg `i` takes part in the walk now: in use, and in the gait (or being put down into it).
    pub(super) fn in_walk(&self, i: usize) -> bool {
        let putting_down =
            matches!(self.change, Some(GaitChange { stage: Stage::PuttingDown { leg, .. }, .. }) if leg == i);
        self.legs_in_use[i] && (self.gait.usable[i] || putting_down)
    }

    /// The gait change's next stage, once its conditions hold.
    pub(super) fn advance_change(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        let Some(change) = self.change else { return };
        let contact = |i: usize| !legs[i].alive || legs[i].ground_contact;
        match change.stage {
            Stage::ToSafeMoment { .. } => {
                // (A caught foot that stands is down: only one still coming down is waited for.)
                let busy = self.state == WalkState::BackingOff
                    || self.footholds.replacing.iter().any(Option::is_some)
                    || !self.caught_feet_down();
                let still = matches!(self.state, WalkState::Standing | WalkState::StoppedAtCliff) || self.standing_safe;
                let at_stop = still || self.at_safe_moment();
                let all_down = (0..LEG_COUNT).all(contact) && !self.landing_late.iter().any(Option::is_some);
                if !busy && at_stop && all_down {
                    tracing::info!(sim_s = now_s, "every foot down: changing the gait");
                    let stage = GaitChange::next_stage(&change.usable, &self.gait.usable, self.foot_shift, now_s);
                    self.change = Some(GaitChange { stage, ..change });
                }
            }
            Stage::PuttingDown { leg, since_s } => {
                // A whole step from where the leg was held: its joints are seen to follow their
                // commands in the air (the retry's test, paper §7.5.4) before it carries load.
                let (lift, swing, _) = self.swing_times();
                let t = now_s - since_s - lift - swing;
                let down = t > 0.0 && self.contact_ticks[leg] >= self.params.touch_down_ticks;
                if down || t > self.params.step_down_timeout_s as f64 {
                    tracing::info!(leg = %Leg::ALL[leg], sim_s = now_s, ground_contact = down, "leg put down into the walk");
                    self.gait.usable[leg] = true;
                    let stage = GaitChange::next_stage(&change.usable, &self.gait.usable, self.foot_shift, now_s);
                    self.change = Some(GaitChange { stage, ..change });
                }
            }
            Stage::Shifting { .. } => {
                if let Some((at, done)) = change.body_shift(now_s, self.params.body_shift_s) {
                    self.foot_shift = at;
                    if done {
                        self.finish_change(change, now_s);
                    }
                }
            }
        }
    }

    /// The new gait takes over, a fresh step cycle from the current clock: its first leg lifts.
    pub(super) fn finish_change(&mut self, change: GaitChange, now_s: f64) {
        self.change = None;
        self.gait_epoch = self.gait_epoch.wrapping_add(1);
        self.landing_late = [None; LEG_COUNT];
        self.waiting_since = [None; LEG_COUNT];
        match change.target {
            Some(mut gait) => {
                let start = self.clock.fract() as f32;
                for (i, offset) in gait.phase_offset.iter_mut().enumerate() {
                    if gait.usable[i] {
                        *offset = (*offset + start).rem_euclid(1.0);
                    }
                }
                tracing::info!(sim_s = now_s, usable = ?gait.usable, "the new gait walks");
                self.support.change_gait(leg_bits(gait.usable));
                self.gait = gait;
                self.standing_safe = false;
            }
            None => {
                tracing::warn!(sim_s = now_s, usable = ?change.usable, "standing on the legs in use");
                self.gait.usable = change.usable;
                self.standing_safe = true;
            }
        }
        self.resume_retreat(now_s);
    }

    /// The step phase and progress of leg `i` at the current clock.
    pub(super) fn nominal(&self, i: usize) -> (StepPhase, f32) {
        let s = self.gait.swing_fraction();
        let u = self.gait.leg_phase(i, self.clock);
        let p = &self.params;
        let lift_end = s * p.lift_fraction;
        let swing_end = s * (p.lift_fraction + p.swing_fraction);
        if u < lift_end {
            (StepPhase::Lift, u / lift_end)
        } else if u < swing_end {
            (StepPhase::Swing, (u - lift_end) / (swing_end - lift_end))
        } else if u < s {
            (StepPhase::StepDown, (u - swing_end) / (s - swing_end))
        } else {
            (StepPhase::Stance, (u - s) / self.gait.duty_factor)
        }
    }

    /// Seconds of each part of a swing.
    pub(super) fn swing_times(&self) -> (f64, f64, f64) {
        let swing_s = (self.gait.swing_fraction() * self.gait.cycle_s) as f64;
        (
            swing_s * self.params.lift_fraction as f64,
            swing_s * self.params.swing_fraction as f64,
            swing_s * self.params.step_down_fraction as f64,
        )
    }

    /// The first clock value at or after `clock` at which a leg touches down (ends its swing), so
    /// that the clock can stop there with every foot on the ground or just about to lift.
    pub(super) fn next_touch_down(&self, clock: f64) -> f64 {
        let s = self.gait.swing_fraction() as f64;
        (0..LEG_COUNT)
            .filter(|&i| self.gait.usable[i])
            .map(|i| {
                let base = self.gait.phase_offset[i] as f64 + s;
                base + (clock - base).ceil()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Leg `i`'s command where the lesion behaviour or a gait change decides it: a leg out of
    /// the walk is held up out of the way (its sensor model reads it as a swing), but one that
    /// leaves it in the middle of its stance first ends that stance as the gait it leaves would
    /// have it (lifted at once from under the body, it would drop the body onto the corner it
    /// held); a leg coming back steps down; while the walk holds for a change, every other leg
    /// stands.
    pub(super) fn change_command(&self, i: usize, now_s: f64) -> Option<LegCommand> {
        let ends_its_stance =
            self.gait.usable[i] && self.prev_phase[i] == StepPhase::Stance && self.nominal(i).0 == StepPhase::Stance;
        if !self.in_walk(i) && !ends_its_stance {
            return Some(LegCommand {
                phase: StepPhase::Swing as u8,
                lesioned: 1,
                ..Default::default()
            });
        }
        if let Some(GaitChange {
            stage: Stage::PuttingDown { leg, since_s },
            ..
        }) = self.change
            && leg == i
        {
            let (phase, progress) = self.step_at(now_s - since_s);
            return Some(LegCommand {
                phase: phase as u8,
                progress,
                stride: self.gait.stride_m,
                ..Default::default()
            });
        }
        (self.holding_for_change() || self.standing_safe).then(|| LegCommand {
            phase: StepPhase::Stance as u8,
            progress: self.last_progress[i],
            ..Default::default()
        })
    }

    /// The phase and progress of a single step (lift, swing, then step-down), `t` seconds after
    /// it began.
    pub(super) fn step_at(&self, t: f64) -> (StepPhase, f32) {
        let (lift, swing, down) = self.swing_times();
        let (phase, progress) = if t < lift {
            (StepPhase::Lift, t / lift)
        } else if t < lift + swing {
            (StepPhase::Swing, (t - lift) / swing)
        } else {
            (StepPhase::StepDown, (t - lift - swing) / down)
        };
        (phase, progress.min(1.0e3) as f32)
    }

    /// The stride of the walk: backwards while stepping back from a cliff. Footholds are offsets
    /// from half a stride ahead of a foot's neutral place in the walking direction.
    pub(super) fn walking_stride(&self) -> f32 {
        if self.cliff.retreat_until.is_some() {
            -self.gait.stride_m
        } else {
            self.gait.stride_m
        }
    }

    /// Leg `i`'s stride: the walk's, lengthened on one side and shortened on the other so that
    /// the body turns back to the heading it started with (leg odometry tells how far it has
    /// turned). Walking backwards, the same correction turns the other way, so it is applied
    /// to the stride's length, not its sign.
    pub(super) fn leg_stride(&self, i: usize) -> f32 {
        let stride = self.walking_stride();
        let side = if Leg::ALL[i].is_left() { 1.0 } else { -1.0 };
        stride + side * self.heading_correction() * stride.abs()
    }

    /// The heading correction: the fraction by which the left strides are lengthened and the
    /// right ones shortened, proportional to the heading turned and to its integral over the
    /// time walked (`gait.heading_gain`, `gait.heading_integral_s`), at most
    /// `gait.heading_max_correction` either way; none on fewer legs than six unless
    /// `gait.heading_on_fewer_legs`.
    pub(super) fn heading_correction(&self) -> f32 {
        let p = &self.params;
        if !self.heading_held() {
            return 0.0;
        }
        let integral = if p.heading_integral_s > 0.0 {
            self.heading_integral / p.heading_integral_s as f64
        } else {
            0.0
        };
        let max = p.heading_max_correction;
        (p.heading_gain * (self.odometry.pose().heading + integral) as f32).clamp(-max, max)
    }

    /// True if the walk holds its heading now: on six legs, or on fewer with
    /// `gait.heading_on_fewer_legs`.
    fn heading_held(&self) -> bool {
        self.gait.on_every_leg() || self.params.heading_on_fewer_legs
    }

    /// Adds `dt` seconds of walking to the heading's integral (nothing while the walk stands or
    /// holds, or while the heading is not held), kept where its share of the correction stays
    /// within the largest correction.
    pub(super) fn integrate_heading(&mut self, dt: f64) {
        let p = &self.params;
        if self.state != WalkState::Walking
            || !self.heading_held()
            || p.heading_integral_s <= 0.0
            || p.heading_gain <= 0.0
        {
            return;
        }
        let limit = (p.heading_max_correction / p.heading_gain * p.heading_integral_s) as f64;
        self.heading_integral = (self.heading_integral + self.odometry.pose().heading * dt).clamp(-limit, limit);
    }

    /// True if leg `i` ends its stance (lifts) as the clock advances by `dc` step cycles.
    pub(super) fn lifts_now(&self, i: usize, dc: f64) -> bool {
        let u = self.gait.leg_phase(i, self.clock);
        self.gait.usable[i] && self.landing_late[i].is_none() && u >= self.gait.swing_fraction() && u as f64 + dc >= 1.0
    }

    /// True if the clock runs on while leg `i` is still landing (`landing_late`): on six legs,
    /// and for the only front leg left (the body must move on for it to reach the ground beyond
    /// an edge it stands behind). On fewer legs otherwise the clock waits for each touch-down:
    /// the body moves over the feet only once the foot that should carry its share has landed
    /// and been judged (the walk's falls on five legs are a foot beside the lost corner meeting
    /// a drop while the body moved on over it).
    fn lands_while_walking(&self, i: usize) -> bool {
        self.gait.on_every_leg() || self.only_front_leg(i)
    }

    /// The step-cycle clock, advanced by `dt` unless something holds it: a foot being re-placed
    /// or caught (`replacing`), a gait change waiting at its safe moment, a safe stand, or a pause.
    /// On six legs, a leg that touches down without contact lands late while the clock runs;
    /// the next leg to lift waits for it (a pause, paper Fig 8). On fewer legs the clock waits at
    /// the touch-down until the foot has landed ([`Walker::lands_while_walking`]). A touch-down
    /// is also where a foot is found in a hole or perched on an edge.
    pub(super) fn advance_clock(&mut self, now_s: f64, dt: f64, legs: &[LegObservation; LEG_COUNT], replacing: bool) {
        let retreating = self.state == WalkState::BackingOff && self.cliff.retreat_until.is_some();
        let holding = self.holding_for_change() || self.standing_safe;
        if (matches!(self.state, WalkState::Walking | WalkState::Paused) || retreating) && !replacing && !holding {
            let waiting = self.pause_until_s.is_some_and(|until| now_s < until);
            if !waiting {
                self.pause_until_s = None;
                if !retreating {
                    self.state = WalkState::Walking;
                }
                let dc = dt / self.gait.cycle_s as f64;
                let s = self.gait.swing_fraction();
                let mut blocked = None;
                let mut awaited = false;
                // Walking backwards from a cliff, each foot comes down where it stood a step
                // before: known ground, and a touch-down at the back of the leg's reach, whose
                // height the forward walk has not taught. Nor is a touch-down judged while a leg
                // leaves the walk ([`Walker::a_leg_leaves_the_walk`]).
                let landings_judged = !retreating && !self.a_leg_leaves_the_walk();
                for i in 0..LEG_COUNT {
                    if !self.gait.usable[i] {
                        continue;
                    }
                    let u = self.gait.leg_phase(i, self.clock);
                    let touching_down = u < s && (u as f64 + dc) >= s as f64;
                    if !(touching_down || self.landing_late[i].is_some()) {
                        self.waiting_since[i] = None;
                        continue;
                    }
                    // Walking backwards from a cliff, a touch-down holds the clock as a pause;
                    // walking on, the clock runs on while the foot lands (`landing_late`) or,
                    // on fewer legs, waits for it ([`Walker::lands_while_walking`]).
                    let lands_late = !retreating && self.lands_while_walking(i);
                    if !legs[i].contact() {
                        if lands_late {
                            self.landing_late[i].get_or_insert(now_s);
                        } else if retreating {
                            blocked = Some(i);
                        } else {
                            awaited = true;
                        }
                        if self.found_no_ground(i, now_s, legs) {
                            // (Re-placing the foot, or the cliff, ends its landing.)
                            blocked = Some(i);
                            self.on_hole(i, now_s, Finding::Hole);
                        }
                    } else if !retreating && self.contact_ticks[i] < self.params.touch_down_ticks {
                        // Down, but its planted place is not yet known well enough to judge it.
                        if lands_late {
                            self.landing_late[i].get_or_insert(now_s);
                        } else {
                            awaited = true;
                        }
                        self.waiting_since[i] = None;
                    } else if landings_judged
                        && !self.footholds.touch_down_accepted[i]
                        && self.awaits_second_look(i, legs)
                    {
                        // Looks perched on the mean of its first frames: it goes on landing
                        // until its place is the mean of later ones.
                        self.landing_late[i].get_or_insert(now_s);
                        self.waiting_since[i] = None;
                    } else if landings_judged && !self.footholds.touch_down_accepted[i] && self.perched(i, legs) {
                        tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "foot is perched on an edge");
                        blocked = Some(i);
                        self.waiting_since[i] = None;
                        self.on_hole(i, now_s, Finding::Perch);
                    } else {
                        if let Some(since) = self.landing_late[i].take() {
                            tracing::debug!(leg = %Leg::ALL[i], late_s = now_s - since, "landed late");
                        }
                        self.waiting_since[i] = None;
                    }
                }
                // With every usable foot down, the legs about to lift do so only once the feet
                // that stay down are seen standing as high as they usually do then: one put down
                // on the rim of a hole slides in as it takes its share of the load, and is
                // re-placed while every other foot still stands. On fewer legs a front foot is
                // judged only if it is the one front foot left: there the body's shift from slot
                // to slot moves the feet's heights nearly as much as the check looks for, and
                // with both front legs walking a front foot's perch counts towards a cliff
                // (judging those too stopped the five-legged walk at false cliffs more often than
                // it saved a fall).
                let six_legs = self.gait.on_every_leg();
                let all_down = (0..LEG_COUNT)
                    .filter(|&i| self.gait.usable[i])
                    .all(|i| self.supports(i, legs));
                if blocked.is_none()
                    && !awaited
                    && all_down
                    && !retreating
                    && self.state != WalkState::BackingOff
                    && (0..LEG_COUNT).any(|i| self.lifts_now(i, dc))
                    && let Some(k) = (0..LEG_COUNT).find(|&k| {
                        !self.lifts_now(k, dc)
                            && (six_legs || !Leg::ALL[k].is_front() || self.only_front_leg(k))
                            && self.sinking_before_lift(k, legs)
                    })
                {
                    tracing::info!(leg = %Leg::ALL[k], sim_s = now_s, "supporting foot sinks on an edge before the others lift");
                    blocked = Some(k);
                    self.on_hole(k, now_s, Finding::Perch);
                }
                if blocked.is_none()
                    && !awaited
                    && !retreating
                    && self.state != WalkState::BackingOff
                    && self.lift_unsafe_near_front_hole(now_s, dc, legs)
                {
                    blocked = self.back_off_before_unsafe_lift(now_s);
                }
                // The next leg to lift waits for every leg that is still landing: the legs in the
                // air may only leave when the ones that should carry the body do.
                if blocked.is_none() && self.landing_late.iter().any(Option::is_some) {
                    blocked = (0..LEG_COUNT).find(|&i| self.lifts_now(i, dc));
                }
                match blocked {
                    Some(_) if self.state == WalkState::BackingOff => {}
                    Some(_) if self.footholds.replacing.iter().any(Option::is_some) => self.state = WalkState::Paused,
                    Some(_) => {
                        self.pauses += 1;
                        self.pause_until_s = Some(now_s + self.params.pause_interval_s as f64);
                        self.state = WalkState::Paused;
                    }
                    // A touch-down on fewer legs: not a pause, the step-down lasts until the
                    // foot has landed.
                    None if awaited => {}
                    None => {
                        let before = self.clock.floor();
                        self.clock += dc;
                        // A gait change waits at its safe moment.
                        if let Some(GaitChange {
                            stage: Stage::ToSafeMoment { stop_at },
                            ..
                        }) = self.change
                        {
                            self.clock = self.clock.min(stop_at.max(before));
                        }
                        // A gait change (a leg lost or back) that waits at its safe moment ends
                        // the retreat there: the change waits for the walk to stop, and the
                        // retreat for the clock the change holds.
                        let change_waits = self.at_safe_moment();
                        if let Some(end) = self
                            .cliff
                            .retreat_until
                            .filter(|end| self.clock >= *end || change_waits)
                        {
                            self.cliff.retreat_left = (change_waits && self.clock < end).then_some(end - self.clock);
                            self.clock = self.clock.min(end);
                            self.cliff.retreat_until = None;
                            self.state = WalkState::StoppedAtCliff;
                            if change_waits {
                                tracing::warn!(
                                    sim_s = now_s,
                                    "a gait change waits: the retreat from the cliff ends here, and the walk stops"
                                );
                            } else {
                                tracing::warn!(sim_s = now_s, "stepped back from the cliff: the walk stops");
                            }
                        }
                        if self.clock.floor() > before {
                            self.step_cycles += 1;
                        }
                    }
                }
            }
        } else if replacing && !holding && matches!(self.state, WalkState::Walking | WalkState::Paused) {
            self.watch_late_landings(now_s, legs);
        }
    }

    /// While a re-placement holds the clock, a foot that is still landing goes on probing: if it
    /// finds no ground (its step-in-hole sensor, or the step-down timeout) that is a hole, found
    /// now and not once the re-placement is over. (A front foot put down beyond a cliff's edge
    /// as another foot of its slot is re-placed would otherwise hang at the bottom of its probe
    /// while the body tips towards it.)
    fn watch_late_landings(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        for i in 0..LEG_COUNT {
            let own_business = self.footholds.replacing[i].is_some() || self.support.catching[i].is_some();
            if self.landing_late[i].is_none() || own_business || legs[i].contact() {
                continue;
            }
            if self.found_no_ground(i, now_s, legs) {
                self.on_hole(i, now_s, Finding::Hole);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn the_tripod_alternates_and_counts_step_cycles_without_pauses_when_contact_is_prompt() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut t = 0.0;
        let mut saw_a_swing_with_b_in_stance = false;
        while t < 5.5 {
            // Contact whenever a leg is stepping down or standing.
            let cmds = w.tick(t, &all(true));
            let a = phase(&cmds[Leg::L1.index()]);
            let b = phase(&cmds[Leg::R1.index()]);
            assert_eq!(a, phase(&cmds[Leg::R2.index()]));
            assert_eq!(b, phase(&cmds[Leg::L2.index()]));
            if a == StepPhase::Swing && b == StepPhase::Stance {
                saw_a_swing_with_b_in_stance = true;
            }
            t += DT;
        }
        assert!(saw_a_swing_with_b_in_stance);
        assert_eq!(w.pauses, 0);
        assert!((4..=5).contains(&w.step_cycles), "{}", w.step_cycles);
    }

    /// Walks 5 s with every leg's contact decided `late_s` after its step-down time is over.
    fn walk_with_late_contact(late_s: f64) -> Walker {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut over_since: [Option<f64>; LEG_COUNT] = [None; LEG_COUNT];
        let mut cmds = w.tick(0.0, &all(true));
        let mut t = DT;
        while t < 5.5 {
            let obs = std::array::from_fn(|i| LegObservation {
                alive: true,
                ground_contact: phase(&cmds[i]) == StepPhase::Stance || over_since[i].is_some_and(|s| t - s >= late_s),
                ..Default::default()
            });
            cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                // Past its step-down time, a leg that has not landed goes on stepping down.
                let over = phase(&cmds[i]) == StepPhase::StepDown && cmds[i].progress >= 1.0;
                if over {
                    over_since[i].get_or_insert(t);
                } else if phase(&cmds[i]) != StepPhase::Stance {
                    over_since[i] = None;
                }
            }
            t += DT;
        }
        w
    }

    #[test]
    fn a_contact_decided_after_the_step_down_time_costs_no_pause_if_it_comes_before_the_next_lift() {
        let p = GaitParams::default();
        let overlap_s = (p.tripod_duty_factor as f64 - 0.5) * p.cycle_s as f64;
        let w = walk_with_late_contact(0.5 * overlap_s);
        assert_eq!(w.pauses, 0);
        assert!((4..=5).contains(&w.step_cycles), "{}", w.step_cycles);
        // Later than the other tripod's lift, it costs pauses.
        assert!(walk_with_late_contact(1.5 * overlap_s).pauses > 0);
    }

    #[test]
    fn a_stepping_leg_without_contact_costs_pauses_and_holds_the_cycle() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut t = 0.0;
        // Settling (0.5 s) and the first swing (0.5 s), then 0.5 s waiting for contact.
        while t < 1.5 {
            w.tick(t, &all(false));
            t += DT;
        }
        assert_eq!(w.state(), WalkState::Paused);
        assert!(w.pauses >= 8, "{}", w.pauses);
        assert_eq!(w.step_cycles, 0);
    }

    #[test]
    fn a_body_that_turns_left_over_its_planted_feet_lengthens_the_left_stride_to_turn_back() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let standing = standing_on_flat_ground();
        let mut obs = standing;
        let mut t = 0.0;
        // Standing (settling), the body turns 0.05 rad to the left over its six planted feet:
        // seen from the body, the feet turn the other way.
        for k in 0..=100 {
            let a = -0.05 * k as f32 / 100.0;
            let (s, c) = a.sin_cos();
            for i in 0..LEG_COUNT {
                let [x, y, z] = standing[i].foot;
                obs[i].foot = [c * x - s * y, s * x + c * y, z];
            }
            w.tick(t, &obs);
            t += DT;
            if w.state() != WalkState::Standing {
                break;
            }
        }
        assert!((w.odometry().heading - 0.05).abs() < 0.005, "{:?}", w.odometry());
        let stride = GaitParams::default().stride_m;
        let left = w.leg_stride(Leg::L2.index());
        let right = w.leg_stride(Leg::R2.index());
        assert!(left > stride && right < stride, "left {left}, right {right}");
        assert!((left + right - 2.0 * stride).abs() < 1e-6, "the mean stride is kept");
    }

    /// A robot whose own legs turn it to the right at 0.23 °/s, and whose longer left strides
    /// turn it right at 0.2 rad/s per unit of correction (the gyro tells the walker its turn):
    /// the proportional correction alone leaves it 1.1° off its heading; the integral action
    /// takes that out.
    #[test]
    fn the_heading_corrections_integral_action_takes_out_a_steady_turn_of_the_robots_own() {
        let heading_after = |heading_integral_s: f32| {
            let params = GaitParams {
                heading_integral_s,
                ..GaitParams::default()
            };
            let mut w = Walker::new(params, &BodyGeometry::default());
            let obs = all(true);
            let mut t = 0.0;
            while t < 120.0 {
                let rate = -0.004 - 0.2 * w.heading_correction() as f64;
                w.set_turn(Some(rate * DT));
                w.tick(t, &obs);
                t += DT;
            }
            assert_eq!(w.state(), WalkState::Walking);
            w.odometry().heading
        };
        let proportional = heading_after(0.0);
        assert!((proportional + 0.02).abs() < 0.002, "{}", proportional.to_degrees());
        let with_integral = heading_after(10.0);
        assert!(
            with_integral.abs() < 0.1 * proportional.abs(),
            "{}",
            with_integral.to_degrees()
        );
    }

    #[test]
    fn on_fewer_legs_the_heading_is_not_corrected_unless_asked() {
        let five = std::array::from_fn(|i| i != Leg::L2.index());
        for on_fewer_legs in [false, true] {
            let params = GaitParams {
                heading_on_fewer_legs: on_fewer_legs,
                ..GaitParams::default()
            };
            let mut w = Walker::new(params.clone(), &BodyGeometry::default());
            w.set_turn(Some(0.1));
            w.tick(0.0, &all(true));
            assert!(w.heading_correction() > 0.0, "six legs: corrected");
            w.gait = Gait::for_legs(five, &params, &w.neutral).expect("a gait on five legs");
            assert_eq!(w.heading_correction() > 0.0, on_fewer_legs, "five legs");
        }
    }

    #[test]
    fn a_foot_still_landing_finds_its_hole_while_another_foot_of_its_tripod_is_re_placed() {
        // Walking on flat ground; at one touch-down of L1's tripod, R2 steps in a hole at once
        // (its re-placement holds the clock) and L1 finds no ground, its step-in-hole sensor
        // firing a few frames after R2's re-placement began.
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let (l1, r2) = (Leg::L1.index(), Leg::R2.index());
        let mut obs = all(true);
        let mut cmds = w.tick(0.0, &obs);
        let mut t = DT;
        let landing = |c: &LegCommand| phase(c) == StepPhase::StepDown;
        let mut l1_stepped_down = false;
        let mut r2_re_placed_from: Option<f64> = None;
        let mut found_while_r2_re_placed = None;
        while t < 8.0 && found_while_r2_re_placed.is_none() {
            l1_stepped_down |= t > 3.0 && landing(&cmds[l1]);
            obs = all(true);
            if l1_stepped_down {
                for i in [l1, r2] {
                    if landing(&cmds[i]) && w.footholds.replacing[i].is_none() {
                        obs[i].ground_contact = false;
                        obs[i].step_in_hole = i == r2 || r2_re_placed_from.is_some_and(|r| t - r > 0.05);
                    }
                }
            }
            cmds = w.tick(t, &obs);
            if w.footholds.replacing[r2].is_some() {
                r2_re_placed_from.get_or_insert(t);
            }
            if w.findings().contains(&(Finding::Hole, Leg::L1)) {
                found_while_r2_re_placed = Some(w.footholds.replacing[r2].is_some());
            }
            t += DT;
        }
        assert!(l1_stepped_down, "L1 stepped down");
        assert_eq!(
            found_while_r2_re_placed,
            Some(true),
            "L1's hole is found while R2 is still being re-placed"
        );
    }
}
