//! Re-placement: a foot that stepped in a hole, is perched on an edge or slipped is lifted and
//! put down at the next foothold offset while the others wait; footholds are chosen clear of the
//! holes already found; both front legs in holes close together, or no foothold left, mean a
//! cliff.

use ipc_types::msg::LegCommand;
use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};

use crate::known_holes::{KnownHoles, Stepper};

use super::support::margin_of_feet;
use super::{LegObservation, Walker};

/// A foot being re-placed after a hole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Replacement {
    /// Index into the foothold offsets tried (or `None` when stepping back from a cliff).
    pub(super) attempt: Option<usize>,
    /// When the leg was first commanded into step-down (s); `None` while it is still lifting
    /// or swinging.
    pub(super) step_down_s: Option<f64>,
    pub(super) foothold_dx: f32,
    pub(super) started_s: f64,
    /// It began with a supporting foot that slipped.
    pub(super) slipped: bool,
    /// A step taken again from where the foot stood ([`Walker::step_again_at_end_of_reach`]),
    /// not a re-placement: a hole it finds counts as a step's.
    pub(super) steps_again: bool,
}

/// Feet being re-placed, and where each foot may step.
#[derive(Debug, Clone)]
pub(super) struct Footholds {
    pub(super) replacing: [Option<Replacement>; LEG_COUNT],
    /// Where each foot should step back to if the ground ahead is gone: a known-safe foothold,
    /// as a fore-aft offset from its neutral place in the body frame (m).
    pub(super) safe_dx: [f32; LEG_COUNT],
    /// Per leg: when it last stepped in a hole, and the foothold attempt that followed.
    pub(super) last_attempt: [Option<(f64, usize)>; LEG_COUNT],
    /// Per leg: every finding of its chain of attempts so far was a perch (the foot found
    /// ground each time).
    pub(super) perches_only: [bool; LEG_COUNT],
    /// Per leg: its foot is down where a re-placement put it, and is not checked again.
    pub(super) touch_down_accepted: [bool; LEG_COUNT],
    /// Where the feet found holes, on the ground.
    pub(super) known_holes: KnownHoles,
    /// Per leg: the foothold offset of its current step, clear of the known holes (m).
    pub(super) foothold_dx: [f32; LEG_COUNT],
}

impl Footholds {
    pub(super) fn new() -> Self {
        Footholds {
            replacing: [None; LEG_COUNT],
            safe_dx: [0.0; LEG_COUNT],
            last_attempt: [None; LEG_COUNT],
            perches_only: [false; LEG_COUNT],
            touch_down_accepted: [false; LEG_COUNT],
            known_holes: KnownHoles::default(),
            foothold_dx: [0.0; LEG_COUNT],
        }
    }
}

impl Walker {
    pub(super) fn replacement_command(&self, i: usize, r: &Replacement, now_s: f64) -> LegCommand {
        let (phase, progress) = self.step_at(now_s - r.started_s);
        LegCommand {
            phase: phase as u8,
            progress,
            foothold_dx: r.foothold_dx,
            stride: self.leg_stride(i),
            side_stride: self.side_stride,
            ..Default::default()
        }
    }

    /// The foothold offset for the step leg `i` begins now: where its foot lands is predicted
    /// from where it stands, the stride, and the body's travel over the swing; if that is near
    /// a known hole, the re-placement offset that keeps it farthest away, of those that keep the
    /// gait's static stability margin ([`Walker::steps_keeping_the_margin`]).
    pub(super) fn foothold_clear_of_holes(&self, i: usize, leg: &LegObservation) -> f32 {
        if self.footholds.known_holes.is_empty() {
            return 0.0;
        }
        let p = &self.params;
        let offsets = self.steps_keeping_the_margin(i);
        let stride = self.leg_stride(i);
        let swing_over_stance = self.gait.swing_fraction() / self.gait.duty_factor;
        let travel = self.walking_stride() * swing_over_stance;
        let pose = self.odometry.pose();
        // A side step lands the foot a whole side stride from where it lifts (half of it each
        // side of its place), and the body travels sideways over the swing too.
        let side = leg.foot[1] + self.side_stride * (1.0 + swing_over_stance);
        // Where the leg-proc puts the step down: with the gait's shift of the feet too (on fewer
        // legs the body stands elsewhere over them).
        let landing = |dx: f32| {
            let target_dx = p.step_landing_dx(stride, dx, self.foot_shift[0]);
            pose.to_ground([leg.foot[0] + target_dx - leg.foot_dx + travel, side])
        };
        self.footholds
            .known_holes
            .foothold_offset(self.stepper(i), p.known_hole_keep_out_m, &offsets, landing)
    }

    /// The re-placement offsets of leg `i`'s foothold whose stance keeps the gait's static
    /// stability margin (`gait.min_stability_margin_m`), or, if none does, the one that keeps the
    /// most. With a rear leg lost, the other rear foot stepping long past a hole moved the back
    /// of the support polygon forward by as much, and the body tipped over the lost corner when
    /// the middle legs lifted. On six legs every offset is taken: a middle or rear foot stepping
    /// long leaves the tripod 9 mm, and the walk holds on it (keeping 12 mm there, by stepping
    /// short, made more falls at the holes).
    pub(super) fn steps_keeping_the_margin(&self, i: usize) -> Vec<f32> {
        let p = &self.params;
        if self.gait.on_every_leg() {
            return p.replace_offsets_m.clone();
        }
        let scored: Vec<(f32, f32)> = p
            .replace_offsets_m
            .iter()
            .map(|&dx| {
                (
                    dx,
                    self.gait
                        .stability_margin_stepping(&self.neutral, i, dx, p.max_foot_dx_m),
                )
            })
            .collect();
        let keeping: Vec<f32> = scored
            .iter()
            .filter(|(_, margin)| *margin >= p.min_stability_margin_m)
            .map(|(dx, _)| *dx)
            .collect();
        if !keeping.is_empty() {
            return keeping;
        }
        scored
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(dx, _)| *dx)
            .into_iter()
            .collect()
    }

    /// Leg `i`'s safe spot as a foothold offset: ground it has stood on.
    pub(super) fn safe_foothold(&self, i: usize) -> f32 {
        (self.footholds.safe_dx[i] - 0.5 * self.params.stride_m).max(-self.params.max_foot_dx_m)
    }

    /// Keeps the place of leg `i`'s foot, which found the ground gone, among the known holes.
    pub(super) fn remember_hole(&mut self, i: usize, legs: &[LegObservation; LEG_COUNT]) {
        let foot = legs[i].foot;
        let place = self.odometry.pose().to_ground([foot[0], foot[1]]);
        self.footholds.known_holes.remember(place, Leg::ALL[i].is_front());
    }

    /// Leg `i` as the known holes judge its footholds.
    pub(super) fn stepper(&self, i: usize) -> Stepper {
        let heading = self.odometry.pose().heading;
        Stepper {
            front: Leg::ALL[i].is_front(),
            heading: [heading.cos(), heading.sin()],
        }
    }

    pub(super) fn start_replacement(&mut self, i: usize, now_s: f64, attempt: Option<usize>) {
        let safe = self.safe_foothold(i);
        let foothold_dx = match attempt {
            // A front foot that finds a hole goes back to ground it has stood on: the hole may be
            // the edge of a cliff, whose rim must not carry it.
            Some(0) if Leg::ALL[i].is_front() => safe,
            Some(a) => self.params.replace_offsets_m[a],
            None => safe,
        };
        self.replace_at(i, now_s, attempt, foothold_dx);
    }

    /// The foothold offset that puts leg `i`'s foot down where it stands (`leg`): footholds are
    /// offsets from half a stride ahead of its neutral place.
    pub(super) fn foothold_where_it_stands(&self, i: usize, leg: &LegObservation) -> f32 {
        leg.foot_dx - 0.5 * self.leg_stride(i)
    }

    /// Re-places leg `i`'s foot at `foothold_dx` (offset from its forward foothold).
    pub(super) fn replace_at(&mut self, i: usize, now_s: f64, attempt: Option<usize>, foothold_dx: f32) {
        self.landing_late[i] = None;
        self.footholds.replacing[i] = Some(Replacement {
            attempt,
            foothold_dx,
            started_s: now_s,
            step_down_s: None,
            slipped: false,
            steps_again: false,
        });
    }

    /// A leg stepped in a hole at `now_s`.
    pub(super) fn on_hole(&mut self, i: usize, now_s: f64, finding: Finding) {
        let leg = Leg::ALL[i];
        self.findings.push((finding, leg));
        // A foot that finds a hole again soon after being re-placed goes on to the next foothold.
        let window = self.cliff_window_s();
        let recent = self.footholds.last_attempt[i]
            .filter(|(t, _)| now_s - t <= window)
            .map(|(_, a)| a);
        let next = match self.footholds.replacing[i] {
            // Backing off from a cliff, a foot goes only backwards: to ground it has stood on.
            _ if self.state == WalkState::BackingOff => None,
            Some(Replacement { steps_again: true, .. }) | None => Some(recent.map_or(0, |a| a + 1)),
            Some(Replacement { attempt: Some(a), .. }) => Some(a + 1),
            Some(Replacement { attempt: None, .. }) => None,
        };
        let perch = finding == Finding::Perch;
        if let Some(a) = next {
            self.footholds.last_attempt[i] = Some((now_s, a));
            let chain = &mut self.footholds.perches_only[i];
            *chain = perch && (a == 0 || *chain);
        }
        if leg.is_front() && self.cliff.retreat_until.is_none() && !self.only_front_leg(i) {
            // Repeated holes at the front, on either side, mean the ground ahead is gone. (With
            // one front leg left, its repeats are the two rims of one hole as often: it tries its
            // footholds, and runs out of them at a cliff.) On six legs two perches are not
            // enough: each foot found ground there, and at twice the default noise two false
            // perches of one front foot fall within the window now and then; one of the two
            // must have found no ground or slipped. (On fewer legs the walk stops there as
            // before: walking on from two perches there made more falls than false cliffs saved.)
            let previous = self.cliff.front_hole_s.replace(now_s);
            let previous_perch = std::mem::replace(&mut self.cliff.front_hole_perch, perch);
            self.cliff.front_hole_leg = Some(i);
            let two_perches = perch && previous_perch && self.gait.on_every_leg();
            if previous.is_some_and(|t| now_s - t <= window) && !two_perches {
                return self.stop_at_cliff(i, now_s);
            }
        }
        // Only the front legs meet ground nobody has stood on: a middle or rear foot that has
        // tried every foothold starts again from the first.
        // A front foot that found ground at every attempt, perched each time, has not run out of
        // footholds on six legs: at twice the default noise three false perches of one front
        // foot come a step cycle apart now and then. One of them must have found no ground or
        // slipped; it starts again from the first.
        let offsets = self.params.replace_offsets_m.len();
        let perched_through = self.footholds.perches_only[i] && self.gait.on_every_leg();
        let next = match next {
            Some(a) if a >= offsets && (!leg.is_front() || self.cliff.retreat_until.is_some() || perched_through) => {
                Some(a % offsets)
            }
            other => other,
        };
        match next {
            Some(0) if self.front_corner_alone(i) => self.step_back_from_hole(i, now_s),
            Some(a) if a < offsets => {
                self.hole_replacements += 1;
                tracing::info!(leg = %leg, attempt = a, sim_s = now_s, "stepped in a hole: re-placing the foot");
                self.start_replacement(i, now_s, Some(a));
            }
            Some(_) => self.stop_at_cliff(i, now_s),
            // Stepping back from a cliff found a hole too: keep trying the same safe spot.
            None => self.start_replacement(i, now_s, None),
        }
    }

    /// Leg `i`'s swing has just ended: if its foot rose less than `gait.min_swing_rise_m` above
    /// where its step began, having risen more in a swing before (its shoulder's actuator may be
    /// lost: the joint still reads true, but does not lift), the foot steps again at the same
    /// foothold while the clock holds and every other foot stands, instead of being put down to
    /// carry the body, and its leg's network judges its shoulder through another swing. (A
    /// re-placement's own swing is not judged.)
    pub(super) fn step_again_if_not_lifted(&mut self, i: usize, now_s: f64, leg: &LegObservation) {
        let Some(from) = self.lift_from_z[i].take() else { return };
        let rise = leg.foot[2] - from;
        let lifted_before = self.lifted_before[i];
        self.lifted_before[i] |= rise >= self.params.min_swing_rise_m;
        if rise < self.params.min_swing_rise_m
            && lifted_before
            && self.footholds.replacing[i].is_none()
            && self.state == WalkState::Walking
        {
            tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, rise_mm = rise * 1e3, "the foot did not lift in its swing: it steps again while the others stand");
            self.replace_at(i, now_s, None, self.footholds.foothold_dx[i]);
        }
    }

    /// A front foot put down by a re-placement at the back of its reach, with more than
    /// `gait.end_of_reach_stance_m` of its stance still to go, steps again once it stands within
    /// `gait.end_of_reach_margin_m` of it: to the foothold a step from there takes, while the
    /// clock holds and every other foot stands, if those feet keep the lift margin
    /// (`gait.min_lift_margin_m`). The leg-proc holds a foot at its reach, and the body moving on
    /// drags it along for the rest of its stance: on five legs, a front foot re-placed at ground
    /// it stood on, behind an edge it had found, was dragged back over it, and the body tipped
    /// after it. Stepping again, it finds the edge once more while the others stand, and that is
    /// the cliff. A foot that found a hole in the last `gait.cliff_window_cycles` steps to the
    /// re-placement offset farthest forward, beyond where it found it, since short of there is
    /// where an edge may be (the foothold farthest from the hole put it down on the cliff's rim,
    /// a few millimetres past the edge, and it slid off as the body backed away). (The only
    /// front foot left is not stepped again: it finds the two rims of a hole as often as an edge,
    /// and stepping it again made more falls. Stepping the middle and rear feet too was no
    /// better.)
    pub(super) fn step_again_at_end_of_reach(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        let p = &self.params;
        let quiet = self.state == WalkState::Walking
            && !self.holding_for_change()
            && !self.standing_safe
            && !self.a_leg_leaves_the_walk()
            && self.footholds.replacing.iter().all(Option::is_none)
            && self.support.catching.iter().all(Option::is_none)
            && self.landing_late.iter().all(Option::is_none);
        if !quiet {
            return;
        }
        let at_end = (0..LEG_COUNT).find(|&i| {
            let (phase, progress) = self.nominal(i);
            let to_go = (1.0 - progress).max(0.0) * self.leg_stride(i);
            Leg::ALL[i].is_front()
                && !self.only_front_leg(i)
                && self.gait.usable[i]
                && self.footholds.touch_down_accepted[i]
                && phase == StepPhase::Stance
                && self.supports(i, legs)
                && legs[i].foot_dx <= -p.max_foot_dx_m + p.end_of_reach_margin_m
                && to_go > p.end_of_reach_stance_m
        });
        // (Only if the feet that stay down carry the body with the lift margin: a step out of the
        // gait's time may leave a corner without a foot.)
        let at_end = at_end.filter(|&i| {
            let staying = (0..LEG_COUNT).filter(|&j| j != i && self.gait.usable[j] && self.supports(j, legs));
            margin_of_feet(legs, staying) >= p.min_lift_margin_m
        });
        if let Some(i) = at_end {
            let foothold = if self.front_hole_lately(now_s) == Some(i) {
                p.forward_replace_offset_m()
            } else {
                self.foothold_clear_of_holes(i, &legs[i])
            };
            tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, foot_dx = legs[i].foot_dx, "the foot is at the back of its reach: it steps again while the others stand");
            self.replace_at(i, now_s, None, foothold);
            if let Some(step) = &mut self.footholds.replacing[i] {
                step.steps_again = true;
            }
        }
    }

    /// Feet being re-placed: done once down with contact (and not perched), or on to the next
    /// foothold if the foot stepped in a hole again or found nothing by its step-down timeout.
    pub(super) fn check_replacements(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        for i in 0..LEG_COUNT {
            let Some(step_down_s) = self.footholds.replacing[i].and_then(|r| r.step_down_s) else {
                continue;
            };
            let caught = now_s - step_down_s > self.params.step_down_timeout_s as f64;
            if legs[i].contact() && self.perched(i, legs) {
                tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "re-placed foot is perched on an edge");
                self.on_hole(i, now_s, Finding::Perch);
            } else if legs[i].contact() {
                self.footholds.replacing[i] = None;
                self.footholds.touch_down_accepted[i] = true;
            } else if legs[i].step_in_hole || caught {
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
    fn a_foot_caught_without_contact_or_hole_is_re_placed_after_the_step_down_timeout() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = all(true);
        obs[Leg::R2.index()].ground_contact = false;
        let mut t = 0.0;
        while t < 1.0 + params.step_down_timeout_s as f64 + 0.1 {
            w.tick(t, &obs);
            t += DT;
        }
        assert_eq!(w.hole_replacements, 1);
        assert_ne!(w.state(), WalkState::StoppedAtCliff);
    }

    #[test]
    fn a_foot_in_a_hole_is_re_placed_at_the_next_foothold() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut t = 0.0;
        let mut obs = all(true);
        let mut replaced_dx = None;
        while t < 3.0 {
            let cmds = w.tick(t, &obs);
            let l2 = cmds[Leg::L2.index()];
            // L2 finds a hole on its first step-down, and ground at the re-placed foothold.
            obs[Leg::L2.index()].ground_contact = !(phase(&l2) == StepPhase::StepDown && l2.foothold_dx == 0.0);
            obs[Leg::L2.index()].step_in_hole = !obs[Leg::L2.index()].ground_contact;
            if l2.foothold_dx != 0.0 && replaced_dx.is_none() {
                replaced_dx = Some(l2.foothold_dx);
            }
            t += DT;
        }
        assert_eq!(replaced_dx, Some(GaitParams::default().replace_offsets_m[0]));
        assert!(w.hole_replacements >= 1);
        assert_ne!(w.state(), WalkState::StoppedAtCliff);
        assert!(w.step_cycles >= 1);
    }

    /// Six legs walking on flat ground, every sensed foot rising by the swing's height in its
    /// swing but R3's, which rises by `r3_rise` (m) from its second swing on. Returns the time R3
    /// began to step again (if it did) and how far the step-cycle clock went while it did.
    fn walk_with_r3_rising(r3_rise: f32) -> (Option<f64>, f64) {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let stance: [f32; LEG_COUNT] = std::array::from_fn(|i| obs[i].foot[2]);
        let r3 = Leg::R3.index();
        let (mut t, mut again, mut clock_went, mut r3_swings) = (0.0, None, 0.0, 0);
        while t < 3.0 {
            let (clock, stepping_again) = (w.cycle_clock(), w.footholds.replacing[r3].is_some());
            let cmds = w.tick(t, &obs);
            if stepping_again {
                clock_went += w.cycle_clock() - clock;
            } else if again.is_none() && w.footholds.replacing[r3].is_some() {
                again = Some(t);
            }
            if phase(&cmds[r3]) == StepPhase::Lift && obs[r3].ground_contact {
                r3_swings += 1;
            }
            for (i, c) in cmds.iter().enumerate() {
                let up = matches!(phase(c), StepPhase::Lift | StepPhase::Swing);
                let rise = if i == r3 && r3_swings > 1 {
                    r3_rise
                } else {
                    params.swing_end_height_m
                };
                obs[i].foot[2] = stance[i] + if up { rise } else { 0.0 };
                obs[i].ground_contact = !up;
            }
            t += DT;
        }
        (again, clock_went)
    }

    #[test]
    fn a_foot_that_did_not_lift_in_its_swing_steps_again_while_the_others_stand() {
        let (again, clock_went) = walk_with_r3_rising(0.005);
        assert!(
            again.is_some(),
            "R3 rose 5 mm in its swing and was put down to carry the body"
        );
        // (A step again lasts a swing, a third of a cycle; the clock moves only on the tick each
        // ends.)
        assert!(
            clock_went < 0.02,
            "the clock ran on while R3 stepped again: {clock_went} cycles"
        );
        let (again, _) = walk_with_r3_rising(GaitParams::default().swing_end_height_m);
        assert_eq!(again, None, "R3 lifted and stepped again all the same");
    }

    #[test]
    fn with_a_rear_leg_lost_the_other_rear_foot_steps_short_of_a_known_hole_never_long() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let (l3, l1) = (Leg::L3.index(), Leg::L1.index());
        assert_eq!(
            w.steps_keeping_the_margin(l3),
            params.replace_offsets_m,
            "six legs: either way"
        );
        walk_on_five_legs(&mut w, Leg::R3);
        let short: Vec<f32> = params
            .replace_offsets_m
            .iter()
            .copied()
            .filter(|dx| *dx < 0.0)
            .collect();
        assert_eq!(w.steps_keeping_the_margin(l3), short);
        assert_eq!(
            w.steps_keeping_the_margin(l1),
            params.replace_offsets_m,
            "a front foot: either way"
        );
    }

    #[test]
    fn on_five_legs_a_step_is_judged_against_the_known_holes_where_the_shifted_gait_puts_the_foot() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        walk_on_five_legs(&mut w, Leg::R3);
        w.foot_shift = w.gait.foot_shift_m;
        let shift = w.foot_shift[0];
        assert!(shift.abs() > 0.02, "the five-legged gait shifts the feet ({shift} m)");
        let l2 = Leg::L2.index();
        let mut obs = standing_on_flat_ground()[l2];
        let neutral = obs.foot[0];
        // L2 about to step from the back of its stance, as the leg-proc holds it on this gait.
        obs.foot[0] = neutral + shift - 0.5 * params.stride_m;
        obs.foot_dx = obs.foot[0] - neutral;
        // Where the leg-proc puts the step down, with the body's travel over the swing; a hole
        // found 1 cm behind that is in the way.
        let travel = w.walking_stride() * w.gait.swing_fraction() / w.gait.duty_factor;
        let landing = neutral + params.step_landing_dx(w.leg_stride(l2), 0.0, shift) + travel;
        let hole = w.odometry.pose().to_ground([landing - 0.01, obs.foot[1]]);
        w.footholds.known_holes.remember(hole, false);
        let dx = w.foothold_clear_of_holes(l2, &obs);
        assert!(dx != 0.0, "the step goes clear of the hole");
    }

    #[test]
    fn a_foot_bound_for_a_place_where_a_hole_was_found_steps_clear_of_it() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l2 = Leg::L2.index();
        let neutral = obs[l2].foot;
        // Where L2's usual foothold is on the ground at the end of its next swing: half a stride
        // ahead of its neutral place, and the body's travel over the swing further.
        let travel = params.stride_m * w.gait().swing_fraction() / w.gait().duty_factor;
        let usual = [neutral[0] + 0.5 * params.stride_m + travel, neutral[1], neutral[2]];
        let mut t = 0.0;
        let mut found_hole = false;
        let mut next_step_dx = Vec::new();
        while t < 4.0 {
            let cmds = w.tick(t, &obs);
            let c = cmds[l2];
            // L2's first step-down finds a hole at its usual foothold (the odometry does not move:
            // the feet stand still in the body frame); its re-placement finds ground.
            let in_hole = !found_hole && phase(&c) == StepPhase::StepDown && c.foothold_dx == 0.0;
            found_hole |= w.findings().iter().any(|f| f.1 == Leg::L2);
            obs[l2].ground_contact = !in_hole;
            obs[l2].step_in_hole = in_hole;
            obs[l2].foot = if in_hole { usual } else { neutral };
            if found_hole && w.footholds.replacing[l2].is_none() && phase(&c) == StepPhase::Swing {
                next_step_dx.push(c.foothold_dx);
            }
            t += DT;
        }
        assert!(found_hole);
        let dx = *next_step_dx.first().expect("L2 steps again after its re-placement");
        assert!(
            dx.abs() >= params.replace_offsets_m[0].abs() - 1e-6,
            "foothold offset {dx}"
        );
    }

    /// The walker walks on flat ground on five legs once R3 is out of use, each sensed foot's
    /// fore-aft place following its commands as the leg-proc puts it (each swing takes it to its
    /// step's landing place, the stance back, held at the back of its reach; the gait's shift
    /// moves the feet, not the body's centre). If `hole`, L1's first step-down after 8 s finds
    /// a hole, and it is re-placed. Returns the legs that stepped again, the step cycles the
    /// clock ran while one did, how far the body dragged feet held at the back of their reach
    /// over the run (m), and the foothold offset of each step again.
    fn five_legs_l1_re_placed_after_a_hole(hole: bool) -> (Vec<Leg>, f64, f32, Vec<f32>) {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let neutral: [[f32; 3]; LEG_COUNT] = std::array::from_fn(|i| obs[i].foot);
        let k = Leg::L1.index();
        let (mut t, mut hole_found, mut stepped_again, mut clock_went, mut dragged) =
            (0.0, false, Vec::new(), 0.0, 0.0);
        let mut step_again_dx = Vec::new();
        let mut last_progress = [None::<f32>; LEG_COUNT];
        while t < 12.0 {
            take_out_of_use_after_4_s(&mut w, t, Leg::R3);
            obs[Leg::R3.index()].alive = false;
            let clock = w.cycle_clock();
            let cmds = w.tick(t, &obs);
            for (i, r) in w.footholds.replacing.iter().enumerate() {
                if let Some(r) = r.filter(|r| r.steps_again) {
                    if !stepped_again.contains(&Leg::ALL[i]) {
                        stepped_again.push(Leg::ALL[i]);
                        step_again_dx.push(r.foothold_dx);
                    }
                    clock_went += w.cycle_clock() - clock;
                }
            }
            hole_found |= w.findings().iter().any(|f| f.1 == Leg::L1);
            for (i, c) in cmds.iter().enumerate() {
                let down = matches!(phase(c), StepPhase::StepDown | StepPhase::Stance);
                let in_hole = hole && i == k && t > 8.0 && !hole_found && phase(c) == StepPhase::StepDown;
                obs[i].ground_contact = down && !in_hole;
                obs[i].step_in_hole = in_hole;
                if phase(c) == StepPhase::Stance {
                    let step = c.stride * (c.progress - last_progress[i].unwrap_or(c.progress)).max(0.0);
                    let dx = obs[i].foot_dx - step;
                    dragged += (-params.max_foot_dx_m - dx).max(0.0);
                    obs[i].foot_dx = dx.max(-params.max_foot_dx_m);
                    last_progress[i] = Some(c.progress);
                } else if phase(c) != StepPhase::StepDown {
                    obs[i].foot_dx = params.step_landing_dx(c.stride, c.foothold_dx, c.foot_shift_m[0]);
                    last_progress[i] = None;
                }
                obs[i].foot[0] = neutral[i][0] + obs[i].foot_dx;
                obs[i].foot[1] = neutral[i][1] + c.foot_shift_m[1];
            }
            t += DT;
        }
        assert_eq!(hole_found, hole, "L1 found the hole");
        (stepped_again, clock_went, dragged, step_again_dx)
    }

    #[test]
    fn a_front_foot_re_placed_at_the_back_of_its_reach_steps_again_while_the_others_stand_not_dragged() {
        // R3 lost, the gait shifts every foot back: L1's safe spot after a hole, ground it stood
        // on, is at the back of its reach, with most of its stance still to go.
        let (stepped_again, clock_went, dragged, step_again_dx) = five_legs_l1_re_placed_after_a_hole(true);
        assert_eq!(
            stepped_again,
            [Leg::L1],
            "L1 stands at the back of its reach, and steps again"
        );
        // Beyond where it found the hole: short of there is where the edge of a cliff may be.
        assert_eq!(step_again_dx, [GaitParams::default().forward_replace_offset_m()]);
        assert!(
            clock_went < 0.02,
            "the clock ran on while L1 stepped again: {clock_went} cycles"
        );
        assert!(dragged < 0.005, "feet dragged {:.1} mm in all", dragged * 1e3);
        // The gait's own stances end at the back of the reach: no foot steps again for that.
        let (stepped_again, _, _, _) = five_legs_l1_re_placed_after_a_hole(false);
        assert_eq!(stepped_again, [], "feet stepped again without a hole");
    }
}
