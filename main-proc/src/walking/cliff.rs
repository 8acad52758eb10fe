//! The cliff (paper §8.2): the front foot that found it is held up, the other five sweep the
//! body back over their planted feet, the held foot is put down as far back as it reaches, the
//! robot walks backwards a few step cycles, and the walk stops. A front foot with no middle leg
//! beside it (five legs) is not held up, for nothing else carries its corner: it goes down at once
//! as far back as it reaches, and the weight shift follows. Such a foot that finds a hole backs
//! the body off the same way, and then the walk goes on.

use ipc_types::msg::LegCommand;
use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};

use super::support::margin_of_feet;
use super::{LegObservation, Walker};

/// The body moving back over planted feet, away from a cliff.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WeightShift {
    pub(super) started_s: f64,
    /// Each leg's stance progress when the shift began.
    pub(super) from_progress: [f32; LEG_COUNT],
    /// The shift is over and the held foot is being put down.
    pub(super) done: bool,
}

/// What the walk knows of a cliff ahead.
#[derive(Debug, Clone, Default)]
pub(super) struct Cliff {
    /// When a front leg (L1 or R1) last stepped in a hole, and which.
    pub(super) front_hole_s: Option<f64>,
    pub(super) front_hole_leg: Option<usize>,
    /// That finding was a perch (the foot found ground, lower than usual), not a step into a
    /// hole or a slip.
    pub(super) front_hole_perch: bool,
    /// Backing off from a cliff: the front leg held up, and the weight shift once every other
    /// foot is down.
    pub(super) held_up: Option<usize>,
    pub(super) shift: Option<WeightShift>,
    /// Walking backwards from a cliff until the step-cycle clock reaches this value.
    pub(super) retreat_until: Option<f64>,
    /// The step cycles of a retreat that a gait change cut short: walked once the new gait walks.
    pub(super) retreat_left: Option<f64>,
    /// Backing off from one front foot's hole, not a cliff: once the held foot is down, the walk
    /// goes on ([`Walker::step_back_from_hole`]).
    pub(super) walk_on: bool,
}

impl Walker {
    /// The cliff window (s, `gait.cliff_window_cycles` step cycles): front holes found within it
    /// of each other make a cliff, and a foot that finds a hole again within it goes on to its
    /// next foothold.
    pub(super) fn cliff_window_s(&self) -> f64 {
        self.params.cliff_window_cycles as f64 * self.gait.cycle_s as f64
    }

    /// The front leg that stepped in a hole within the cliff window before `now_s`, if any.
    pub(super) fn front_hole_lately(&self, now_s: f64) -> Option<usize> {
        let window = self.cliff_window_s();
        self.cliff
            .front_hole_leg
            .filter(|_| self.cliff.front_hole_s.is_some_and(|t| now_s - t <= window))
    }

    /// A cliff ahead: hold the front leg up and back off; once stopped, a foot that finds no
    /// ground where it can reach stays up.
    pub(super) fn stop_at_cliff(&mut self, i: usize, now_s: f64) {
        self.footholds.replacing[i] = None;
        self.landing_late = [None; LEG_COUNT];
        if std::mem::take(&mut self.cliff.walk_on) {
            tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "the other front foot finds no ground either: a cliff");
            self.findings.push((Finding::Cliff, Leg::ALL[i]));
        }
        match self.state {
            WalkState::BackingOff | WalkState::StoppedAtCliff if self.cliff.held_up.is_some_and(|h| h != i) => {
                // The other front foot too: it goes as far back as it reaches.
                self.start_replacement(i, now_s, None);
            }
            WalkState::StoppedAtCliff => {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "no ground within reach: the foot stays up");
                self.cliff.held_up = Some(i);
            }
            _ => {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "cliff ahead: backing off from the edge");
                self.findings.push((Finding::Cliff, Leg::ALL[i]));
                self.hold_up_and_back_off(i, now_s);
            }
        }
    }

    /// Front foot `i`, which found no ground, is held up and the robot backs off from the edge.
    /// With no middle leg beside it, or with the other front foot not down (being re-placed after
    /// it slipped off the edge, or caught and still landing), nothing else carries its corner, or
    /// the front: held up, it would leave the body to tip over the edge while the others come
    /// down for the weight shift. So it goes down at once, as far back as it reaches (ground it
    /// stood on), and the weight shift follows once it is down.
    fn hold_up_and_back_off(&mut self, i: usize, now_s: f64) {
        self.landing_late = [None; LEG_COUNT];
        self.state = WalkState::BackingOff;
        if self.front_corner_alone(i) || self.other_front_foot_up(i) {
            self.replace_at(i, now_s, None, self.farthest_back_dx());
        } else {
            self.footholds.replacing[i] = None;
            self.cliff.held_up = Some(i);
        }
    }

    /// The foothold as far back as a leg reaches (from its neutral place, m).
    fn farthest_back_dx(&self) -> f32 {
        -self.params.max_foot_dx_m - 0.5 * self.params.stride_m
    }

    /// Front leg `i` found a hole with the middle leg of its side out of the walk: nothing
    /// beside it carries that front corner, and its own safe spot, at the back of its reach, may
    /// still be on the rim of what it found. So the body backs off as from a cliff (the foot held
    /// up, the weight shifted back, the foot put down as far back as it reaches), and then the
    /// walk goes on; the other front foot finding no ground meanwhile makes it a cliff.
    pub(super) fn step_back_from_hole(&mut self, i: usize, now_s: f64) {
        tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "front foot in a hole with no middle leg beside it: backing off before the walk goes on");
        self.hold_up_and_back_off(i, now_s);
        self.cliff.walk_on = true;
    }

    /// On fewer than six legs, soon after a front foot found a hole (within the cliff window):
    /// true if the legs about to lift would leave the body's centre less than
    /// `gait.min_lift_margin_m` inside the support polygon of the sensed feet that stay down.
    /// The gait keeps its margin at the feet's nominal places; a front foot re-placed behind a
    /// hole stands elsewhere, and the polygon it leaves may be too narrow to carry the body while
    /// two legs are up.
    pub(super) fn lift_unsafe_near_front_hole(&self, now_s: f64, dc: f64, legs: &[LegObservation; LEG_COUNT]) -> bool {
        // (A front leg left alone, the other lost, finds holes on one track, and they make no
        // cliff; one found before the gait changed to it is of the same track.)
        let near_front_hole = self.front_hole_lately(now_s).is_some_and(|k| !self.only_front_leg(k));
        // (A gait planned close to the lift margin, with a rear leg lost, leaves nothing to tell a
        // polygon narrowed by a re-placed foot from its own.)
        let judged =
            !self.gait.on_every_leg() && self.gait.stability_margin_m >= self.params.lift_check_min_planned_margin_m;
        if !judged || !near_front_hole {
            return false;
        }
        let lifting: [bool; LEG_COUNT] = std::array::from_fn(|j| self.lifts_now(j, dc));
        if !lifting.contains(&true) {
            return false;
        }
        let staying =
            (0..LEG_COUNT).filter(|&j| !lifting[j] && legs[j].alive && self.gait.usable[j] && legs[j].ground_contact);
        // (Fewer than three of them with contact, a foot's contact chattering, say nothing of
        // where the body stands.)
        let margin = margin_of_feet(legs, staying);
        tracing::debug!(
            sim_s = now_s,
            margin_mm = margin * 1e3,
            "margin of the feet that stay down, near a front hole"
        );
        margin.is_finite() && margin < self.params.min_lift_margin_m
    }

    /// The ground ahead is gone ([`Walker::lift_unsafe_near_front_hole`]): no leg lifts, and the
    /// robot backs off as from a cliff with every foot down. The cliff is found by the front leg
    /// whose hole it was. Returns the leg that holds the clock.
    pub(super) fn back_off_before_unsafe_lift(&mut self, now_s: f64) -> Option<usize> {
        let k = self.cliff.front_hole_leg?;
        tracing::warn!(leg = %Leg::ALL[k], sim_s = now_s, "too little margin to lift so near a front hole: backing off from the edge");
        self.findings.push((Finding::Cliff, Leg::ALL[k]));
        self.landing_late = [None; LEG_COUNT];
        self.cliff.held_up = None;
        self.state = WalkState::BackingOff;
        Some(k)
    }

    /// True if front leg `i` is the only front leg in the walk (the other is lost).
    pub(super) fn only_front_leg(&self, i: usize) -> bool {
        self.front_neighbour_lost(i, Leg::R1, Leg::L1)
    }

    /// Leg `i` is a front leg whose side has lost its middle leg ([`Walker::step_back_from_hole`]).
    pub(super) fn front_corner_alone(&self, i: usize) -> bool {
        self.front_neighbour_lost(i, Leg::L2, Leg::R2)
    }

    /// Leg `i` is a front leg, and the other front foot does not carry the front: it is being
    /// re-placed, or caught and not yet down.
    fn other_front_foot_up(&self, i: usize) -> bool {
        let leg = Leg::ALL[i];
        let other = leg.mirrored().index();
        leg.is_front() && (self.footholds.replacing[other].is_some() || self.support.catching[other] == Some(false))
    }

    /// Leg `i` is a front leg, and its neighbour (`of_l1` for L1, `of_r1` for R1) is out of the
    /// walk.
    fn front_neighbour_lost(&self, i: usize, of_l1: Leg, of_r1: Leg) -> bool {
        let neighbour = match Leg::ALL[i] {
            Leg::L1 => of_l1,
            Leg::R1 => of_r1,
            _ => return false,
        };
        !self.in_walk(neighbour.index())
    }

    /// The command of a leg while the robot backs off from a cliff.
    pub(super) fn backing_off_command(&self, i: usize, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> LegCommand {
        if self.cliff.held_up == Some(i) {
            return LegCommand {
                phase: StepPhase::Lift as u8,
                progress: 1.0,
                stride: self.params.stride_m,
                ..Default::default()
            };
        }
        match &self.cliff.shift {
            Some(shift) => {
                let u = ((now_s - shift.started_s) / self.params.cliff_shift_s as f64).clamp(0.0, 1.0) as f32;
                LegCommand {
                    phase: StepPhase::Stance as u8,
                    progress: shift.from_progress[i] + u,
                    stride: -self.params.cliff_shift_m,
                    ..Default::default()
                }
            }
            // First every foot down: a foot in the air steps down where it is going.
            None if self.prev_phase[i] != StepPhase::Stance && !legs[i].ground_contact => LegCommand {
                phase: StepPhase::StepDown as u8,
                stride: self.params.stride_m,
                ..Default::default()
            },
            None => LegCommand {
                phase: StepPhase::Stance as u8,
                progress: self.last_progress[i],
                ..Default::default()
            },
        }
    }

    /// Backing off: starts the weight shift once every foot but the held one is down; once the
    /// shift is done, puts the held foot down, as far back as it reaches, and starts the retreat.
    pub(super) fn back_off(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        if self.cliff.retreat_until.is_some() {
            return;
        }
        let down = |i: usize| Some(i) == self.cliff.held_up || !legs[i].alive || legs[i].ground_contact;
        match self.cliff.shift {
            None if self.footholds.replacing.iter().all(Option::is_none) && (0..LEG_COUNT).all(down) => {
                self.cliff.shift = Some(WeightShift {
                    started_s: now_s,
                    from_progress: self.last_progress,
                    done: false,
                });
            }
            Some(s) if !s.done && now_s - s.started_s >= self.params.cliff_shift_s as f64 => {
                tracing::warn!(
                    sim_s = now_s,
                    "weight moved back from the cliff: the held foot goes down"
                );
                self.cliff.shift = Some(WeightShift { done: true, ..s });
                if let Some(h) = self.cliff.held_up.take() {
                    self.replace_at(h, now_s, None, self.farthest_back_dx());
                }
            }
            Some(s) if s.done && self.cliff.walk_on && self.footholds.replacing.iter().all(Option::is_none) => {
                tracing::info!(sim_s = now_s, "every foot down behind the hole: the walk goes on");
                self.cliff.shift = None;
                self.cliff.walk_on = false;
                self.state = WalkState::Walking;
                self.clock = self.next_touch_down(self.clock);
                // A front foot finding no ground again soon after is a cliff: the window counts
                // from here, not from the hole that started the step back.
                self.cliff.front_hole_s = Some(now_s);
                self.cliff.front_hole_perch = false;
            }
            Some(s) if s.done && self.footholds.replacing.iter().all(Option::is_none) => {
                tracing::warn!(sim_s = now_s, "every foot down: stepping back from the cliff");
                self.cliff.shift = None;
                self.step_back_for(self.params.cliff_retreat_cycles as f64);
            }
            _ => {}
        }
    }

    /// Walks backwards from the cliff for `cycles` step cycles. The gait restarts from a
    /// touch-down: on six legs where one tripod has just landed and the other is about to lift;
    /// on fewer, run backwards.
    fn step_back_for(&mut self, cycles: f64) {
        let touch_down = self.next_touch_down(self.clock);
        if (0..LEG_COUNT).all(|i| self.in_walk(i)) {
            self.clock = touch_down;
        } else {
            self.reverse_gait(touch_down);
        }
        self.cliff.retreat_until = Some(self.next_touch_down(self.clock + cycles));
    }

    /// The new gait walks after a change that cut a retreat from the cliff short: the rest of
    /// the retreat is walked on it. Cut short, the retreat may leave a front foot on the cliff's
    /// rim, where the edge's corner pushes a ball foot whose centre is past it outwards, and the
    /// standing robot slides towards the drop (seed 27 at twice the default noise: 8 cm in 76
    /// s, every foot with it).
    pub(super) fn resume_retreat(&mut self, now_s: f64) {
        let Some(left) = self.cliff.retreat_left.take() else {
            return;
        };
        if self.state != WalkState::StoppedAtCliff || self.standing_safe {
            return;
        }
        tracing::warn!(
            sim_s = now_s,
            cycles = left,
            "the new gait walks: stepping back from the cliff again"
        );
        self.state = WalkState::BackingOff;
        self.step_back_for(left);
    }

    /// The gait at step-cycle clock `at` (a touch-down), turned round for walking backwards: the
    /// legs take their turns in the opposite order, and each stands as far through its backward
    /// stance as it had left of its forward one. So the feet that landed last, the farthest
    /// forward (the more so after the weight shift), lift first, and no foot at its usual place
    /// is swept forward past its reach while it stands (the leg-proc holds a stance target within
    /// its reach, and a foot held there while the body moves on is a joint that does not follow
    /// its command: on five legs, a second leg lost at the cliff). Only on fewer than six legs:
    /// on six, feet re-placed at the back of their reach near the edge then swing forward first,
    /// onto the rim. A new gait epoch: each leg's stance goes on from where its foot stands.
    fn reverse_gait(&mut self, at: f64) {
        let s = self.gait.swing_fraction() as f64;
        for (offset, usable) in self.gait.phase_offset.iter_mut().zip(self.gait.usable) {
            if usable {
                *offset = (-*offset).rem_euclid(1.0);
            }
        }
        // Leg i stood at u = at - offset; now at clock - (-offset) = 1 + s - u (mod 1).
        self.clock = at + (1.0 + s - 2.0 * at).rem_euclid(1.0);
        self.gait_epoch = self.gait_epoch.wrapping_add(1);
    }

    /// Backing off from a cliff: before the weight shift every foot is put down, and one stepping
    /// down over the edge too finds a hole and is re-placed behind it; then the shift and the
    /// held foot ([`Walker::back_off`]).
    pub(super) fn check_cliff(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        if self.state != WalkState::BackingOff {
            return;
        }
        if self.cliff.shift.is_none() && self.cliff.retreat_until.is_none() {
            for i in 0..LEG_COUNT {
                let stepping_down = self.footholds.replacing[i].is_none()
                    && self.cliff.held_up != Some(i)
                    && self.prev_phase[i] == StepPhase::StepDown
                    && !legs[i].contact();
                if stepping_down && self.found_no_ground(i, now_s, legs) {
                    self.on_hole(i, now_s, Finding::Hole);
                }
            }
        }
        // (A hole found there may have ended the backing off.)
        if self.state == WalkState::BackingOff {
            self.back_off(now_s, legs);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;

    #[test]
    fn a_front_foot_stepping_down_over_the_edge_while_backing_off_is_re_placed_not_waited_for() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let (l1, r1) = (Leg::L1.index(), Leg::R1.index());
        let mut t = 0.0;
        let mut cliff_with_r1_in_the_air = false;
        while t < 12.0 {
            let cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
                obs[i].step_in_hole = false;
            }
            // L1 finds a hole once; soon after, while R1 is in the air, the ground under L1
            // gives way: the second front hole, so a cliff, with R1 still to come down.
            if (2.5..2.9).contains(&t) && phase(&cmds[l1]) == StepPhase::StepDown && w.hole_replacements == 0 {
                obs[l1].ground_contact = false;
                obs[l1].step_in_hole = true;
            }
            let slip = w.hole_replacements == 1 && t > 3.0 && phase(&cmds[r1]) == StepPhase::Swing;
            if slip && w.state() == WalkState::Walking {
                obs[l1].foot_z_level = standing_on_flat_ground()[l1].foot_z_level - 0.03;
                obs[l1].foot_z_quick = standing_on_flat_ground()[l1].foot_z_quick - 0.03;
            } else {
                obs[l1].foot_z_level = standing_on_flat_ground()[l1].foot_z_level;
                obs[l1].foot_z_quick = standing_on_flat_ground()[l1].foot_z_quick;
            }
            if w.state() == WalkState::BackingOff
                && phase(&cmds[r1]) == StepPhase::StepDown
                && w.footholds.replacing[r1].is_none()
                && cmds[r1].stride > 0.0
            {
                // R1 comes down over the edge (wherever it comes down before it is re-placed, and
                // before the robot steps back): no ground.
                cliff_with_r1_in_the_air = true;
                obs[r1].ground_contact = false;
                obs[r1].step_in_hole = true;
            }
            t += DT;
        }
        assert!(cliff_with_r1_in_the_air, "the scenario happened");
        assert_eq!(w.state(), WalkState::StoppedAtCliff, "the back-off went on to the end");
    }

    /// A walker on five legs (L2 lost), walked on flat ground until its five-legged gait walks;
    /// then L1's next step-down finds no ground, and `r1_finds_the_edge_too` says whether R1's
    /// first step-down after that does too. Returns the walker, the findings, and whether L1
    /// was put down behind its usual place and stood there while the feet swept the body back
    /// (held up, nothing would carry its corner).
    fn five_legs_l1_finds_a_hole(r1_finds_the_edge_too: bool) -> (Walker, Vec<(Finding, Leg)>, bool) {
        let (mut w, in_use, neutral) = walker_losing_l2();
        let mut obs = standing_on_flat_ground();
        let (l1, r1) = (Leg::L1.index(), Leg::R1.index());
        let mut findings = Vec::new();
        let mut l1_hole: Option<f64> = None;
        let mut stepped_back = false;
        let mut down_while_shifting = false;
        let mut t = 0.0;
        while t < 30.0 {
            if t > 1.0 {
                w.set_legs_in_use(in_use);
            }
            let cmds = w.tick(t, &obs);
            findings.extend_from_slice(w.findings());
            let five_legged = !w.gait().usable[Leg::L2.index()] && w.state() == WalkState::Walking;
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
                obs[i].step_in_hole = false;
            }
            feet_where_commanded(&mut obs, &cmds, &neutral);
            obs[Leg::L2.index()].alive = false;
            let stepping_down = |i: usize| phase(&cmds[i]) == StepPhase::StepDown;
            if l1_hole.is_none() && five_legged && t > 8.0 && stepping_down(l1) {
                l1_hole = Some(t);
            }
            // L1's step-down finds no ground (until the walker sees it); then, if so asked, R1's
            // next step-down forward finds none either.
            let l1_found = findings.iter().any(|f| f.1 == Leg::L1);
            if l1_hole.is_some() && !l1_found && stepping_down(l1) {
                obs[l1].ground_contact = false;
                obs[l1].step_in_hole = true;
            }
            let backing_off = w.state() == WalkState::BackingOff;
            if r1_finds_the_edge_too && l1_found && stepping_down(r1) && cmds[r1].foothold_dx >= 0.0 {
                obs[r1].ground_contact = false;
                obs[r1].step_in_hole = true;
            }
            let sweep_back = (0..LEG_COUNT)
                .filter(|&i| w.gait().usable[i])
                .all(|i| phase(&cmds[i]) == StepPhase::Stance && cmds[i].stride < 0.0);
            stepped_back |= backing_off && stepping_down(l1) && cmds[l1].foothold_dx < 0.0;
            down_while_shifting |= backing_off && stepped_back && sweep_back;
            t += DT;
        }
        assert!(l1_hole.is_some(), "the five-legged gait walked and L1 stepped down");
        (w, findings, down_while_shifting)
    }

    /// A walker on default parameters, the legs it is to use (all but L2) and the neutral foot
    /// places.
    fn walker_losing_l2() -> (Walker, [bool; LEG_COUNT], [crate::gait::Point; LEG_COUNT]) {
        let params = GaitParams::default();
        let neutral = crate::gait::neutral_feet(&BodyGeometry::default(), &params);
        let mut in_use = [true; LEG_COUNT];
        in_use[Leg::L2.index()] = false;
        (Walker::new(params, &BodyGeometry::default()), in_use, neutral)
    }

    /// Puts each sensed foot where its command puts it: its neutral place, the body shift, its
    /// progress through the stride and its foothold.
    fn feet_where_commanded(
        obs: &mut [LegObservation; LEG_COUNT],
        cmds: &[LegCommand],
        neutral: &[crate::gait::Point; LEG_COUNT],
    ) {
        for (i, c) in cmds.iter().enumerate() {
            let along = if phase(c) == StepPhase::Stance {
                0.5 - c.progress
            } else {
                0.5
            };
            obs[i].foot[0] = neutral[i][0] + c.foot_shift_m[0] + c.stride * along + c.foothold_dx;
            obs[i].foot[1] = neutral[i][1] + c.foot_shift_m[1];
        }
    }

    /// A walker on five legs (L2 lost), each sensed foot where its commands put it (its neutral
    /// place, the body shift, the stride and the foothold), walked on flat ground; once the
    /// five-legged gait walks, R1's next step-down finds no ground, and from then on R1's foot
    /// reads `r1_moved_m` farther forward than it was put. Returns the findings, the walk state
    /// at the end, and whether a foot was ever held up.
    fn five_legs_r1_re_placed_after_a_hole(r1_moved_m: f32) -> (Vec<(Finding, Leg)>, WalkState, bool) {
        let (mut w, in_use, neutral) = walker_losing_l2();
        let mut obs = standing_on_flat_ground();
        let r1 = Leg::R1.index();
        let (mut findings, mut hole_from, mut held_up, mut t) = (Vec::new(), None, false, 0.0);
        while t < 30.0 {
            if t > 1.0 {
                w.set_legs_in_use(in_use);
            }
            let cmds = w.tick(t, &obs);
            findings.extend_from_slice(w.findings());
            held_up |= w.cliff.held_up.is_some();
            let five_legged = !w.gait().usable[Leg::L2.index()] && w.state() == WalkState::Walking;
            for (i, c) in cmds.iter().enumerate() {
                obs[i].ground_contact = matches!(phase(c), StepPhase::StepDown | StepPhase::Stance);
                obs[i].step_in_hole = false;
            }
            feet_where_commanded(&mut obs, &cmds, &neutral);
            obs[Leg::L2.index()].alive = false;
            let stepping_down = phase(&cmds[r1]) == StepPhase::StepDown;
            if hole_from.is_none() && five_legged && t > 8.0 && stepping_down {
                hole_from = Some(t);
            }
            let found = findings.iter().any(|f| f.1 == Leg::R1);
            if hole_from.is_some() && !found && stepping_down {
                obs[r1].ground_contact = false;
                obs[r1].step_in_hole = true;
            }
            if found {
                obs[r1].foot[0] += r1_moved_m;
            }
            t += DT;
        }
        assert!(hole_from.is_some(), "the five-legged gait walked and R1 stepped down");
        (findings, w.state(), held_up)
    }

    #[test]
    fn on_five_legs_a_lift_with_too_little_margin_after_a_front_hole_backs_off_to_a_stop_every_foot_down() {
        // R1's foot, re-placed behind its hole, stands 8 cm farther back still (it slid back off
        // the rim). A lift then leaves too little margin. (The feet behind it step clear of the
        // hole it found only where their stance keeps the gait's margin.)
        let (findings, state, held_up) = five_legs_r1_re_placed_after_a_hole(-0.08);
        assert!(findings.contains(&(Finding::Hole, Leg::R1)), "{findings:?}");
        assert!(findings.contains(&(Finding::Cliff, Leg::R1)), "{findings:?}");
        assert!(!held_up, "no foot is held up: each carries the body while it backs off");
        assert_eq!(state, WalkState::StoppedAtCliff);
    }

    #[test]
    fn only_a_lift_soon_after_a_front_hole_on_fewer_legs_is_judged_by_the_margin_of_the_feet_that_stay() {
        let (mut w, in_use, neutral) = walker_losing_l2();
        let mut obs = standing_on_flat_ground();
        obs[Leg::L2.index()].alive = false;
        let mut t = 0.0;
        // Walk on until, on five legs, some leg is about to lift.
        let dc = loop {
            w.set_legs_in_use(in_use);
            let cmds = w.tick(t, &obs);
            for (o, c) in obs.iter_mut().zip(&cmds) {
                o.ground_contact = matches!(phase(c), StepPhase::StepDown | StepPhase::Stance);
            }
            obs[Leg::L2.index()].alive = false;
            t += DT;
            let dc = DT / w.gait.cycle_s as f64;
            let five_legged = !w.gait().usable[Leg::L2.index()] && w.state() == WalkState::Walking;
            if five_legged && (0..LEG_COUNT).any(|i| w.lifts_now(i, dc)) {
                break dc;
            }
            assert!(t < 20.0, "the five-legged gait lifts a leg");
        };
        // The feet that stay down, centred on the body, or all of them 0.3 m ahead of it.
        let staying: Vec<usize> = (0..LEG_COUNT)
            .filter(|&i| w.gait().usable[i] && !w.lifts_now(i, dc))
            .collect();
        let mean = |k: usize| staying.iter().map(|&i| neutral[i][k]).sum::<f32>() / staying.len() as f32;
        let place = |obs: &mut [LegObservation; LEG_COUNT], ahead: f32| {
            for &i in &staying {
                obs[i].ground_contact = true;
                obs[i].foot[0] = neutral[i][0] - mean(0) + ahead;
                obs[i].foot[1] = neutral[i][1] - mean(1);
            }
        };
        let now = t;
        place(&mut obs, 0.0);
        w.cliff.front_hole_s = Some(now - 0.5);
        w.cliff.front_hole_leg = Some(Leg::R1.index());
        assert!(!w.lift_unsafe_near_front_hole(now, dc, &obs), "a wide polygon");
        place(&mut obs, 0.3);
        assert!(w.lift_unsafe_near_front_hole(now, dc, &obs), "the body behind its feet");
        w.cliff.front_hole_s = None;
        assert!(
            !w.lift_unsafe_near_front_hole(now, dc, &obs),
            "no front hole: the gait's own margin stands"
        );
        w.cliff.front_hole_s = Some(now - 10.0);
        assert!(!w.lift_unsafe_near_front_hole(now, dc, &obs), "a front hole long ago");
    }

    /// A walker on five legs (`lost` lost) on flat ground, every foot finding the ground as it
    /// steps down, but once the five-legged gait walks, `late` finds it only 0.3 s after its
    /// step-down began. Returns how far the step-cycle clock went meanwhile (s of the gait's
    /// cycle) and the pauses taken.
    fn five_legs_with_a_foot_landing_late(lost: Leg, late: Leg) -> (f64, u64) {
        let params = GaitParams::default();
        let mut w = Walker::new(params, &BodyGeometry::default());
        let mut in_use = [true; LEG_COUNT];
        in_use[lost.index()] = false;
        let mut obs = standing_on_flat_ground();
        let k = late.index();
        let mut t = 0.0;
        let mut step_down: Option<(f64, f64, u64)> = None;
        while t < 12.0 {
            if t > 1.0 {
                w.set_legs_in_use(in_use);
            }
            let five_legged = !w.gait().usable[lost.index()] && w.state() == WalkState::Walking;
            let clock = w.cycle_clock();
            let cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
            }
            if step_down.is_none() && five_legged && t > 6.0 && phase(&cmds[k]) == StepPhase::StepDown {
                step_down = Some((t, clock, w.pauses));
            }
            if let Some((since, clock, pauses)) = step_down {
                if t - since >= 0.3 {
                    return ((w.cycle_clock() - clock) * w.gait().cycle_s as f64, w.pauses - pauses);
                }
                obs[k].ground_contact = false;
            }
            t += DT;
        }
        panic!("{late} never stepped down on five legs without {lost}");
    }

    #[test]
    fn on_five_legs_the_walk_waits_for_each_foot_to_land_but_for_the_only_front_leg() {
        let landing_s = GaitParams::default().fewer_legs_landing_s as f64;
        // L2 lost: the clock runs through each late foot's step-down, then waits at its
        // touch-down, without a pause, whichever leg it is.
        let (alone, _) = five_legs_with_a_foot_landing_late(Leg::L2, Leg::L1);
        for late in [Leg::L1, Leg::R1, Leg::L3, Leg::R2, Leg::R3] {
            let (went, pauses) = five_legs_with_a_foot_landing_late(Leg::L2, late);
            assert!(
                (went - alone).abs() <= 2.0 * DT,
                "{late}: {went:.3} s of the cycle, L1 {alone:.3} s"
            );
            assert_eq!(pauses, 0, "{late}: waiting for a foot to land is no pause");
        }
        // L1 lost: R1, the only front leg, lands while the clock runs on to the next lift, some
        // `gait.fewer_legs_landing_s` later (the body must move on for it to reach the ground).
        let (only_front, _) = five_legs_with_a_foot_landing_late(Leg::L1, Leg::R1);
        assert!(
            only_front - alone > 0.5 * landing_s,
            "R1 alone at the front ran on ({only_front:.3} s of the cycle), L1 beside R1 waited ({alone:.3} s)"
        );
    }

    #[test]
    fn on_five_legs_a_front_foot_in_a_hole_with_no_middle_leg_beside_it_backs_the_body_off_and_walks_on() {
        let (w, findings, down_while_shifting) = five_legs_l1_finds_a_hole(false);
        assert!(findings.contains(&(Finding::Hole, Leg::L1)), "{findings:?}");
        assert!(
            down_while_shifting,
            "L1 put down behind its usual place before the feet swept the body back"
        );
        assert!(
            !findings.iter().any(|f| f.0 == Finding::Cliff),
            "one front hole is no cliff: {findings:?}"
        );
        assert_eq!(w.state(), WalkState::Walking, "the walk went on");
    }

    #[test]
    fn on_five_legs_the_other_front_foot_finding_no_ground_while_backing_off_from_a_hole_is_a_cliff() {
        let (w, findings, down_while_shifting) = five_legs_l1_finds_a_hole(true);
        assert!(
            down_while_shifting,
            "L1 put down behind its usual place before the feet swept the body back"
        );
        assert!(findings.iter().any(|f| f.0 == Finding::Cliff), "{findings:?}");
        assert_eq!(w.state(), WalkState::StoppedAtCliff);
    }

    #[test]
    fn walking_backwards_on_five_legs_runs_the_gait_in_reverse_and_the_feet_that_landed_last_lift_first() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        walk_on_five_legs(&mut w, Leg::R2);
        let forward = w.gait;
        let (s, beta) = (w.gait.swing_fraction(), w.gait.duty_factor);
        let epoch = w.gait_epoch;
        let at = w.next_touch_down(3.4);
        let legs: Vec<usize> = (0..LEG_COUNT).filter(|&i| w.gait.usable[i]).collect();
        let before: Vec<f32> = legs.iter().map(|&i| w.gait.leg_phase(i, at)).collect();
        w.reverse_gait(at);
        assert!(w.clock >= at, "the clock does not run back");
        assert_ne!(w.gait_epoch, epoch, "each stance goes on from where its foot stands");
        let mut landed_last = 0;
        for (&i, &u) in legs.iter().zip(&before) {
            let reversed = w.gait.leg_phase(i, w.clock);
            if (u - s).abs() < 1e-4 {
                // Just landed, at the front of its reach: it lifts now.
                landed_last += 1;
                assert!(
                    (reversed - reversed.round()).abs() < 1e-4,
                    "{}: {reversed}",
                    Leg::ALL[i]
                );
            } else {
                // In stance at progress p, it stands at 1 - p of its backward stance.
                assert!(u > s, "{}: no leg is in the air at a touch-down", Leg::ALL[i]);
                let (p, q) = ((u - s) / beta, (reversed - s) / beta);
                assert!((p + q - 1.0).abs() < 1e-4, "{}: {p} then {q}", Leg::ALL[i]);
            }
        }
        assert!(landed_last >= 1);
        // The legs take their turns in the opposite order: each leg's place in the cycle is
        // negated.
        for &i in &legs {
            let sum = (forward.phase_offset[i] + w.gait.phase_offset[i]).rem_euclid(1.0);
            assert!((sum - sum.round()).abs() < 1e-5, "{}: {sum}", Leg::ALL[i]);
        }
    }

    /// A walker that has walked 3 s on flat ground, on the five legs other than `lost` if any,
    /// and the time.
    fn walked_3_s(lost: Option<Leg>) -> (Walker, f64) {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        if let Some(lost) = lost {
            walk_on_five_legs(&mut w, lost);
        }
        let (mut t, obs) = (0.0, all(true));
        while t < 3.0 {
            w.tick(t, &obs);
            t += DT;
        }
        assert_eq!(w.state(), WalkState::Walking);
        (w, t)
    }

    /// A walker that walks 3 s on flat ground (on the five legs other than `lost`, if any), then
    /// finds `first` under L1 and, 0.5 s later, `second` under R1: whether the walk backs off
    /// from a cliff.
    fn backs_off_after_two_front_findings(lost: Option<Leg>, first: Finding, second: Finding) -> bool {
        let (mut w, t) = walked_3_s(lost);
        w.on_hole(Leg::L1.index(), t, first);
        assert_eq!(w.state(), WalkState::Walking, "one front finding is no cliff");
        w.on_hole(Leg::R1.index(), t + 0.5, second);
        let backing_off = w.state() == WalkState::BackingOff;
        assert_eq!(backing_off, w.findings.iter().any(|f| f.0 == Finding::Cliff));
        backing_off
    }

    #[test]
    fn two_front_perches_on_six_legs_are_two_rims_not_a_cliff() {
        use Finding::{Hole, Perch, Slip};
        assert!(!backs_off_after_two_front_findings(None, Perch, Perch));
        for (first, second) in [(Perch, Hole), (Hole, Perch), (Hole, Hole), (Slip, Perch)] {
            assert!(
                backs_off_after_two_front_findings(None, first, second),
                "{first} then {second}"
            );
        }
        // On fewer legs two front perches still make a cliff.
        assert!(backs_off_after_two_front_findings(Some(Leg::R3), Perch, Perch));
    }

    #[test]
    fn three_perches_of_one_front_foot_on_six_legs_do_not_run_it_out_of_footholds() {
        let perches = |lost: Option<Leg>| {
            let (mut w, t) = walked_3_s(lost);
            let l1 = Leg::L1.index();
            for k in 0..3 {
                w.on_hole(l1, t + 0.5 * k as f64, Finding::Perch);
            }
            w
        };
        let w = perches(None);
        assert_eq!(w.state(), WalkState::Walking, "each attempt found ground");
        assert_eq!(
            w.footholds.replacing[Leg::L1.index()].and_then(|r| r.attempt),
            Some(0),
            "the foot starts again from its first foothold"
        );
        assert_eq!(
            perches(Some(Leg::R3)).state(),
            WalkState::BackingOff,
            "on fewer legs: a cliff"
        );
    }

    #[test]
    fn both_front_legs_in_holes_mean_a_cliff_the_body_shifts_back_steps_back_and_the_walk_stops() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut t = 0.0;
        let mut obs = all(true);
        let mut shifted = false;
        let mut stepped_back = false;
        let mut held = None;
        while t < 10.0 {
            let cmds = w.tick(t, &obs);
            if w.state() == WalkState::BackingOff && cmds.iter().any(|c| phase(c) == StepPhase::Swing && c.stride < 0.0)
            {
                stepped_back = true;
            }
            if w.state() == WalkState::BackingOff && !stepped_back {
                // One front foot is held up; the others, once down, sweep forward together.
                held = held.or_else(|| {
                    [Leg::L1, Leg::R1]
                        .into_iter()
                        .find(|l| phase(&cmds[l.index()]) == StepPhase::Lift)
                });
                let planted: Vec<_> = cmds
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| Some(Leg::ALL[*i]) != held)
                    .collect();
                if planted
                    .iter()
                    .all(|(_, c)| phase(c) == StepPhase::Stance && c.stride < 0.0)
                {
                    shifted = true;
                }
            }
            for leg in [Leg::L1, Leg::R1] {
                // The edge: a front foot put down at or ahead of its forward foothold.
                let c = cmds[leg.index()];
                let over_edge = phase(&c) == StepPhase::StepDown && c.foothold_dx >= 0.0;
                obs[leg.index()].ground_contact = !over_edge && phase(&c) != StepPhase::Lift;
                obs[leg.index()].step_in_hole = over_edge;
            }
            t += DT;
        }
        assert!(held.is_some(), "the front foot that found the edge is held up");
        assert!(
            shifted,
            "the body shifts back over the planted feet before the walk stops"
        );
        assert!(stepped_back, "then the robot walks backwards before it stops");
        assert_eq!(w.state(), WalkState::StoppedAtCliff);
        let cycles = w.step_cycles;
        for _ in 0..400 {
            let cmds = w.tick(t, &obs);
            assert!(
                cmds.iter().all(|c| phase(c) != StepPhase::Swing || c.foothold_dx < 0.0),
                "no step forward"
            );
            t += DT;
        }
        assert_eq!(w.step_cycles, cycles, "a stopped robot takes no more steps");
    }

    /// A walker on flat ground that loses `first` (if any) before it walks, walks on until a
    /// front foot put down at or ahead of its forward foothold finds no ground (from 10 s: the
    /// edge of a cliff), and loses `second` `delay_s` after it starts backing off. Returns the
    /// walker after 40 s.
    fn leg_lost_while_backing_off(first: Option<Leg>, second: Leg, delay_s: f64) -> Walker {
        leg_lost_while_backing_off_watched(first, second, delay_s, &mut |_| {})
    }

    /// [`leg_lost_while_backing_off`], showing the walker after every tick to `watch`.
    fn leg_lost_while_backing_off_watched(
        first: Option<Leg>,
        second: Leg,
        delay_s: f64,
        watch: &mut dyn FnMut(&Walker),
    ) -> Walker {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = all(true);
        let mut in_use = [true; LEG_COUNT];
        if let Some(f) = first {
            in_use[f.index()] = false;
        }
        let (mut t, mut backing_off_from) = (0.0, None);
        while t < 40.0 {
            if t > 1.0 {
                w.set_legs_in_use(in_use);
            }
            let cmds = w.tick(t, &obs);
            watch(&w);
            if w.state() == WalkState::BackingOff {
                backing_off_from.get_or_insert(t);
            }
            if backing_off_from.is_some_and(|b| t >= b + delay_s) {
                in_use[second.index()] = false;
            }
            for (i, c) in cmds.iter().enumerate() {
                let over_edge =
                    t > 10.0 && Leg::ALL[i].is_front() && phase(c) == StepPhase::StepDown && c.foothold_dx >= 0.0;
                obs[i].ground_contact = !over_edge && !matches!(phase(c), StepPhase::Lift | StepPhase::Swing);
                obs[i].step_in_hole = over_edge;
                obs[i].alive = in_use[i];
            }
            t += DT;
        }
        assert!(backing_off_from.is_some(), "the walker backed off from the edge");
        w
    }

    #[test]
    fn a_leg_lost_while_backing_off_from_a_cliff_ends_the_retreat_and_the_gait_changes() {
        // (The gait change waited at its safe moment for the walk to stop; the retreat waited
        // for the clock the change held: the robot backed off for ever.)
        for (first, second) in [
            (None, Leg::L2),
            (None, Leg::R3),
            (Some(Leg::L2), Leg::R3),
            (Some(Leg::R3), Leg::L2),
        ] {
            for delay_s in [0.0, 3.0] {
                let w = leg_lost_while_backing_off(first, second, delay_s);
                let case = format!("{first:?} then {second} {delay_s} s into the back-off");
                assert!(w.change.is_none(), "{case}: the gait changed");
                assert!(!w.gait.usable[second.index()] || w.standing_safe, "{case}");
                let expected = if first.is_some() {
                    WalkState::SafeStand
                } else {
                    WalkState::StoppedAtCliff
                };
                assert_eq!(w.state(), expected, "{case}");
            }
        }
    }

    #[test]
    fn a_retreat_from_the_cliff_cut_short_by_a_gait_change_is_walked_on_in_the_new_gait() {
        // (Cut short, the retreat left a front foot on the cliff's rim, and the standing robot
        // slid over the edge.)
        for second in [Leg::L2, Leg::R3] {
            let (mut cut_short, mut resumed) = (false, false);
            let w = leg_lost_while_backing_off_watched(None, second, 3.0, &mut |w| {
                let changed = w.change.is_none() && !w.gait.usable[second.index()];
                cut_short |= w.state() == WalkState::StoppedAtCliff && w.cliff.retreat_left.is_some();
                resumed |= cut_short && changed && w.state() == WalkState::BackingOff;
            });
            assert!(cut_short, "{second}: the gait change cut the retreat short");
            assert!(resumed, "{second}: the rest of the retreat is walked in the new gait");
            assert_eq!(w.state(), WalkState::StoppedAtCliff, "{second}");
            assert!(w.cliff.retreat_left.is_none());
        }
    }
}
