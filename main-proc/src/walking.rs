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
//! - Both front legs finding holes close together, or a front leg finding no foothold at all,
//!   means a cliff: that front foot is held up, the other five put their feet down and, without
//!   stepping, sweep them forward together, which moves the body and its weight back from the
//!   edge (a front foot cannot reach back far enough to find ground before the body has moved);
//!   then the held foot is put down as far back as it reaches, the robot walks backwards a few
//!   step cycles, and the walk stops.

use ipc_types::msg::LegCommand;
use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};
use robot_model::config::{BodyGeometry, GaitParams};

use crate::gait::{Gait, Point, leg_bits, neutral_feet};
use crate::gait_change::{GaitChange, Stage};
use crate::known_holes::{KnownHoles, Stepper};
use crate::odometry::{LegOdometry, Pose};

/// Touch-downs a leg makes on open ground before its usual touch-down height is trusted.
const TOUCH_DOWNS_LEARNT: u32 = 3;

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
    /// Sensed foot position in the body frame (m): for a foot with ground contact, the mean of
    /// its sensed places since it landed (see `crate::observer`).
    pub foot: [f32; 3],
}

/// Feet nearer a line than this (m, the spread across their narrowest direction) make no plane
/// to judge a foot against: all on one side of the body (a lost leg and a swinging one leave
/// that), their few millimetres of sensor error would tilt it by degrees.
const PLANE_MIN_SPREAD_M: f64 = 0.03;

/// The height of `point` above the plane fitted (least squares) through `feet`, all in the body
/// frame; `None` with fewer than three feet or feet near a line.
fn height_above_plane(point: [f32; 3], feet: &[[f32; 3]]) -> Option<f32> {
    if feet.len() < 3 {
        return None;
    }
    let n = feet.len() as f64;
    let mean = |k: usize| feet.iter().map(|f| f[k] as f64).sum::<f64>() / n;
    let (mx, my, mz) = (mean(0), mean(1), mean(2));
    // z − mz = b (x − mx) + c (y − my): the normal equations of the centred fit.
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for f in feet {
        let (x, y, z) = (f[0] as f64 - mx, f[1] as f64 - my, f[2] as f64 - mz);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxz += x * z;
        syz += y * z;
    }
    // The feet's spread across their narrowest direction: the smaller eigenvalue of their
    // covariance.
    let narrow = 0.5 * (sxx + syy) - (0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy).sqrt();
    if narrow / n < PLANE_MIN_SPREAD_M * PLANE_MIN_SPREAD_M {
        return None;
    }
    let det = sxx * syy - sxy * sxy;
    let b = (sxz * syy - syz * sxy) / det;
    let c = (syz * sxx - sxz * sxy) / det;
    let ground = mz + b * (point[0] as f64 - mx) + c * (point[1] as f64 - my);
    Some((point[2] as f64 - ground) as f32)
}

/// Per leg, walking and backing off: its usual touch-down height above the plane of the
/// supporting feet (m), and how many touch-downs it has learnt from.
type TouchDownHeights = [[(f32, u32); 2]; LEG_COUNT];

/// A foot being re-placed after a hole.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Replacement {
    /// Index into the foothold offsets tried (or `None` when stepping back from a cliff).
    attempt: Option<usize>,
    /// When the leg was first commanded into step-down (s); `None` while it is still lifting
    /// or swinging.
    step_down_s: Option<f64>,
    foothold_dx: f32,
    started_s: f64,
    /// It began with a supporting foot that slipped.
    slipped: bool,
}

/// How high a supporting foot has stood against the other supporting feet.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StanceHeight {
    /// The other supporting feet, one bit per leg.
    reference: u8,
    /// The highest the foot has stood above them (m).
    highest: f32,
}

/// The body moving back over planted feet, away from a cliff.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WeightShift {
    started_s: f64,
    /// Each leg's stance progress when the shift began.
    from_progress: [f32; LEG_COUNT],
    /// The shift is over and the held foot is being put down.
    done: bool,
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
    replacing: [Option<Replacement>; LEG_COUNT],
    /// Where each foot should step back to if the ground ahead is gone: a known-safe foothold,
    /// as a fore-aft offset from its neutral place in the body frame (m).
    safe_dx: [f32; LEG_COUNT],
    /// When a front leg (L1 or R1) last stepped in a hole.
    front_hole_s: Option<f64>,
    /// Backing off from a cliff: the front leg held up, and the weight shift once every other
    /// foot is down.
    held_up: Option<usize>,
    shift: Option<WeightShift>,
    /// Walking backwards from a cliff until the step-cycle clock reaches this value.
    retreat_until: Option<f64>,
    /// The stance progress last commanded to each leg (a weight shift continues from it).
    last_progress: [f32; LEG_COUNT],
    /// Per leg: when it last stepped in a hole, and the foothold attempt that followed.
    last_attempt: [Option<(f64, usize)>; LEG_COUNT],
    prev_phase: [StepPhase; LEG_COUNT],
    /// Per leg: the foot was found perched at its last foothold.
    perched_before: [bool; LEG_COUNT],
    /// Per leg: its foot is down where a re-placement put it, and is not checked again.
    touch_down_accepted: [bool; LEG_COUNT],
    /// Per leg: its usual touch-down height above the plane of the supporting feet (m), and how
    /// many touch-downs that has learnt from, walking and (apart) backing off from a cliff.
    /// Calibration errors and the legs' places in the gait make it differ by some millimetres
    /// from leg to leg; backing off, the feet come down at the back of their reach, where the
    /// sensors' errors put them at other heights, and the few touch-downs before the weight
    /// shift do not learn enough to judge one.
    touch_down_height: TouchDownHeights,
    /// The usual touch-down heights each other gait has learnt (its usable legs as bits): the
    /// body stands elsewhere over the feet in each, which moves them by millimetres.
    gait_touch_down_heights: Vec<(u8, TouchDownHeights)>,
    /// The gait `touch_down_height` belongs to (its usable legs as bits).
    touch_down_heights_of: u8,
    /// The catch after a supporting foot slipped: the feet that were in the air step straight
    /// down (`Some(false)`) and then stand (`Some(true)`) until the walk goes on.
    catching: [Option<bool>; LEG_COUNT],
    /// When each leg began waiting at the end of its step-down for ground contact.
    waiting_since: [Option<f64>; LEG_COUNT],
    /// Per leg: its step-down time is over, but it has not yet landed (no ground contact, or not
    /// for long enough): it goes on stepping down while the clock runs, and only the next leg to
    /// lift waits for it.
    landing_late: [bool; LEG_COUNT],
    /// Per leg: ticks in a row it has had ground contact.
    contact_ticks: [u32; LEG_COUNT],
    /// The body's heading and travel from its supporting feet.
    odometry: LegOdometry,
    /// Per leg: frames in a row its supporting foot has been seen sunk below the others.
    sunk_frames: [u32; LEG_COUNT],
    /// Per leg: the highest its supporting foot has stood in this stance against the other
    /// supporting feet, while they stayed the same feet.
    stance_height: [Option<StanceHeight>; LEG_COUNT],
    /// What this tick found about the ground (holes, perches, slips, a cliff), per leg.
    findings: Vec<(Finding, Leg)>,
    /// Where the feet found holes, on the ground.
    known_holes: KnownHoles,
    /// Per leg: the foothold offset of its current step, clear of the known holes (m).
    foothold_dx: [f32; LEG_COUNT],
    /// Per leg being caught: the foothold it steps down at, if not where it is (m).
    catch_dx: [Option<f32>; LEG_COUNT],
    pub pauses: u64,
    pub step_cycles: u64,
    pub hole_replacements: u32,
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
            replacing: [None; LEG_COUNT],
            safe_dx: [0.0; LEG_COUNT],
            front_hole_s: None,
            held_up: None,
            shift: None,
            retreat_until: None,
            last_progress: [0.0; LEG_COUNT],
            last_attempt: [None; LEG_COUNT],
            prev_phase: [StepPhase::Stance; LEG_COUNT],
            touch_down_height: [[(0.0, 0); 2]; LEG_COUNT],
            gait_touch_down_heights: Vec::new(),
            touch_down_heights_of: leg_bits([true; LEG_COUNT]),
            perched_before: [false; LEG_COUNT],
            touch_down_accepted: [false; LEG_COUNT],
            catching: [None; LEG_COUNT],
            waiting_since: [None; LEG_COUNT],
            landing_late: [false; LEG_COUNT],
            contact_ticks: [0; LEG_COUNT],
            odometry: LegOdometry::default(),
            sunk_frames: [0; LEG_COUNT],
            stance_height: [None; LEG_COUNT],
            findings: Vec::with_capacity(LEG_COUNT),
            known_holes: KnownHoles::default(),
            foothold_dx: [0.0; LEG_COUNT],
            catch_dx: [None; LEG_COUNT],
            pauses: 0,
            step_cycles: 0,
            hole_replacements: 0,
        }
    }

    /// This walker, with the counts (step cycles, pauses, re-placements) of `earlier`: a walk
    /// that starts again goes on counting.
    pub fn with_counts_of(mut self, earlier: &Walker) -> Walker {
        self.step_cycles = earlier.step_cycles;
        self.pauses = earlier.pauses;
        self.hole_replacements = earlier.hole_replacements;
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

    /// A gait change holds the walk: a leg is being put down, or the body shifts.
    fn holding_for_change(&self) -> bool {
        self.change
            .is_some_and(|c| !matches!(c.stage, Stage::ToSafeMoment { .. }))
    }

    /// Leg `i` takes part in the walk now: in use, and in the gait (or being put down into it).
    fn in_walk(&self, i: usize) -> bool {
        let putting_down =
            matches!(self.change, Some(GaitChange { stage: Stage::PuttingDown { leg, .. }, .. }) if leg == i);
        self.legs_in_use[i] && (self.gait.usable[i] || putting_down)
    }

    /// The gait change's next stage, once its conditions hold.
    fn advance_change(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        let Some(change) = self.change else { return };
        let contact = |i: usize| !legs[i].alive || legs[i].ground_contact;
        match change.stage {
            Stage::ToSafeMoment { stop_at } => {
                let busy = self.state == WalkState::BackingOff
                    || self.replacing.iter().any(Option::is_some)
                    || self.catching.iter().any(Option::is_some);
                let still = matches!(self.state, WalkState::Standing | WalkState::StoppedAtCliff) || self.standing_safe;
                let at_stop = still || self.clock >= stop_at - 1e-9;
                let all_down = (0..LEG_COUNT).all(contact) && !self.landing_late.iter().any(|l| *l);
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
    fn finish_change(&mut self, change: GaitChange, now_s: f64) {
        self.change = None;
        self.gait_epoch = self.gait_epoch.wrapping_add(1);
        self.landing_late = [false; LEG_COUNT];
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
                let (old, new) = (self.touch_down_heights_of, leg_bits(gait.usable));
                self.touch_down_heights_of = new;
                self.gait_touch_down_heights.retain(|(b, _)| *b != old);
                self.gait_touch_down_heights.push((old, self.touch_down_height));
                self.touch_down_height = self
                    .gait_touch_down_heights
                    .iter()
                    .find(|(b, _)| *b == new)
                    .map_or([[(0.0, 0); 2]; LEG_COUNT], |(_, h)| *h);
                self.gait = gait;
                self.standing_safe = false;
            }
            None => {
                tracing::warn!(sim_s = now_s, usable = ?change.usable, "standing on the legs in use");
                self.gait.usable = change.usable;
                self.standing_safe = true;
            }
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

    /// The step phase and progress of leg `i` at the current clock.
    fn nominal(&self, i: usize) -> (StepPhase, f32) {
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
    fn swing_times(&self) -> (f64, f64, f64) {
        let swing_s = (self.gait.swing_fraction() * self.gait.cycle_s) as f64;
        (
            swing_s * self.params.lift_fraction as f64,
            swing_s * self.params.swing_fraction as f64,
            swing_s * self.params.step_down_fraction as f64,
        )
    }

    /// The first clock value at or after `clock` at which a leg touches down (ends its swing), so
    /// that the clock can stop there with every foot on the ground or just about to lift.
    fn next_touch_down(&self, clock: f64) -> f64 {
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
    /// the walk is held up out of the way (its sensor model reads it as a swing); a leg coming
    /// back steps down; while the walk holds for a change, every other leg stands.
    fn change_command(&self, i: usize, now_s: f64) -> Option<LegCommand> {
        if !self.in_walk(i) {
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
    fn step_at(&self, t: f64) -> (StepPhase, f32) {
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

    fn replacement_command(&self, i: usize, r: &Replacement, now_s: f64) -> LegCommand {
        let (phase, progress) = self.step_at(now_s - r.started_s);
        LegCommand {
            phase: phase as u8,
            progress,
            foothold_dx: r.foothold_dx,
            stride: self.leg_stride(i),
            ..Default::default()
        }
    }

    /// The stride of the walk: backwards while stepping back from a cliff. Footholds are offsets
    /// from half a stride ahead of a foot's neutral place in the walking direction.
    fn walking_stride(&self) -> f32 {
        if self.retreat_until.is_some() {
            -self.gait.stride_m
        } else {
            self.gait.stride_m
        }
    }

    /// Leg `i`'s stride: the walk's, lengthened on one side and shortened on the other so that
    /// the body turns back to the heading it started with (leg odometry tells how far it has
    /// turned). Walking backwards, the same correction turns the other way, so it is applied
    /// to the stride's length, not its sign.
    fn leg_stride(&self, i: usize) -> f32 {
        let stride = self.walking_stride();
        let side = if Leg::ALL[i].is_left() { 1.0 } else { -1.0 };
        let max = self.params.heading_max_correction;
        let correction = (self.params.heading_gain * self.odometry.pose().heading as f32).clamp(-max, max);
        stride + side * correction * stride.abs()
    }

    /// The foothold offset for the step leg `i` begins now: where its foot lands is predicted
    /// from where it stands, the stride, and the body's travel over the swing; if that is near
    /// a known hole, the re-placement offset that keeps it farthest away.
    fn foothold_clear_of_holes(&self, i: usize, leg: &LegObservation) -> f32 {
        if self.known_holes.is_empty() {
            return 0.0;
        }
        let p = &self.params;
        let stride = self.leg_stride(i);
        let travel = self.walking_stride() * self.gait.swing_fraction() / self.gait.duty_factor;
        let pose = self.odometry.pose();
        let landing = |dx: f32| {
            let target_dx = (0.5 * stride + dx).clamp(-p.max_foot_dx_m, p.max_foot_dx_m);
            pose.to_ground([leg.foot[0] + target_dx - leg.foot_dx + travel, leg.foot[1]])
        };
        self.known_holes
            .foothold_offset(self.stepper(i), p.known_hole_keep_out_m, &p.replace_offsets_m, landing)
    }

    /// The body's pose from leg odometry since walking began.
    pub fn odometry(&self) -> Pose {
        self.odometry.pose()
    }

    /// Leg `i`'s safe spot as a foothold offset: ground it has stood on.
    fn safe_foothold(&self, i: usize) -> f32 {
        (self.safe_dx[i] - 0.5 * self.params.stride_m).max(-self.params.max_foot_dx_m)
    }

    /// Keeps the place of leg `i`'s foot, which found the ground gone, among the known holes.
    fn remember_hole(&mut self, i: usize, legs: &[LegObservation; LEG_COUNT]) {
        let foot = legs[i].foot;
        let place = self.odometry.pose().to_ground([foot[0], foot[1]]);
        self.known_holes.remember(place, Leg::ALL[i].is_front());
    }

    /// Leg `i` as the known holes judge its footholds.
    fn stepper(&self, i: usize) -> Stepper {
        let heading = self.odometry.pose().heading;
        Stepper {
            front: Leg::ALL[i].is_front(),
            heading: [heading.cos(), heading.sin()],
        }
    }

    fn start_replacement(&mut self, i: usize, now_s: f64, attempt: Option<usize>) {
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

    /// Re-places leg `i`'s foot at `foothold_dx` (offset from its forward foothold).
    fn replace_at(&mut self, i: usize, now_s: f64, attempt: Option<usize>, foothold_dx: f32) {
        self.landing_late[i] = false;
        self.replacing[i] = Some(Replacement {
            attempt,
            foothold_dx,
            started_s: now_s,
            step_down_s: None,
            slipped: false,
        });
    }

    /// A cliff ahead: hold the front leg up and back off; once stopped, a foot that finds no
    /// ground where it can reach stays up.
    fn stop_at_cliff(&mut self, i: usize, now_s: f64) {
        self.replacing[i] = None;
        self.landing_late = [false; LEG_COUNT];
        match self.state {
            WalkState::BackingOff | WalkState::StoppedAtCliff if self.held_up.is_some_and(|h| h != i) => {
                // The other front foot too: it goes as far back as it reaches.
                self.start_replacement(i, now_s, None);
            }
            WalkState::StoppedAtCliff => {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "no ground within reach: the foot stays up");
                self.held_up = Some(i);
            }
            _ => {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "cliff ahead: backing off from the edge");
                self.findings.push((Finding::Cliff, Leg::ALL[i]));
                self.state = WalkState::BackingOff;
                self.held_up = Some(i);
            }
        }
    }

    /// The command of a leg while the robot backs off from a cliff.
    fn backing_off_command(&self, i: usize, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> LegCommand {
        if self.held_up == Some(i) {
            return LegCommand {
                phase: StepPhase::Lift as u8,
                progress: 1.0,
                stride: self.params.stride_m,
                ..Default::default()
            };
        }
        match &self.shift {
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
    fn back_off(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        if self.retreat_until.is_some() {
            return;
        }
        let down = |i: usize| Some(i) == self.held_up || !legs[i].alive || legs[i].ground_contact;
        match self.shift {
            None if self.replacing.iter().all(Option::is_none) && (0..LEG_COUNT).all(down) => {
                self.shift = Some(WeightShift {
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
                self.shift = Some(WeightShift { done: true, ..s });
                if let Some(h) = self.held_up.take() {
                    let farthest_back = -self.params.max_foot_dx_m - 0.5 * self.params.stride_m;
                    self.replace_at(h, now_s, None, farthest_back);
                }
            }
            Some(s) if s.done && self.replacing.iter().all(Option::is_none) => {
                tracing::warn!(sim_s = now_s, "every foot down: stepping back from the cliff");
                self.shift = None;
                // The gait restarts from a touch-down, where one tripod has just landed and the
                // other is about to lift.
                self.clock = self.next_touch_down(self.clock);
                self.retreat_until = Some(self.next_touch_down(self.clock + self.params.cliff_retreat_cycles as f64));
            }
            _ => {}
        }
    }

    /// A leg stepped in a hole at `now_s`.
    fn on_hole(&mut self, i: usize, now_s: f64, finding: Finding) {
        let leg = Leg::ALL[i];
        self.findings.push((finding, leg));
        // A foot that finds a hole again soon after being re-placed goes on to the next foothold.
        let window = self.params.cliff_window_cycles as f64 * self.gait.cycle_s as f64;
        let recent = self.last_attempt[i]
            .filter(|(t, _)| now_s - t <= window)
            .map(|(_, a)| a);
        let next = match self.replacing[i] {
            // Backing off from a cliff, a foot goes only backwards: to ground it has stood on.
            _ if self.state == WalkState::BackingOff => None,
            Some(Replacement { attempt: Some(a), .. }) => Some(a + 1),
            Some(Replacement { attempt: None, .. }) => None,
            None => Some(recent.map_or(0, |a| a + 1)),
        };
        if let Some(a) = next {
            self.last_attempt[i] = Some((now_s, a));
        }
        if leg.is_front() && self.retreat_until.is_none() {
            // Repeated holes at the front, on either side, mean the ground ahead is gone.
            let previous = self.front_hole_s.replace(now_s);
            if previous.is_some_and(|t| now_s - t <= window) {
                return self.stop_at_cliff(i, now_s);
            }
        }
        // Only the front legs meet ground nobody has stood on: a middle or rear foot that has
        // tried every foothold starts again from the first.
        let offsets = self.params.replace_offsets_m.len();
        let next = match next {
            Some(a) if a >= offsets && (!leg.is_front() || self.retreat_until.is_some()) => Some(a % offsets),
            other => other,
        };
        match next {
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

    /// True if leg `i` is in stance in the walk: alive, not being re-placed, not held up.
    fn in_stance(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        legs[i].alive
            && self.replacing[i].is_none()
            && self.held_up != Some(i)
            && self.prev_phase[i] == StepPhase::Stance
    }

    /// True if leg `i` stands on the ground and carries the body.
    fn supports(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        self.in_stance(i, legs) && legs[i].ground_contact
    }

    /// Leg `i` is stepping down without ground contact: true (and its wait is over) once its
    /// step-in-hole sensor fires or it has waited the step-down timeout.
    fn found_no_ground(&mut self, i: usize, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> bool {
        let since = *self.waiting_since[i].get_or_insert(now_s);
        let found_none = legs[i].step_in_hole || now_s - since > self.params.step_down_timeout_s as f64;
        if found_none {
            self.waiting_since[i] = None;
        }
        found_none
    }

    /// Foot `i`'s height above the plane through the other supporting feet (m).
    fn height_above_support(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> Option<f32> {
        let mut feet = [[0.0f32; 3]; LEG_COUNT];
        let mut n = 0;
        for j in (0..LEG_COUNT).filter(|&j| j != i && self.supports(j, legs)) {
            feet[n] = legs[j].foot;
            n += 1;
        }
        height_above_plane(legs[i].foot, &feet[..n])
    }

    /// True if foot `i`, just put down, found the ground lower than the plane under the supporting
    /// feet by more than the perch depth: it rests on the rim of a hole or an edge, and would
    /// slide off once it carries the body.
    fn perched(&mut self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        let Some(height) = self.height_above_support(i, legs) else {
            return false;
        };
        let backing_off = (self.state == WalkState::BackingOff) as usize;
        let (usual, learnt) = self.touch_down_height[i][backing_off];
        let below = usual - height;
        tracing::debug!(leg = %Leg::ALL[i], height_mm = height * 1e3, below_usual_mm = below * 1e3, "touch-down");
        // After a perch the next foothold is taken as it is: if it looks no better, the
        // difference may be the leg's, not the ground's (and it is learnt). If it slips, the slip
        // check catches it.
        let retry = std::mem::take(&mut self.perched_before[i]);
        if !retry && learnt >= TOUCH_DOWNS_LEARNT && below > self.params.perch_depth_m {
            self.perched_before[i] = true;
            return true;
        }
        // Once learnt, a touch-down higher than usual counts as at most half the perch depth
        // higher: a foot put down while the body tips over a slipped foot, or on a bump, is not
        // the leg's usual, and must not make the next ordinary touch-down look perched. (A lower
        // one is either a perch or, taken after a perch, the leg's own drift, learnt in full.)
        let weight = 1.0 / (learnt + 1).min(TOUCH_DOWNS_LEARNT * 2) as f32;
        let limit = if learnt >= TOUCH_DOWNS_LEARNT {
            0.5 * self.params.perch_depth_m
        } else {
            f32::INFINITY
        };
        let error = (height - usual).min(limit);
        self.touch_down_height[i][backing_off] = (usual + weight * error, learnt + 1);
        false
    }

    /// True if supporting foot `i` has sunk by more than the slip depth below where it stood
    /// earlier in this stance, against the other supporting feet. With three or more others, its
    /// height is taken above the plane through them, in the body frame (which needs no
    /// inclinometer: the body's tilt does not change it); with two, in the level frame against
    /// their mean. Each foot is compared with itself: a leg whose sensors read it a few
    /// millimetres low is not slipping.
    fn sank_below_support(
        &mut self,
        i: usize,
        dt: f64,
        supporting: &[bool; LEG_COUNT],
        legs: &[LegObservation; LEG_COUNT],
    ) -> bool {
        let mut feet = [[0.0f32; 3]; LEG_COUNT];
        let (mut others, mut level_sum, mut reference) = (0, 0.0, 0u8);
        for j in (0..LEG_COUNT).filter(|&j| j != i && supporting[j]) {
            feet[others] = legs[j].foot;
            level_sum += legs[j].foot_z_level;
            others += 1;
            reference |= 1 << j;
        }
        let relative = match height_above_plane(legs[i].foot, &feet[..others]) {
            Some(h) if others >= 3 => h,
            // (Three or more feet near a line, on one side of the body, leave nothing to judge
            // by: the level frame lags a body that rolls over them.)
            _ if others == 2 => legs[i].foot_z_level - level_sum / others as f32,
            _ => return false,
        };
        let forget = self.params.support_slip_m * dt as f32 / self.params.slip_window_s;
        // Another set of feet gives another reference: the sensors' errors of each foot shift
        // it by some millimetres, so the foot starts again against the new one.
        let baseline = match self.stance_height[i] {
            Some(h) if h.reference == reference => StanceHeight {
                highest: (h.highest - forget).max(relative),
                ..h
            },
            _ => StanceHeight {
                reference,
                highest: relative,
            },
        };
        self.stance_height[i] = Some(baseline);
        // A foot that stood higher than it usually lands (it came down on a body tilted towards
        // it, and lifted its corner as it was pressed down) sinks back to its usual height as it
        // takes its share of the load: not a slip. It slips below its usual height.
        let (usual, learnt) = self.touch_down_height[i][0];
        let from = if learnt >= TOUCH_DOWNS_LEARNT {
            baseline.highest.min(usual)
        } else {
            baseline.highest
        };
        relative < from - self.params.support_slip_m
    }

    /// One tick at simulation time `now_s`: the command for every leg.
    // The leg loops index by number because they call `&mut self` methods for a leg.
    #[allow(clippy::needless_range_loop)]
    pub fn tick(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> [LegCommand; LEG_COUNT] {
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
            self.replacing[i] = None;
            self.catching[i] = None;
            self.landing_late[i] = false;
            self.waiting_since[i] = None;
        }
        let dt = self.last_s.map(|t| (now_s - t).max(0.0)).unwrap_or(0.0);
        self.last_s = Some(now_s);
        self.findings.clear();
        let start = *self.start_s.get_or_insert(now_s);
        if self.state == WalkState::Standing && now_s - start >= SETTLE_S {
            self.state = WalkState::Walking;
        }
        // A leg whose processor is silent cannot be waited for: its contact is masked to true.
        let contact = |i: usize| !legs[i].alive || legs[i].ground_contact;
        for i in 0..LEG_COUNT {
            self.contact_ticks[i] = if contact(i) { self.contact_ticks[i] + 1 } else { 0 };
        }

        // Feet being re-placed: done once down with contact, or on to the next foothold.
        for i in 0..LEG_COUNT {
            let Some(step_down_s) = self.replacing[i].and_then(|r| r.step_down_s) else {
                continue;
            };
            let caught = now_s - step_down_s > self.params.step_down_timeout_s as f64;
            if contact(i) && self.perched(i, legs) {
                tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "re-placed foot is perched on an edge");
                self.on_hole(i, now_s, Finding::Perch);
            } else if contact(i) {
                self.replacing[i] = None;
                self.touch_down_accepted[i] = true;
            } else if legs[i].step_in_hole || caught {
                self.on_hole(i, now_s, Finding::Hole);
            }
        }
        // A supporting foot that lost the ground under it slipped off an edge into a hole: it is
        // re-placed like a foot that stepped in one, and may step back behind the edge. One slip
        // at a time: while a slipped foot is being caught and re-placed, the body tips with it,
        // and the feet that still stand must not be lifted for what that does to their heights.
        let recovering = self.catching.iter().any(Option::is_some)
            || (0..LEG_COUNT).any(|i| self.replacing[i].is_some_and(|r| r.slipped));
        if !recovering
            && matches!(
                self.state,
                WalkState::Walking | WalkState::Paused | WalkState::BackingOff
            )
        {
            let supporting: [bool; LEG_COUNT] = std::array::from_fn(|i| self.in_stance(i, legs));
            for i in 0..LEG_COUNT {
                if !supporting[i] {
                    self.stance_height[i] = None;
                }
                let sunk = supporting[i] && self.sank_below_support(i, dt, &supporting, legs);
                self.sunk_frames[i] = if sunk { self.sunk_frames[i] + 1 } else { 0 };
            }
            for i in (0..LEG_COUNT).filter(|&i| supporting[i]) {
                if self.sunk_frames[i] >= self.params.slip_frames.max(1) {
                    self.sunk_frames[i] = 0;
                    tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "supporting foot slipped off an edge");
                    self.safe_dx[i] = legs[i].foot_dx - self.params.stride_m;
                    self.remember_hole(i, legs);
                    // The body is about to tip over the lost foot: every foot in the air comes
                    // straight down to catch it, unless that is near a known hole (the edge the
                    // foot slipped off, for the other front foot): then down at its safe spot.
                    for j in (0..LEG_COUNT).filter(|&j| j != i && !supporting[j] && legs[j].alive) {
                        if self.replacing[j].is_none() && self.held_up != Some(j) && self.catching[j].is_none() {
                            self.catching[j] = Some(false);
                            self.landing_late[j] = false;
                            let here = self.odometry.pose().to_ground([legs[j].foot[0], legs[j].foot[1]]);
                            let clear =
                                self.known_holes
                                    .is_clear(here, self.stepper(j), self.params.known_hole_keep_out_m);
                            self.catch_dx[j] = (!clear).then(|| self.safe_foothold(j));
                        }
                    }
                    self.on_hole(i, now_s, Finding::Slip);
                    if let Some(r) = &mut self.replacing[i] {
                        r.slipped = true;
                    }
                    // The slipped foot was among every other foot's reference: they start again.
                    self.stance_height = [None; LEG_COUNT];
                }
            }
        }
        if self.state == WalkState::BackingOff && self.shift.is_none() && self.retreat_until.is_none() {
            // Before the weight shift every foot is put down; one stepping down over the edge too
            // finds a hole, and is re-placed behind it.
            for i in 0..LEG_COUNT {
                let stepping_down = self.replacing[i].is_none()
                    && self.held_up != Some(i)
                    && self.prev_phase[i] == StepPhase::StepDown
                    && !contact(i);
                if stepping_down && self.found_no_ground(i, now_s, legs) {
                    self.on_hole(i, now_s, Finding::Hole);
                }
            }
        }
        if self.state == WalkState::BackingOff {
            self.back_off(now_s, legs);
        }
        for i in 0..LEG_COUNT {
            if self.catching[i] == Some(false) && contact(i) {
                self.catching[i] = Some(true);
            }
        }
        let caught_feet_down = self.catching.iter().all(|c| *c != Some(false));
        if caught_feet_down && self.replacing.iter().all(Option::is_none) {
            self.catching = [None; LEG_COUNT];
            self.catch_dx = [None; LEG_COUNT];
        }
        let replacing = self.replacing.iter().any(Option::is_some) || self.catching.iter().any(Option::is_some);

        self.advance_change(now_s, legs);
        let retreating = self.state == WalkState::BackingOff && self.retreat_until.is_some();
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
                for i in 0..LEG_COUNT {
                    if !self.gait.usable[i] {
                        continue;
                    }
                    let u = self.gait.leg_phase(i, self.clock);
                    let touching_down = u < s && (u as f64 + dc) >= s as f64;
                    if !(touching_down || self.landing_late[i]) {
                        self.waiting_since[i] = None;
                        continue;
                    }
                    // Walking backwards from a cliff, a touch-down holds the clock as before;
                    // walking on, the clock runs on while the foot lands (`landing_late`).
                    let late_allowed = !retreating;
                    if !contact(i) {
                        if late_allowed {
                            self.landing_late[i] = true;
                        } else {
                            blocked = Some(i);
                        }
                        if self.found_no_ground(i, now_s, legs) {
                            // (Re-placing the foot, or the cliff, ends its landing.)
                            blocked = Some(i);
                            self.on_hole(i, now_s, Finding::Hole);
                        }
                    } else if late_allowed && self.contact_ticks[i] < self.params.touch_down_ticks {
                        // Down, but its planted place is not yet known well enough to judge it.
                        self.landing_late[i] = true;
                        self.waiting_since[i] = None;
                    } else if !retreating && !self.touch_down_accepted[i] && self.perched(i, legs) {
                        // (Walking backwards from a cliff, each foot comes down where it stood a
                        // step before: known ground, and a touch-down at the back of the leg's
                        // reach, whose height the forward walk has not taught.)
                        tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "foot is perched on an edge");
                        blocked = Some(i);
                        self.waiting_since[i] = None;
                        self.on_hole(i, now_s, Finding::Perch);
                    } else {
                        self.landing_late[i] = false;
                        self.waiting_since[i] = None;
                    }
                }
                // The next leg to lift waits for every leg that is still landing: the legs in the
                // air may only leave when the ones that should carry the body do.
                if blocked.is_none() && self.landing_late.iter().any(|l| *l) {
                    blocked = (0..LEG_COUNT).find(|&i| {
                        let u = self.gait.leg_phase(i, self.clock);
                        self.gait.usable[i] && !self.landing_late[i] && u >= s && u as f64 + dc >= 1.0
                    });
                }
                match blocked {
                    Some(_) if self.state == WalkState::BackingOff => {}
                    Some(_) if self.replacing.iter().any(Option::is_some) => self.state = WalkState::Paused,
                    Some(_) => {
                        self.pauses += 1;
                        self.pause_until_s = Some(now_s + self.params.pause_interval_s as f64);
                        self.state = WalkState::Paused;
                    }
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
                        if let Some(end) = self.retreat_until.filter(|end| self.clock >= *end) {
                            self.clock = end;
                            self.retreat_until = None;
                            self.state = WalkState::StoppedAtCliff;
                            tracing::warn!(sim_s = now_s, "stepped back from the cliff: the walk stops");
                        }
                        if self.clock.floor() > before {
                            self.step_cycles += 1;
                        }
                    }
                }
            }
        }

        let supporting: [Option<[f32; 3]>; LEG_COUNT] =
            std::array::from_fn(|i| self.supports(i, legs).then_some(legs[i].foot));
        self.odometry.update(&supporting);

        let mut commands: [LegCommand; LEG_COUNT] = std::array::from_fn(|i| {
            if let Some(command) = self.change_command(i, now_s) {
                return command;
            }
            if let Some(r) = &self.replacing[i] {
                return self.replacement_command(i, r, now_s);
            }
            match self.catching[i] {
                // Straight down from where the foot is (or at its safe spot).
                Some(false) => {
                    return LegCommand {
                        phase: StepPhase::StepDown as u8,
                        foothold_dx: self.catch_dx[i].unwrap_or(legs[i].foot_dx - 0.5 * self.leg_stride(i)),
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
                WalkState::BackingOff if self.retreat_until.is_some() => {}
                WalkState::BackingOff => return self.backing_off_command(i, now_s, legs),
                WalkState::StoppedAtCliff if self.held_up == Some(i) => {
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
                _ if self.landing_late[i] => (StepPhase::StepDown, 1.0),
                nominal => nominal,
            };
            LegCommand {
                phase: phase as u8,
                progress,
                foothold_dx: self.foothold_dx[i],
                stride: self.leg_stride(i),
                ..Default::default()
            }
        });
        // (A slip's place was remembered when it was found, to plan the catch.)
        for k in 0..self.findings.len() {
            let (finding, leg) = self.findings[k];
            if !matches!(finding, Finding::Cliff | Finding::Slip) {
                self.remember_hole(leg.index(), legs);
            }
        }
        for cmd in &mut commands {
            cmd.foot_shift_m = self.foot_shift;
            cmd.gait_epoch = self.gait_epoch;
        }
        for (i, cmd) in commands.iter().enumerate() {
            let phase = StepPhase::from_index(cmd.phase as usize).unwrap_or(StepPhase::Stance);
            if phase == StepPhase::Lift {
                self.touch_down_accepted[i] = false;
            }
            let begins_step = phase == StepPhase::Lift && self.prev_phase[i] == StepPhase::Stance;
            let retreating = self.state == WalkState::BackingOff && self.retreat_until.is_some();
            if begins_step && (self.state == WalkState::Walking || retreating) && self.replacing[i].is_none() {
                self.foothold_dx[i] = self.foothold_clear_of_holes(i, &legs[i]);
                if self.foothold_dx[i] != 0.0 {
                    tracing::debug!(leg = %Leg::ALL[i], foothold_dx = self.foothold_dx[i], sim_s = now_s, "stepping clear of a known hole");
                }
            }
            if begins_step && self.state == WalkState::Walking {
                // The foot held here; by the time it is down again the body has moved a stride on.
                self.safe_dx[i] = legs[i].foot_dx - self.params.stride_m;
            }
            if phase == StepPhase::StepDown
                && let Some(r) = &mut self.replacing[i]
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
        commands
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn all(contact: bool) -> [LegObservation; LEG_COUNT] {
        [LegObservation {
            alive: true,
            ground_contact: contact,
            ..Default::default()
        }; LEG_COUNT]
    }

    fn phase(c: &LegCommand) -> StepPhase {
        StepPhase::from_index(c.phase as usize).unwrap()
    }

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
            if found_hole && w.replacing[l2].is_none() && phase(&c) == StepPhase::Swing {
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

    /// Observations of six feet standing on flat ground, at their neutral places in the body frame.
    fn standing_on_flat_ground() -> [LegObservation; LEG_COUNT] {
        let body = robot_model::config::BodyGeometry::default();
        let gait = GaitParams::default();
        std::array::from_fn(|i| {
            let foot = robot_model::kinematics::LegKinematics::new(Leg::ALL[i], &body).neutral_foot(&gait);
            LegObservation {
                alive: true,
                ground_contact: true,
                foot,
                foot_z_level: foot[2],
                ..Default::default()
            }
        })
    }

    #[test]
    fn the_support_plane_gives_a_foots_height_above_the_ground_under_the_others() {
        // Feet on a plane tilted 0.1 rad about y: z = -0.09 - 0.1 x.
        let on_plane = |x: f32, y: f32| [x, y, -0.09 - 0.1 * x];
        let feet = [on_plane(0.2, 0.2), on_plane(-0.1, 0.18), on_plane(0.05, -0.2)];
        let mut low = on_plane(0.15, -0.19);
        low[2] -= 0.005;
        assert!((height_above_plane(low, &feet).unwrap() + 0.005).abs() < 1e-5);
        assert_eq!(height_above_plane(low, &feet[..2]), None, "two feet make no plane");
        let in_a_line = [[0.1, 0.0, -0.09], [0.2, 0.0, -0.09], [0.3, 0.0, -0.09]];
        assert_eq!(height_above_plane(low, &in_a_line), None);
        // The three feet of one side, a few millimetres off their line: no plane either.
        let one_side = [
            [0.16, -0.155, -0.093],
            [0.056, -0.154, -0.092],
            [-0.142, -0.152, -0.091],
        ];
        assert_eq!(height_above_plane(low, &one_side), None);
    }

    #[test]
    fn a_foot_put_down_lower_than_usual_is_perched_on_an_edge_and_re_placed() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l1 = Leg::L1.index();
        let mut t = 0.0;
        // Several steps on flat ground teach each leg its usual touch-down height; then L1's foot
        // comes down 6 mm lower than the others, on the rim of a hole.
        while t < 6.0 {
            let cmds = w.tick(t, &obs);
            let rim = t > 4.0 && phase(&cmds[l1]) == StepPhase::StepDown;
            obs[l1].foot[2] = standing_on_flat_ground()[l1].foot[2] - if rim { 0.006 } else { 0.0 };
            if w.hole_replacements > 0 {
                break;
            }
            t += DT;
        }
        assert_eq!(w.hole_replacements, 1, "the perched foot is re-placed");
        assert!(t > 4.0, "no false alarm on flat ground");
    }

    #[test]
    fn a_leg_that_reads_low_at_every_foothold_learns_it_and_walks_on() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l2 = Leg::L2.index();
        let mut t = 0.0;
        // After a few steps L2's sensed foot reads 6 mm low for good (a calibration drift, not
        // the ground): each re-placed foot stands, the leg learns its new usual height, and the
        // re-placements stop.
        let mut replaced_by_8_s = 0;
        while t < 12.0 {
            w.tick(t, &obs);
            if t > 4.0 {
                obs[l2].foot[2] = standing_on_flat_ground()[l2].foot[2] - 0.006;
            }
            if t < 8.0 {
                replaced_by_8_s = w.hole_replacements;
            }
            t += DT;
        }
        assert!(replaced_by_8_s > 0, "the low foot is re-placed at first");
        assert_eq!(w.hole_replacements, replaced_by_8_s, "then no more re-placements");
        assert!(w.step_cycles >= 6, "{}", w.step_cycles);
        assert_eq!(w.state(), WalkState::Walking);
    }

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
            } else {
                obs[l1].foot_z_level = standing_on_flat_ground()[l1].foot_z_level;
            }
            if w.state() == WalkState::BackingOff
                && phase(&cmds[r1]) == StepPhase::StepDown
                && w.replacing[r1].is_none()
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

    #[test]
    fn a_supporting_foot_that_slips_makes_the_feet_in_the_air_come_down() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let mut t = 0.0;
        let mut caught = false;
        while t < 4.0 {
            let cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
            }
            let in_air: Vec<usize> = (0..LEG_COUNT)
                .filter(|&i| phase(&cmds[i]) == StepPhase::Swing)
                .collect();
            if t > 2.0 && !in_air.is_empty() && !caught {
                // Mid-swing of one tripod, a foot of the other slips 3 cm down into a hole.
                let slipped = (0..LEG_COUNT).find(|i| phase(&cmds[*i]) == StepPhase::Stance).unwrap();
                obs[slipped].foot_z_level -= 0.03;
                obs[slipped].foot[2] -= 0.03;
                // One frame is not yet a slip (it could be noise); a few in a row are.
                let mut next = w.tick(t + DT, &obs);
                assert_eq!(phase(&next[slipped]), StepPhase::Stance, "one frame is not a slip");
                for k in 2..=GaitParams::default().slip_frames {
                    next = w.tick(t + k as f64 * DT, &obs);
                }
                t += GaitParams::default().slip_frames as f64 * DT;
                for i in in_air {
                    assert_eq!(phase(&next[i]), StepPhase::StepDown, "{} comes down", Leg::ALL[i]);
                }
                assert_ne!(
                    phase(&next[slipped]),
                    StepPhase::Stance,
                    "the slipped foot is re-placed"
                );
                caught = true;
                obs[slipped].foot_z_level += 0.03;
                obs[slipped].foot[2] += 0.03;
            }
            t += DT;
        }
        assert!(caught);
        assert!(
            w.step_cycles >= 2,
            "and then the walk goes on: {} cycles, {:?}, replacing {:?}, catching {:?}",
            w.step_cycles,
            w.state(),
            w.replacing,
            w.catching
        );
    }

    #[test]
    fn a_front_foot_caught_when_the_other_slips_off_an_edge_comes_down_at_its_safe_spot() {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let (l1, r1, l2) = (Leg::L1.index(), Leg::R1.index(), Leg::L2.index());
        let mut t = 0.0;
        while t < 4.0 {
            let cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
            }
            if t > 2.0 && phase(&cmds[r1]) == StepPhase::Swing && phase(&cmds[l1]) == StepPhase::Stance {
                // L1 slides off an edge while R1 swings forward beside it: the edge may run across
                // the front, so R1 comes down on ground it stood on, not where it is; L2, far
                // behind the edge, comes straight down.
                obs[l1].foot_z_level -= 0.03;
                obs[l1].foot[2] -= 0.03;
                let mut next = cmds;
                for k in 1..=params.slip_frames {
                    next = w.tick(t + k as f64 * DT, &obs);
                }
                assert_eq!(phase(&next[r1]), StepPhase::StepDown);
                assert_eq!(next[r1].foothold_dx, w.safe_foothold(r1));
                assert_ne!(w.safe_foothold(r1), obs[r1].foot_dx - 0.5 * w.leg_stride(r1));
                assert_eq!(phase(&next[l2]), StepPhase::StepDown);
                assert_eq!(next[l2].foothold_dx, obs[l2].foot_dx - 0.5 * w.leg_stride(l2));
                return;
            }
            t += DT;
        }
        panic!("R1 never swung while L1 stood");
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
}
