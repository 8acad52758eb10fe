//! The one walking behaviour (DESIGN §7).
//!
//! A step-cycle clock runs through the gait: each leg's place in its own cycle gives its step
//! phase (lift, swing, step-down, then stance) and the progress through it. A leg goes from
//! step-down into stance (lands) once its step-down time is over and it has had ground contact
//! for a few frames. A leg that lands late goes on stepping down while the clock runs; only the
//! next leg to lift waits for it, and that wait is an additional interval (a *pause*, paper Fig 8)
//! after which it checks again: the next step starts only when every stepping leg has contact.
//!
//! - A leg whose step-in-hole virtual sensor fires is re-placed: lifted and put down at the next
//!   foothold offset, while the others wait.
//! - So is a foot put down lower than usual against the plane of the supporting feet: it stands
//!   on the rim of a hole, and would slide in once loaded.
//! - A supporting foot that sinks below the others has slipped into a hole: every foot in the air
//!   comes straight down to catch the body, then the slipped one is re-placed.
//! - A supporting foot that rises towards the body, or whose shoulder is driven flat out while
//!   every foot is down, is on a leg giving way under it (its actuator lost): every foot in the
//!   air comes straight down, and the walk holds for its lesion.
//! - Both front legs finding holes close together, or a front leg finding no foothold at all,
//!   means a cliff: that front foot is held up, the other five put their feet down and, without
//!   stepping, sweep them forward together, which moves the body and its weight back from the
//!   edge (a front foot cannot reach back far enough to find ground before the body has moved);
//!   then the held foot is put down as far back as it reaches, the robot walks backwards a few
//!   step cycles, and the walk stops.
//!
//! - A limp leg's foot (its leg-proc silent) drags on the ground; while a known hole lies ahead
//!   of it, near its track, the walk side-steps away from the hole.
//!
//! The walker is split by concern: [`clock`] (the step-cycle clock, its gating and pauses, the
//! gait and its changes), [`replacement`] (holes and re-placed feet), [`support`] (the support
//! plane, perches, slips and the catch), [`side_step`] and [`cliff`]; [`Walker::tick`] calls each
//! in turn.

use ipc_types::msg::LegCommand;
use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};
use robot_model::config::{BodyGeometry, GaitParams};

use crate::gait::{Gait, Point, neutral_feet};
use crate::gait_change::GaitChange;
use crate::odometry::{LegOdometry, Pose};

mod cliff;
mod clock;
mod replacement;
mod side_step;
mod support;

/// Time the robot stands still at the start, settling on its legs (s).
const SETTLE_S: f64 = 0.5;

/// What main-proc knows of a leg this tick, from its leg status.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegObservation {
    /// The leg-proc is answering.
    pub alive: bool,
    pub ground_contact: bool,
    pub step_in_hole: bool,
    /// Sensed foot position, fore-aft, relative to the foot's neutral place (m).
    pub foot_dx: f32,
    /// Sensed foot height in a level frame at the body (the foot turned by the filtered
    /// inclinometer's roll and pitch) (m).
    pub foot_z_level: f32,
    /// The same in a level frame that follows the body's tilt at once: the filtered
    /// inclinometer's roll and pitch with the gyro's change of them over the filter's time
    /// added (a complementary filter) (m).
    pub foot_z_quick: f32,
    /// The foot's vertical load by its strain gauge, the mean over the slip check's window (N);
    /// `None` if the gauge is declared broken or not reported.
    pub foot_load_n: Option<f32>,
    /// Sensed foot position in the body frame (m): for a foot with ground contact, the mean of
    /// its sensed places since it landed (see `crate::observer`).
    pub foot: [f32; 3],
    /// How far this frame's sensed foot is above `foot` (m): for a planted foot, its rise above
    /// the mean; zero for a foot in the air, which is taken as sensed.
    pub foot_z_above_mean: f32,
    /// The shoulder servo's duty cycle (−1 to 1): at either end, the servo drives as hard as
    /// it can.
    pub shoulder_duty: f32,
    /// How many ground-contact sensors its leg-proc decides contact with (0: not reported). The
    /// fewer there are, the later contact is decided, and the lower the foot stands then.
    pub contact_sensors: u8,
}

impl LegObservation {
    /// Its ground contact; a leg whose processor is silent cannot be waited for, so its contact
    /// is masked to true.
    pub fn contact(&self) -> bool {
        !self.alive || self.ground_contact
    }
}

/// The walking behaviour's state.
#[derive(Debug, Clone)]
pub struct Walker {
    params: GaitParams,
    gait: Gait,
    /// The neutral foot places, for planning gaits.
    neutral: [Point; LEG_COUNT],
    /// The legs the lesion mechanisms leave in use; the gait follows them.
    legs_in_use: [bool; LEG_COUNT],
    /// The gait change under way.
    change: Option<GaitChange>,
    /// Where the body stands over its feet now: every foot place offset by this (m).
    foot_shift: Point,
    /// No statically stable gait walks on the legs in use: the robot stands on them.
    standing_safe: bool,
    /// Counts the gait's changes (`LegCommand::gait_epoch`).
    gait_epoch: u8,
    /// Step cycles since walking began (integer part: completed cycles).
    clock: f64,
    state: WalkState,
    start_s: Option<f64>,
    last_s: Option<f64>,
    pause_until_s: Option<f64>,
    /// The stance progress last commanded to each leg (a weight shift continues from it).
    last_progress: [f32; LEG_COUNT],
    prev_phase: [StepPhase; LEG_COUNT],
    /// When each leg began waiting at the end of its step-down for ground contact.
    waiting_since: [Option<f64>; LEG_COUNT],
    /// Per leg: since when its step-down time is over without it having landed (no ground
    /// contact, or not for long enough): it goes on stepping down while the clock runs, and
    /// only the next leg to lift waits for it. (On fewer legs the clock waits for it instead,
    /// but for the only front leg.)
    landing_late: [Option<f64>; LEG_COUNT],
    /// Per leg: its foot's sensed height (body frame) when its step began.
    lift_from_z: [Option<f32>; LEG_COUNT],
    /// Per leg: its foot has been seen to rise by `gait.min_swing_rise_m` in a swing.
    lifted_before: [bool; LEG_COUNT],
    /// Per leg: ticks in a row it has had ground contact.
    contact_ticks: [u32; LEG_COUNT],
    /// The body's heading and travel from its supporting feet and the gyro's turn.
    odometry: LegOdometry,
    /// The gyro's turn since the last tick (rad), if there is one ([`Walker::set_turn`]).
    turn: Option<f64>,
    /// The heading's integral over the time walked (rad·s), for the heading correction's
    /// integral action.
    heading_integral: f64,
    /// What this tick found about the ground (holes, perches, slips, a cliff), per leg.
    findings: Vec<(Finding, Leg)>,
    pub pauses: u64,
    pub step_cycles: u64,
    pub hole_replacements: u32,
    /// Times the walk held for a supporting leg that gave way.
    pub legs_given_way: u32,
    /// Feet re-placed after holes, and the footholds clear of the holes found.
    footholds: replacement::Footholds,
    /// The cliff: found, backed off from, stepped back from.
    cliff: cliff::Cliff,
    /// The support plane and slips: each foot's usual touch-down heights, the catch.
    support: support::Support,
    /// Per leg: its leg-proc is silent, so the leg is limp and its foot dragged
    /// ([`Walker::set_limp_legs`]).
    limp: [bool; LEG_COUNT],
    /// The body's sideways travel per stance this tick (`LegCommand::side_stride`, m).
    side_stride: f32,
}

impl Walker {
    /// The walk of a robot of this body, on six legs.
    pub fn new(params: GaitParams, body: &BodyGeometry) -> Self {
        let neutral = neutral_feet(body, &params);
        let gait = Gait::tripod(&params, &neutral);
        Walker {
            params,
            gait,
            neutral,
            legs_in_use: [true; LEG_COUNT],
            change: None,
            foot_shift: [0.0, 0.0],
            standing_safe: false,
            gait_epoch: 0,
            clock: 0.0,
            state: WalkState::Standing,
            start_s: None,
            last_s: None,
            pause_until_s: None,
            last_progress: [0.0; LEG_COUNT],
            prev_phase: [StepPhase::Stance; LEG_COUNT],
            waiting_since: [None; LEG_COUNT],
            landing_late: [None; LEG_COUNT],
            lift_from_z: [None; LEG_COUNT],
            lifted_before: [false; LEG_COUNT],
            contact_ticks: [0; LEG_COUNT],
            odometry: LegOdometry::default(),
            turn: None,
            heading_integral: 0.0,
            findings: Vec::with_capacity(LEG_COUNT),
            pauses: 0,
            step_cycles: 0,
            hole_replacements: 0,
            legs_given_way: 0,
            footholds: replacement::Footholds::new(),
            cliff: cliff::Cliff::default(),
            support: support::Support::new(),
            limp: [false; LEG_COUNT],
            side_stride: 0.0,
        }
    }

    /// This walker, with the counts (step cycles, pauses, re-placements, legs given way) of
    /// `earlier`: a walk that starts again goes on counting.
    pub fn with_counts_of(mut self, earlier: &Walker) -> Walker {
        self.step_cycles = earlier.step_cycles;
        self.pauses = earlier.pauses;
        self.hole_replacements = earlier.hole_replacements;
        self.legs_given_way = earlier.legs_given_way;
        self
    }

    /// What the walk is doing: changing its gait and standing safe show over the walk's own
    /// state.
    pub fn state(&self) -> WalkState {
        if self.standing_safe {
            WalkState::SafeStand
        } else if self.holding_for_change() {
            WalkState::ChangingGait
        } else {
            self.state
        }
    }

    /// The step-cycle clock: step cycles walked, with the fraction of the current one (it stands
    /// still while the walk pauses).
    pub fn cycle_clock(&self) -> f64 {
        self.clock
    }

    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// What the last tick found about the ground: each hole, perch, slip and cliff, with the leg
    /// that found it (DESIGN §9.3 events; the evaluator judges them against ground truth).
    pub fn findings(&self) -> &[(Finding, Leg)] {
        &self.findings
    }

    /// The body's pose from leg odometry since walking began.
    pub fn odometry(&self) -> Pose {
        self.odometry.pose()
    }

    /// The body's turn by its gyro since the last tick (rad), for the next tick's leg odometry;
    /// `None`: the supporting feet tell the turn.
    pub fn set_turn(&mut self, turn: Option<f64>) {
        self.turn = turn;
    }

    /// One tick at simulation time `now_s`: the command for every leg.
    pub fn tick(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> [LegCommand; LEG_COUNT] {
        let heard: [bool; LEG_COUNT] = std::array::from_fn(|i| legs[i].alive);
        // A leg out of the walk (lesioned, held up) counts as silent: its contact is masked to
        // true and it supports nothing.
        let masked: [LegObservation; LEG_COUNT] = std::array::from_fn(|i| LegObservation {
            alive: legs[i].alive && self.in_walk(i),
            ..legs[i]
        });
        let legs = &masked;
        // Nothing is asked of a leg out of the walk: a re-placement or a catch it was in ends.
        for i in 0..LEG_COUNT {
            if self.in_walk(i) {
                continue;
            }
            self.footholds.replacing[i] = None;
            self.support.catching[i] = None;
            self.landing_late[i] = None;
            self.waiting_since[i] = None;
        }
        let dt = self.last_s.map(|t| (now_s - t).max(0.0)).unwrap_or(0.0);
        self.last_s = Some(now_s);
        self.findings.clear();
        let start = *self.start_s.get_or_insert(now_s);
        if self.state == WalkState::Standing && now_s - start >= SETTLE_S {
            self.state = WalkState::Walking;
        }
        for (ticks, leg) in self.contact_ticks.iter_mut().zip(legs) {
            *ticks = if leg.contact() { *ticks + 1 } else { 0 };
        }
        self.support.follow_contact_sensors(legs);
        self.check_replacements(now_s, legs);
        self.check_slips(now_s, dt, legs);
        self.check_cliff(now_s, legs);
        let holding_for_silent_leg = self.check_silent_legs(now_s, heard, legs);
        let holding_for_leg_giving_way = self.check_legs_giving_way(now_s, legs);
        self.check_caught_feet(now_s, legs);
        self.step_again_at_end_of_reach(now_s, legs);
        let replacing = self.settle_catches(legs) || holding_for_silent_leg || holding_for_leg_giving_way;
        self.advance_change(now_s, legs);
        self.advance_clock(now_s, dt, legs, replacing);
        self.side_stride = self.side_stride_clear_of_holes();
        let supporting: [Option<[f32; 3]>; LEG_COUNT] =
            std::array::from_fn(|i| self.supports(i, legs).then_some(legs[i].foot));
        self.odometry.update(&supporting, self.turn.take());
        self.integrate_heading(dt);
        let mut commands: [LegCommand; LEG_COUNT] = std::array::from_fn(|i| self.command(i, now_s, legs));
        self.note_commands(&mut commands, now_s, legs);
        commands
    }

    /// Leg `i`'s command this tick: a gait change's, a re-placement's, a catch's, backing off
    /// from a cliff, standing, or its place in the gait.
    fn command(&self, i: usize, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> LegCommand {
        if let Some(command) = self.change_command(i, now_s) {
            return command;
        }
        if let Some(r) = &self.footholds.replacing[i] {
            return self.replacement_command(i, r, now_s);
        }
        match self.support.catching[i] {
            // Straight down from where the foot is (or at its safe spot).
            Some(false) => {
                return LegCommand {
                    phase: StepPhase::StepDown as u8,
                    foothold_dx: self.support.catch_dx[i].unwrap_or(self.foothold_where_it_stands(i, &legs[i])),
                    stride: self.leg_stride(i),
                    ..Default::default()
                };
            }
            Some(true) => {
                return LegCommand {
                    phase: StepPhase::Stance as u8,
                    ..Default::default()
                };
            }
            None => {}
        }
        match self.state {
            WalkState::BackingOff if self.cliff.retreat_until.is_some() => {}
            WalkState::BackingOff => return self.backing_off_command(i, now_s, legs),
            WalkState::StoppedAtCliff if self.cliff.held_up == Some(i) => {
                return self.backing_off_command(i, now_s, legs);
            }
            // (The walk's own state is never one of the last two: `state()` shows them.)
            WalkState::Standing | WalkState::StoppedAtCliff | WalkState::ChangingGait | WalkState::SafeStand => {
                return LegCommand {
                    phase: StepPhase::Stance as u8,
                    ..Default::default()
                };
            }
            WalkState::Walking | WalkState::Paused => {}
        }
        let (phase, progress) = match self.nominal(i) {
            // Still landing: it goes on stepping down.
            _ if self.landing_late[i].is_some() => (StepPhase::StepDown, 1.0),
            // Held where a gait change waits for every foot down: a foot about to lift stays down
            // at the end of its stance.
            (StepPhase::Lift, _) if self.at_safe_moment() => (StepPhase::Stance, 1.0),
            nominal => nominal,
        };
        LegCommand {
            phase: phase as u8,
            progress,
            foothold_dx: self.footholds.foothold_dx[i],
            stride: self.leg_stride(i),
            side_stride: self.side_stride,
            ..Default::default()
        }
    }

    /// What the commands of this tick start: holes found are remembered, each step's foothold is
    /// chosen clear of the known holes as it begins, and each leg's phase is kept.
    fn note_commands(
        &mut self,
        commands: &mut [LegCommand; LEG_COUNT],
        now_s: f64,
        legs: &[LegObservation; LEG_COUNT],
    ) {
        // (A slip's place was remembered when it was found, to plan the catch.)
        for k in 0..self.findings.len() {
            let (finding, leg) = self.findings[k];
            if !matches!(finding, Finding::Cliff | Finding::Slip) {
                self.remember_hole(leg.index(), legs);
            }
        }
        for cmd in commands.iter_mut() {
            cmd.foot_shift_m = self.foot_shift;
            cmd.gait_epoch = self.gait_epoch;
        }
        for (i, cmd) in commands.iter().enumerate() {
            let phase = StepPhase::from_index(cmd.phase as usize).unwrap_or(StepPhase::Stance);
            if phase == StepPhase::Lift {
                self.footholds.touch_down_accepted[i] = false;
                self.support.landed_below[i] = None;
                self.support.perch_suspected[i] = false;
            }
            let begins_step = phase == StepPhase::Lift && self.prev_phase[i] == StepPhase::Stance;
            let retreating = self.state == WalkState::BackingOff && self.cliff.retreat_until.is_some();
            if begins_step && (self.state == WalkState::Walking || retreating) && self.footholds.replacing[i].is_none()
            {
                self.footholds.foothold_dx[i] = self.foothold_clear_of_holes(i, &legs[i]);
                if self.footholds.foothold_dx[i] != 0.0 {
                    tracing::debug!(leg = %Leg::ALL[i], foothold_dx = self.footholds.foothold_dx[i], sim_s = now_s, "stepping clear of a known hole");
                }
            }
            if begins_step {
                self.lift_from_z[i] = Some(legs[i].foot[2]);
            }
            if phase == StepPhase::StepDown && self.prev_phase[i] == StepPhase::Swing {
                self.step_again_if_not_lifted(i, now_s, &legs[i]);
            }
            if begins_step && self.state == WalkState::Walking {
                // The foot held here; by the time it is down again the body has moved a stride on.
                self.footholds.safe_dx[i] = legs[i].foot_dx - self.params.stride_m;
            }
            if phase == StepPhase::StepDown
                && let Some(r) = &mut self.footholds.replacing[i]
            {
                r.step_down_s.get_or_insert(now_s);
            }
            if phase == StepPhase::Stance {
                self.last_progress[i] = cmd.progress;
            } else {
                self.last_progress[i] = 0.0;
            }
            self.prev_phase[i] = phase;
        }
    }
}

/// What the tests of every concern share.
#[cfg(test)]
mod testing {
    pub(super) use super::*;

    pub(super) const DT: f64 = 0.005;

    pub(super) fn all(contact: bool) -> [LegObservation; LEG_COUNT] {
        [LegObservation {
            alive: true,
            ground_contact: contact,
            ..Default::default()
        }; LEG_COUNT]
    }

    pub(super) fn phase(c: &LegCommand) -> StepPhase {
        StepPhase::from_index(c.phase as usize).unwrap()
    }

    /// Puts `w` on the gait of the five legs other than `lost` at once (no change at a safe moment).
    pub(super) fn walk_on_five_legs(w: &mut Walker, lost: Leg) {
        let mut usable = [true; LEG_COUNT];
        usable[lost.index()] = false;
        w.gait = Gait::for_legs(usable, &w.params, &w.neutral).expect("a five-legged gait");
    }

    /// At `t` from 4 s on, while `w` still walks on every leg, takes `leg` out of use (as a
    /// lesion does); the gait changes at its safe moment.
    pub(super) fn take_out_of_use_after_4_s(w: &mut Walker, t: f64, leg: Leg) {
        if t >= 4.0 && w.gait().usable[leg.index()] && w.state() == WalkState::Walking {
            let mut in_use = [true; LEG_COUNT];
            in_use[leg.index()] = false;
            w.set_legs_in_use(in_use);
        }
    }

    /// Observations of six feet standing on flat ground, at their neutral places in the body frame.
    pub(super) fn standing_on_flat_ground() -> [LegObservation; LEG_COUNT] {
        let body = robot_model::config::BodyGeometry::default();
        let gait = GaitParams::default();
        std::array::from_fn(|i| {
            let foot = robot_model::kinematics::LegKinematics::new(Leg::ALL[i], &body).neutral_foot(&gait);
            LegObservation {
                alive: true,
                ground_contact: true,
                foot,
                foot_z_level: foot[2],
                foot_z_quick: foot[2],
                ..Default::default()
            }
        })
    }
}
