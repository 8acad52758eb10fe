//! Support and slips: the plane of the supporting feet, a foot put down lower than usual against
//! it (perched on the rim of a hole), a supporting foot that sinks below the others (slipped into
//! a hole), and the catch that follows a slip (every foot in the air comes straight down).

use ipc_types::{Finding, LEG_COUNT, Leg, StepPhase, WalkState};

use crate::gait::{leg_bits, support_margin};

use super::{LegObservation, Walker};

/// Touch-downs a leg makes on open ground before its usual touch-down height is trusted.
pub(super) const TOUCH_DOWNS_LEARNT: u32 = 3;

/// Feet nearer a line than this (m, the spread across their narrowest direction) make no plane
/// to judge a foot against: all on one side of the body (a lost leg and a swinging one leave
/// that), their few millimetres of sensor error would tilt it by degrees.
pub(super) const PLANE_MIN_SPREAD_M: f64 = 0.03;

/// How far the body's centre stands inside the support polygon of the sensed feet of `feet`
/// (leg indices), in the body frame (m): [`support_margin`] of their places.
pub(super) fn margin_of_feet(legs: &[LegObservation; LEG_COUNT], feet: impl Iterator<Item = usize>) -> f32 {
    let (mut places, mut n) = ([[0.0f32; 2]; LEG_COUNT], 0);
    for j in feet {
        places[n] = [legs[j].foot[0], legs[j].foot[1]];
        n += 1;
    }
    support_margin(&places[..n])
}

/// The height of `point` above the plane fitted (least squares) through `feet`, all in the body
/// frame; `None` with fewer than three feet or feet near a line.
pub(super) fn height_above_plane(point: [f32; 3], feet: &[[f32; 3]]) -> Option<f32> {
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

/// How high a supporting foot has stood against the other supporting feet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct StanceHeight {
    /// The other supporting feet, one bit per leg.
    pub(super) reference: u8,
    /// The highest the foot has stood above them (m).
    pub(super) highest: f32,
}

/// Touch-downs over which a leg's scatter about its usual touch-down height is averaged
/// (exponentially, from none): the sensors' noise does not change from step to step, so it is
/// learnt over many, and the first few, whose mean would swing with each, move it only a little.
const SCATTER_TOUCH_DOWNS: f32 = 16.0;

/// A leg's usual touch-down height above the plane of the supporting feet.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct TouchDownHeight {
    /// The usual height (m).
    pub(super) usual: f32,
    /// Touch-downs it has learnt from.
    pub(super) learnt: u32,
    /// Mean square of the touch-downs' differences from the usual height (m²): how noisy the
    /// sensed heights of this leg are.
    pub(super) scatter_m2: f32,
    /// The first touch-downs' heights (m), whose median is the usual height until it is learnt.
    pub(super) first: [f32; TOUCH_DOWNS_LEARNT as usize],
}

impl TouchDownHeight {
    /// How far below its usual height this leg's foot must stand to be perched: the perch depth,
    /// or `factor` times the leg's scatter where its sensors are noisier than that allows for.
    pub(super) fn perch_depth_m(&self, depth_m: f32, factor: f32) -> f32 {
        depth_m.max(factor * self.scatter_m2.sqrt())
    }

    /// Learns a `height` that was not a perch, judged against the perch depth `depth_m`.
    ///
    /// Once learnt, a height above the usual counts as at most half the perch depth higher: a
    /// foot put down while the body tips over a slipped foot, or on a bump, is not the leg's
    /// usual, and must not make the next ordinary one look perched. (A lower one is either a
    /// perch or, taken after a perch, the leg's own drift, learnt in full.) The scatter is learnt
    /// from the heights after the first few (those teach the usual height), each difference
    /// bounded by the perch depth so that one odd height does not desensitise the check.
    ///
    /// The first few set the usual height by their median: one odd landing among them (a foot
    /// put down as the body shifts to a new gait, with its contact decided 3 cm up) must not make
    /// every ordinary one after it look perched.
    pub(super) fn learn(&mut self, height: f32, depth_m: f32) {
        if let Some(slot) = self.first.get_mut(self.learnt as usize) {
            *slot = height;
            self.learnt += 1;
            let mut first = self.first;
            let first = &mut first[..self.learnt as usize];
            first.sort_by(f32::total_cmp);
            let n = first.len();
            self.usual = if n % 2 == 1 {
                first[n / 2]
            } else {
                0.5 * (first[n / 2 - 1] + first[n / 2])
            };
            return;
        }
        let learnt = self.learnt >= TOUCH_DOWNS_LEARNT;
        let weight = 1.0 / (self.learnt + 1).min(TOUCH_DOWNS_LEARNT * 2) as f32;
        let limit = if learnt { 0.5 * depth_m } else { f32::INFINITY };
        if learnt {
            let e = (height - self.usual).clamp(-depth_m, depth_m);
            self.scatter_m2 += (e * e - self.scatter_m2) / SCATTER_TOUCH_DOWNS;
        }
        self.usual += weight * (height - self.usual).min(limit);
        self.learnt += 1;
    }
}

/// Where a leg's usual touch-down height is learnt and judged: walking (`TOUCH_DOWN`), and
/// backing off from a cliff (`BACKING_OFF`).
pub(super) const TOUCH_DOWN: usize = 0;
pub(super) const BACKING_OFF: usize = 1;

/// Per leg, in each of those: its usual touch-down height.
pub(super) type TouchDownHeights = [[TouchDownHeight; 2]; LEG_COUNT];

/// A touch-down judged against its leg's usual height.
#[derive(Debug, Clone, Copy)]
struct TouchDownJudgement {
    /// Where the usual height is learnt ([`TOUCH_DOWN`] or [`BACKING_OFF`]).
    at: usize,
    /// The foot's height above the plane of the supporting feet (m).
    height: f32,
    /// How far that is below the usual height (m), and the perch depth (m).
    below: f32,
    depth: f32,
    /// There is a usual height to judge by (learnt, or the gait before's).
    judged: bool,
    /// Below it by more than the perch depth, and not the foothold taken after a perch.
    looks_perched: bool,
}

/// A supporting leg that gave way under the body (`Walker::check_legs_giving_way`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct GaveWay {
    /// When (s).
    since_s: f64,
    /// Its test step has begun: once the feet in the air are down, it steps at its place while
    /// every other foot stands.
    stepped: bool,
}

/// The support plane's memory and the catch after a slip.
#[derive(Debug, Clone)]
pub(super) struct Support {
    /// Per leg: the foot was found perched at its last foothold.
    pub(super) perched_before: [bool; LEG_COUNT],
    /// Per leg: its touch-down looked perched on the mean of its first frames, and waits for a
    /// second look on later ones.
    pub(super) perch_suspected: [bool; LEG_COUNT],
    /// Per leg: how far below its usual height its foot landed this stance (m), if it was
    /// judged at its touch-down.
    pub(super) landed_below: [Option<f32>; LEG_COUNT],
    /// Per leg: its usual touch-down height above the plane of the supporting feet (m), and how
    /// many touch-downs that has learnt from, walking and (apart) backing off from a cliff.
    /// Calibration errors and the legs' places in the gait make it differ by some millimetres
    /// from leg to leg; backing off, the feet come down at the back of their reach, where the
    /// sensors' errors put them at other heights, and the few touch-downs before the weight
    /// shift do not learn enough to judge one.
    pub(super) touch_down_height: TouchDownHeights,
    /// The usual touch-down heights each other gait has learnt (its usable legs as bits): the
    /// body stands elsewhere over the feet in each, which moves them by millimetres.
    pub(super) gait_touch_down_heights: Vec<(u8, TouchDownHeights)>,
    /// The gait `touch_down_height` belongs to (its usable legs as bits).
    pub(super) touch_down_heights_of: u8,
    /// Per leg, walking and backing off: the usual touch-down height of the gait the walk came
    /// from, that a touch-down is judged against (with `gait.perch_new_gait_allowance_m` more
    /// depth) until this gait has learnt its own. Without it the first touch-downs of a new gait
    /// went unjudged, and a foot come down deep in a hole's corner carried the body.
    pub(super) prior_touch_down_height: [[Option<TouchDownHeight>; 2]; LEG_COUNT],
    /// Per leg: how many ground-contact sensors its touch-down heights were learnt with.
    pub(super) contact_sensors: [u8; LEG_COUNT],
    /// The catch after a supporting foot slipped: the feet that were in the air step straight
    /// down (`Some(false)`) and then stand (`Some(true)`) until the walk goes on.
    pub(super) catching: [Option<bool>; LEG_COUNT],
    /// Per leg: frames in a row its supporting foot has been seen sunk below the others.
    pub(super) sunk_frames: [u32; LEG_COUNT],
    /// Per leg: the highest its supporting foot has stood in this stance against the other
    /// supporting feet, while they stayed the same feet.
    pub(super) stance_height: [Option<StanceHeight>; LEG_COUNT],
    /// Per leg being caught: the foothold it steps down at, if not where it is (m).
    pub(super) catch_dx: [Option<f32>; LEG_COUNT],
    /// Per leg being caught: a front foot come straight down beyond an edge a front foot found,
    /// probing the drop there (finding no ground makes it a hole).
    pub(super) catch_probes_drop: [bool; LEG_COUNT],
    /// Per leg: its leg-proc was heard from on the last tick.
    pub(super) heard: [bool; LEG_COUNT],
    /// Per leg: its leg-proc fell silent while the leg was in the walk, and the walk holds
    /// (every other foot down) until the lesion takes the leg out or it is heard from again.
    pub(super) silent_in_walk: [bool; LEG_COUNT],
    /// Per leg: the lowest its supporting foot has stood in this stance (body frame, the planted
    /// foot's mean) (m).
    lowest_in_stance: [Option<f32>; LEG_COUNT],
    /// Per leg: frames in a row its supporting foot has stood more than `gait.give_way_m` above
    /// that.
    rising_frames: [u32; LEG_COUNT],
    /// Per leg: frames in a row its supporting shoulder's servo has driven as hard as it can.
    saturated_frames: [u32; LEG_COUNT],
    /// Per leg: it gave way under the body, and the walk holds for it.
    pub(super) gave_way: [Option<GaveWay>; LEG_COUNT],
}

impl Support {
    pub(super) fn new() -> Self {
        Support {
            perched_before: [false; LEG_COUNT],
            perch_suspected: [false; LEG_COUNT],
            landed_below: [None; LEG_COUNT],
            touch_down_height: [[TouchDownHeight::default(); 2]; LEG_COUNT],
            gait_touch_down_heights: Vec::new(),
            touch_down_heights_of: leg_bits([true; LEG_COUNT]),
            prior_touch_down_height: [[None; 2]; LEG_COUNT],
            contact_sensors: [0; LEG_COUNT],
            catching: [None; LEG_COUNT],
            sunk_frames: [0; LEG_COUNT],
            stance_height: [None; LEG_COUNT],
            catch_dx: [None; LEG_COUNT],
            catch_probes_drop: [false; LEG_COUNT],
            heard: [false; LEG_COUNT],
            silent_in_walk: [false; LEG_COUNT],
            lowest_in_stance: [None; LEG_COUNT],
            rising_frames: [0; LEG_COUNT],
            saturated_frames: [0; LEG_COUNT],
            gave_way: [None; LEG_COUNT],
        }
    }

    /// The walk changes to the gait on the legs `new` (as bits): the usual touch-down heights
    /// learnt on the gait it leaves are kept for it, and those learnt before on the new one are
    /// taken up again. Each leg's height learnt on the gait it leaves (or, not learnt there, its
    /// prior there) is its prior on the new one.
    pub(super) fn change_gait(&mut self, new: u8) {
        for (prior, left) in self.prior_touch_down_height.iter_mut().zip(&self.touch_down_height) {
            for (p, h) in prior.iter_mut().zip(left) {
                if h.learnt >= TOUCH_DOWNS_LEARNT {
                    *p = Some(*h);
                }
            }
        }
        let old = std::mem::replace(&mut self.touch_down_heights_of, new);
        self.gait_touch_down_heights.retain(|(b, _)| *b != old);
        self.gait_touch_down_heights.push((old, self.touch_down_height));
        self.touch_down_height = self
            .gait_touch_down_heights
            .iter()
            .find(|(b, _)| *b == new)
            .map_or([[TouchDownHeight::default(); 2]; LEG_COUNT], |(_, h)| *h);
    }

    /// Takes note of how many ground-contact sensors each leg decides contact with. A leg whose
    /// number changed (a sensor declared broken, or working again: the leg-proc's reconfiguration)
    /// has its usual touch-down heights learnt anew, in every gait: with fewer sensors contact
    /// is decided later, its foot pressed further down, and with more earlier, so the heights
    /// learnt before would make ordinary landings look perched.
    pub(super) fn follow_contact_sensors(&mut self, legs: &[LegObservation; LEG_COUNT]) {
        for (i, leg) in legs.iter().enumerate() {
            if !leg.alive || leg.contact_sensors == 0 || leg.contact_sensors == self.contact_sensors[i] {
                continue;
            }
            if self.contact_sensors[i] != 0 {
                self.touch_down_height[i] = [TouchDownHeight::default(); 2];
                for (_, heights) in &mut self.gait_touch_down_heights {
                    heights[i] = [TouchDownHeight::default(); 2];
                }
                self.prior_touch_down_height[i] = [None; 2];
                self.landed_below[i] = None;
            }
            self.contact_sensors[i] = leg.contact_sensors;
        }
    }
}

impl Walker {
    /// True if leg `i` is in stance in the walk: alive, not being re-placed, not held up.
    pub(super) fn in_stance(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        legs[i].alive
            && self.footholds.replacing[i].is_none()
            && self.cliff.held_up != Some(i)
            && self.prev_phase[i] == StepPhase::Stance
    }

    /// True if leg `i` stands on the ground and carries the body.
    pub(super) fn supports(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        self.in_stance(i, legs) && legs[i].ground_contact
    }

    /// Leg `i` is stepping down without ground contact: true (and its wait is over) once its
    /// step-in-hole sensor fires or it has waited the step-down timeout.
    pub(super) fn found_no_ground(&mut self, i: usize, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> bool {
        let since = *self.waiting_since[i].get_or_insert(now_s);
        let found_none = legs[i].step_in_hole || now_s - since > self.params.step_down_timeout_s as f64;
        if found_none {
            self.waiting_since[i] = None;
        }
        found_none
    }

    /// Foot `i`'s height above the plane through the other supporting feet (m).
    pub(super) fn height_above_support(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> Option<f32> {
        let mut feet = [[0.0f32; 3]; LEG_COUNT];
        let mut n = 0;
        for j in (0..LEG_COUNT).filter(|&j| j != i && self.supports(j, legs)) {
            feet[n] = legs[j].foot;
            n += 1;
        }
        height_above_plane(legs[i].foot, &feet[..n])
    }

    /// How far below its usual height a leg's foot must stand to be perched (`known`: that
    /// leg's usual height and scatter).
    fn perch_depth_m(&self, known: &TouchDownHeight) -> f32 {
        known.perch_depth_m(self.params.perch_depth_m, self.params.perch_scatter_factor)
    }

    /// The height leg `i`'s foot usually lands at (at [`TOUCH_DOWN`] or [`BACKING_OFF`]) and the
    /// perch depth below it (m): learnt on this gait, or, until it is, the gait before's with
    /// `gait.perch_new_gait_allowance_m` more depth (the body stood elsewhere over the feet
    /// there); `None` if neither is learnt.
    fn usual_touch_down(&self, i: usize, at: usize) -> Option<(f32, f32)> {
        let known = self.support.touch_down_height[i][at];
        if known.learnt >= TOUCH_DOWNS_LEARNT {
            return Some((known.usual, self.perch_depth_m(&known)));
        }
        let prior = self.support.prior_touch_down_height[i][at]?;
        Some((
            prior.usual,
            self.perch_depth_m(&prior) + self.params.perch_new_gait_allowance_m,
        ))
    }

    /// Foot `i`'s touch-down judged against its leg's usual height; `None` where no plane can be
    /// fitted.
    fn touch_down_judgement(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> Option<TouchDownJudgement> {
        let height = self.height_above_support(i, legs)?;
        let at = if self.state == WalkState::BackingOff {
            BACKING_OFF
        } else {
            TOUCH_DOWN
        };
        let known = self.support.touch_down_height[i][at];
        let usual = self.usual_touch_down(i, at);
        let (below, depth) = usual.map_or((0.0, self.perch_depth_m(&known)), |(u, d)| (u - height, d));
        // After a perch the next foothold is taken as it is: if it looks no better, the
        // difference may be the leg's, not the ground's (and it is learnt). If it slips, the slip
        // check catches it.
        let looks_perched = !self.support.perched_before[i] && usual.is_some() && below > depth;
        Some(TouchDownJudgement {
            at,
            height,
            below,
            depth,
            judged: usual.is_some(),
            looks_perched,
        })
    }

    /// True while foot `i`, down for fewer than `perch_confirm_ticks` frames, looked perched on
    /// the mean of its first frames: it waits for a second look on later frames before
    /// [`Walker::perched`] decides.
    pub(super) fn awaits_second_look(&mut self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        if self.contact_ticks[i] >= self.params.perch_confirm_ticks {
            return false;
        }
        if !self.support.perch_suspected[i] && self.touch_down_judgement(i, legs).is_some_and(|j| j.looks_perched) {
            tracing::debug!(leg = %Leg::ALL[i], "touch-down looks perched: a second look on later frames");
            self.support.perch_suspected[i] = true;
        }
        self.support.perch_suspected[i]
    }

    /// True if foot `i`, just put down, found the ground lower than the plane under the supporting
    /// feet by more than the perch depth: it rests on the rim of a hole or an edge, and would
    /// slide off once it carries the body. A touch-down that is not perched teaches the leg its
    /// usual height.
    pub(super) fn perched(&mut self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        self.support.perch_suspected[i] = false;
        let Some(j) = self.touch_down_judgement(i, legs) else {
            return false;
        };
        tracing::debug!(leg = %Leg::ALL[i], height_mm = j.height * 1e3, below_usual_mm = j.below * 1e3, "touch-down");
        self.support.perched_before[i] = j.looks_perched;
        if j.looks_perched {
            return true;
        }
        self.support.touch_down_height[i][j.at].learn(j.height, j.depth);
        self.support.landed_below[i] = j.judged.then_some(j.below);
        false
    }

    /// True if supporting foot `i`, about to carry the body as the legs it shares the ground
    /// with lift, stands lower than it usually lands by more than the perch depth, having landed
    /// lower than usual by more than half of it. A foot put down on the rim of a hole lands a
    /// little low, within the perch depth, and slides in as it takes its share of the load; once
    /// the others are up, the body tips with it before the slip check sees it. (A foot whose
    /// contact was decided a few millimetres above the ground comes down as far in its stance,
    /// but it landed no lower than usual. A re-placed foot taken as it is, after a perch, is not
    /// judged again.)
    pub(super) fn sinking_before_lift(&self, i: usize, legs: &[LegObservation; LEG_COUNT]) -> bool {
        if self.footholds.touch_down_accepted[i] || !self.supports(i, legs) {
            return false;
        }
        let Some(height) = self.height_above_support(i, legs) else {
            return false;
        };
        let Some((usual, depth)) = self.usual_touch_down(i, TOUCH_DOWN) else {
            return false;
        };
        let below = usual - height;
        tracing::debug!(leg = %Leg::ALL[i], height_mm = height * 1e3, below_usual_mm = below * 1e3, "before the others lift");
        let landed_low = self.support.landed_below[i].is_some_and(|b| b > 0.5 * depth);
        landed_low && below > depth
    }

    /// True if supporting foot `i` has sunk by more than the slip depth below where it stood
    /// earlier in this stance, against the other supporting feet. With three or more others, its
    /// height is taken above the plane through them, in the body frame (which needs no
    /// inclinometer: the body's tilt does not change it); with two, in the quick level frame
    /// (`LegObservation::foot_z_quick`) against their mean: a foot sliding off a rim tips the body
    /// with it, which the filtered inclinometer alone shows only once the body is nearly down.
    /// Each foot is compared with itself: a leg whose sensors read it a few millimetres low is
    /// not slipping.
    pub(super) fn sank_below_support(
        &mut self,
        i: usize,
        dt: f64,
        supporting: &[bool; LEG_COUNT],
        legs: &[LegObservation; LEG_COUNT],
    ) -> bool {
        let mut feet = [[0.0f32; 3]; LEG_COUNT];
        let (mut others, mut level_sum, mut reference) = (0, 0.0, 0u8);
        // The others' plane is the ground the feet with contact stand on (one still landing, its
        // contact not decided, is not yet on it).
        for j in (0..LEG_COUNT).filter(|&j| j != i && supporting[j] && legs[j].ground_contact) {
            feet[others] = legs[j].foot;
            level_sum += legs[j].foot_z_quick;
            others += 1;
            reference |= 1 << j;
        }
        let relative = match height_above_plane(legs[i].foot, &feet[..others]) {
            Some(h) if others >= 3 => h,
            // (Three or more feet near a line, on one side of the body, leave nothing to judge
            // by: the level frame lags a body that rolls over them.)
            _ if others == 2 => legs[i].foot_z_quick - level_sum / others as f32,
            _ => return false,
        };
        let forget = self.params.support_slip_m * dt as f32 / self.params.slip_window_s;
        // How high the foot stands is learnt only while it has ground contact: a foot commanded
        // into stance whose contact decision comes a few frames late (or chatters as it lands)
        // is still coming down, and its height above the others then is no ground it stood on.
        let contact = legs[i].ground_contact;
        // Another set of feet gives another reference: the sensors' errors of each foot shift
        // it by some millimetres, so the foot starts again against the new one.
        let baseline = match self.support.stance_height[i] {
            Some(h) if h.reference == reference => StanceHeight {
                highest: if contact {
                    (h.highest - forget).max(relative)
                } else {
                    h.highest - forget
                },
                ..h
            },
            _ if !contact => return false,
            _ => StanceHeight {
                reference,
                highest: relative,
            },
        };
        self.support.stance_height[i] = Some(baseline);
        // A foot that stood higher than it usually lands (it came down on a body tilted towards
        // it, and lifted its corner as it was pressed down) sinks back to its usual height as it
        // takes its share of the load: not a slip. It slips below its usual height.
        let known = self.support.touch_down_height[i][TOUCH_DOWN];
        let from = if known.learnt >= TOUCH_DOWNS_LEARNT {
            baseline.highest.min(known.usual)
        } else {
            baseline.highest
        };
        relative < from - self.params.support_slip_m
    }

    /// A supporting foot that lost the ground under it slipped off an edge into a hole: it is
    /// re-placed like a foot that stepped in one, and may step back behind the edge. One slip at
    /// a time: while a slipped foot is being caught and re-placed, the body tips with it, and the
    /// feet that still stand must not be lifted for what that does to their heights.
    pub(super) fn check_slips(&mut self, now_s: f64, dt: f64, legs: &[LegObservation; LEG_COUNT]) {
        let recovering = self.support.catching.iter().any(Option::is_some)
            || (0..LEG_COUNT).any(|i| self.footholds.replacing[i].is_some_and(|r| r.slipped));
        if recovering
            || !matches!(
                self.state,
                WalkState::Walking | WalkState::Paused | WalkState::BackingOff
            )
        {
            return;
        }
        let supporting: [bool; LEG_COUNT] = std::array::from_fn(|i| self.in_stance(i, legs));
        for i in 0..LEG_COUNT {
            if !supporting[i] {
                self.support.stance_height[i] = None;
            }
            // A foot that slides off a rim leaves its load behind. One that sinks against the
            // others while it still carries load stands where it stood: one of the others rose
            // (the body tipping off a foot that left the ground before its contact decision
            // said so).
            let loaded = legs[i].foot_load_n.is_some_and(|l| l > self.params.slip_load_n);
            let sunk = supporting[i] && self.sank_below_support(i, dt, &supporting, legs) && !loaded;
            self.support.sunk_frames[i] = if sunk { self.support.sunk_frames[i] + 1 } else { 0 };
        }
        for i in (0..LEG_COUNT).filter(|&i| supporting[i]) {
            if self.support.sunk_frames[i] >= self.params.slip_frames.max(1) {
                self.support.sunk_frames[i] = 0;
                tracing::info!(leg = %Leg::ALL[i], sim_s = now_s, "supporting foot slipped off an edge");
                self.footholds.safe_dx[i] = legs[i].foot_dx - self.params.stride_m;
                self.remember_hole(i, legs);
                self.catch_feet_in_the_air(i, &supporting, legs);
                self.on_hole(i, now_s, Finding::Slip);
                if let Some(r) = &mut self.footholds.replacing[i] {
                    r.slipped = true;
                }
                // The slipped foot was among every other foot's reference: they start again.
                self.support.stance_height = [None; LEG_COUNT];
            }
        }
    }

    /// The body is about to tip over the lost support of leg `lost`: every foot in the air comes
    /// straight down to catch it, unless that is near a known hole (the edge a foot slipped off,
    /// for the other front foot): then down at its safe spot. A front foot already ahead of an
    /// edge a front foot found, and below the ground the others stand on, is in the drop if the
    /// edge runs across the front: it comes straight down too and probes there (finding the
    /// cliff, or the ground), for on its way back to its safe spot it would sweep into the edge's
    /// wall and hang on the rim.
    fn catch_feet_in_the_air(
        &mut self,
        lost: usize,
        supporting: &[bool; LEG_COUNT],
        legs: &[LegObservation; LEG_COUNT],
    ) {
        // The ground in the level frame: the mean height of the feet that still stand.
        let (sum, standing) = (0..LEG_COUNT)
            .filter(|&k| k != lost && supporting[k])
            .fold((0.0, 0), |(sum, n), k| (sum + legs[k].foot_z_level, n + 1));
        let ground = (standing > 0).then(|| sum / standing as f32);
        for j in (0..LEG_COUNT).filter(|&j| j != lost && !supporting[j] && legs[j].alive) {
            if self.footholds.replacing[j].is_none()
                && self.cliff.held_up != Some(j)
                && self.support.catching[j].is_none()
            {
                self.support.catching[j] = Some(false);
                self.landing_late[j] = None;
                self.waiting_since[j] = None;
                let here = self.odometry.pose().to_ground([legs[j].foot[0], legs[j].foot[1]]);
                let (holes, stepper, keep_out) = (
                    &self.footholds.known_holes,
                    self.stepper(j),
                    self.params.known_hole_keep_out_m,
                );
                let below_ground = ground.is_some_and(|g| legs[j].foot_z_level < g);
                let in_drop = below_ground && holes.beyond_front_edge(here, stepper, keep_out);
                let to_safe_spot = !holes.is_clear(here, stepper, keep_out) && !in_drop;
                self.support.catch_dx[j] = to_safe_spot.then(|| self.safe_foothold(j));
                self.support.catch_probes_drop[j] = in_drop;
            }
        }
    }

    /// A leg-proc that falls silent leaves its leg limp: if the leg carried the body, the body
    /// tips over its corner at once, long before the lesion takes the leg out of the gait (its
    /// injury messages are missed for a deadline first). So when a leg in the walk that carried
    /// the body (or was landing to) falls silent, every foot in the air comes down as after a
    /// slip, and the walk holds, every other foot down, until the leg is out of the walk or heard
    /// from again. A leg that falls silent in the air is left to the lesion: its partners carry
    /// the body. (A status that is only late
    /// is stood in for by the last one, `timing.paced_silent_after_s`: that is not silence.)
    /// `heard`: the leg-procs heard from this tick, before legs out of the walk are masked. True
    /// while the walk holds for a silent leg.
    pub(super) fn check_silent_legs(
        &mut self,
        now_s: f64,
        heard: [bool; LEG_COUNT],
        legs: &[LegObservation; LEG_COUNT],
    ) -> bool {
        let walking = matches!(self.state, WalkState::Walking | WalkState::Paused);
        for (i, &heard_now) in heard.iter().enumerate() {
            if heard_now || !self.in_walk(i) {
                self.support.silent_in_walk[i] = false;
            } else if self.support.heard[i] && walking && !self.support.silent_in_walk[i] && self.carried_body(i) {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, "leg-proc silent: every foot comes down and the walk holds for its lesion");
                self.support.silent_in_walk[i] = true;
                let supporting: [bool; LEG_COUNT] = std::array::from_fn(|j| self.in_stance(j, legs));
                self.catch_feet_in_the_air(i, &supporting, legs);
            }
        }
        self.support.heard = heard;
        self.support.silent_in_walk.iter().any(|s| *s)
    }

    /// A supporting leg whose actuator is lost gives way under the body: its servo no longer holds
    /// the foot's place against the load, and the foot rises towards the body (the shoulder
    /// folds) while the body's corner drops. A rear leg lost so with its tripod alone on the
    /// ground has the body down some 0.1 s after it starts to fold, long before its leg's network
    /// declares its sensors broken. So a supporting foot that stands more than `gait.give_way_m`
    /// above the lowest it stood in this stance for `gait.give_way_frames` frames makes every
    /// foot in the air come down as after a slip, and the walk holds, every other foot down, for
    /// `gait.give_way_hold_s`: the leg's network judges the joints that folded, and the lesion
    /// takes the leg out of the walk. If it has not, the leg then steps at its place while the
    /// others stand (standing, a lost front shoulder may show nothing; its swing does), and the
    /// walk goes on once it is down: a working leg whose servo only gave more than usual is
    /// walked on with. A working leg's servo gives as the load moves onto its tripod: up to
    /// 16 mm (a middle leg, 1 count) and 19 mm (2 counts) on the default world. True while the
    /// walk holds for a leg that gave way.
    pub(super) fn check_legs_giving_way(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) -> bool {
        // (Not in a safe stand: every foot is down there, and the fewer legs strain by design;
        // a leg held for giving way there would step, and hold the return to a gait for good.)
        let walking = matches!(self.state, WalkState::Walking | WalkState::Paused) && !self.standing_safe;
        let supporting: [bool; LEG_COUNT] = std::array::from_fn(|i| self.in_stance(i, legs));
        let feet_caught = self.caught_feet_down();
        // With every foot down, each carries a share of the body that a working servo holds
        // without driving flat out.
        let all_down = (0..LEG_COUNT).all(|i| !self.in_walk(i) || self.supports(i, legs));
        for i in 0..LEG_COUNT {
            if let Some(g) = self.support.gave_way[i] {
                let held = now_s - g.since_s >= self.params.give_way_hold_s as f64;
                let stepped = g.stepped && self.footholds.replacing[i].is_none();
                if stepped || !self.in_walk(i) {
                    self.support.gave_way[i] = None;
                } else if !g.stepped && held && feet_caught && self.footholds.replacing[i].is_none() {
                    self.replace_at(i, now_s, None, self.foothold_where_it_stands(i, &legs[i]));
                    self.support.gave_way[i] = Some(GaveWay { stepped: true, ..g });
                }
            }
            let planted = walking && self.supports(i, legs) && self.support.gave_way[i].is_none();
            if !planted {
                self.support.lowest_in_stance[i] = None;
                self.support.rising_frames[i] = 0;
                self.support.saturated_frames[i] = 0;
                continue;
            }
            let lowest = self.support.lowest_in_stance[i].map_or(legs[i].foot[2], |z| z.min(legs[i].foot[2]));
            self.support.lowest_in_stance[i] = Some(lowest);
            let rise = legs[i].foot[2] + legs[i].foot_z_above_mean - lowest;
            self.support.rising_frames[i] = if rise > self.params.give_way_m {
                self.support.rising_frames[i] + 1
            } else {
                0
            };
            self.support.saturated_frames[i] = if all_down && legs[i].shoulder_duty.abs() >= self.params.give_way_duty {
                self.support.saturated_frames[i] + 1
            } else {
                0
            };
            let rising = self.support.rising_frames[i] >= self.params.give_way_frames.max(1);
            let straining = self.support.saturated_frames[i] >= self.params.give_way_saturated_frames.max(1);
            if rising || straining {
                tracing::warn!(leg = %Leg::ALL[i], sim_s = now_s, rise_mm = rise * 1e3, straining, "supporting leg gives way: every foot comes down, and it steps while the others stand");
                self.support.gave_way[i] = Some(GaveWay {
                    since_s: now_s,
                    stepped: false,
                });
                self.support.rising_frames[i] = 0;
                self.support.saturated_frames[i] = 0;
                self.legs_given_way += 1;
                self.catch_feet_in_the_air(i, &supporting, legs);
            }
        }
        self.support.gave_way.iter().any(Option::is_some)
    }

    /// Leg `i` can no longer carry the body and the walk holds for its lesion: its leg-proc fell
    /// silent, or it gave way under the body.
    pub(super) fn lost_in_walk(&self, i: usize) -> bool {
        self.support.silent_in_walk[i] || self.support.gave_way[i].is_some()
    }

    /// Every foot caught after a slip (or for a lost leg) is down: none is still stepping down.
    pub(super) fn caught_feet_down(&self) -> bool {
        !self.support.catching.contains(&Some(false))
    }

    /// True if leg `i` carried the body on the last tick or was landing to carry it (in stance or
    /// stepping down in the walk), whether or not it is heard from now.
    fn carried_body(&self, i: usize) -> bool {
        self.footholds.replacing[i].is_none()
            && self.cliff.held_up != Some(i)
            && matches!(self.prev_phase[i], StepPhase::Stance | StepPhase::StepDown)
    }

    /// A front foot caught while probing the drop beyond an edge that finds no ground there (its
    /// step-in-hole sensor, or the step-down timeout) has found the edge: the other front foot's
    /// drop, found just before, makes it a cliff. (Any other caught foot that bottoms out its
    /// probe waits for the ground: the body tipping over a lost support can lift a foot's side
    /// off the ground for a moment, and it settles back onto it.)
    pub(super) fn check_caught_feet(&mut self, now_s: f64, legs: &[LegObservation; LEG_COUNT]) {
        for i in 0..LEG_COUNT {
            let probing = self.support.catching[i] == Some(false) && self.support.catch_probes_drop[i];
            if probing && !legs[i].contact() && self.found_no_ground(i, now_s, legs) {
                self.support.catching[i] = None;
                self.support.catch_dx[i] = None;
                self.support.catch_probes_drop[i] = false;
                self.on_hole(i, now_s, Finding::Hole);
            }
        }
    }

    /// The catch after a slip: a foot stepping straight down stands once it has contact, and the
    /// catch ends once every caught foot is down and no foot is being re-placed. True while a
    /// foot is being re-placed or caught (the clock then waits).
    pub(super) fn settle_catches(&mut self, legs: &[LegObservation; LEG_COUNT]) -> bool {
        for (catching, leg) in self.support.catching.iter_mut().zip(legs) {
            if *catching == Some(false) && leg.contact() {
                *catching = Some(true);
            }
        }
        let caught_feet_down = self.caught_feet_down();
        // Caught feet stand while the walk holds for a lost leg or a gait change waits for
        // every foot down (the clock may stand mid-swing: walking on would lift them again).
        let held = (0..LEG_COUNT).any(|i| self.lost_in_walk(i)) || self.at_safe_moment();
        if caught_feet_down && self.footholds.replacing.iter().all(Option::is_none) && !held {
            self.support.catching = [None; LEG_COUNT];
            self.support.catch_dx = [None; LEG_COUNT];
            self.support.catch_probes_drop = [false; LEG_COUNT];
        }
        self.footholds.replacing.iter().any(Option::is_some) || self.support.catching.iter().any(Option::is_some)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::*;
    use crate::gait_change::Stage;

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

    /// Walks flat ground for 6 s, each foot finding the ground when its step-down time is over;
    /// after 4 s, L1's foot reads 6 mm low for its first `low_frames` frames of contact at each
    /// touch-down (all of them: `u32::MAX`). Returns the re-placements made, and how many times
    /// L1 went into stance after 4 s.
    fn walk_with_l1_reading_low(low_frames: u32) -> (u32, u32) {
        let params = GaitParams::default();
        let step_down_s = (1.0 - params.tripod_duty_factor) * params.cycle_s * params.step_down_fraction;
        let step_down_frames = (step_down_s as f64 / DT).ceil() as u32;
        let mut w = Walker::new(params, &BodyGeometry::default());
        let flat = standing_on_flat_ground();
        let mut obs = flat;
        let l1 = Leg::L1.index();
        let (mut t, mut stepping_down, mut down_frames, mut landings) = (0.0, [0u32; LEG_COUNT], 0u32, 0);
        let mut was_stance = true;
        while t < 6.0 {
            let cmds = w.tick(t, &obs);
            for (i, c) in cmds.iter().enumerate() {
                stepping_down[i] = if phase(c) == StepPhase::StepDown {
                    stepping_down[i] + 1
                } else {
                    0
                };
                obs[i].ground_contact = match phase(c) {
                    StepPhase::Lift | StepPhase::Swing => false,
                    StepPhase::StepDown => stepping_down[i] > step_down_frames,
                    _ => true,
                };
            }
            down_frames = if obs[l1].ground_contact { down_frames + 1 } else { 0 };
            let low = t > 4.0 && phase(&cmds[l1]) != StepPhase::Stance && down_frames <= low_frames;
            obs[l1].foot[2] = flat[l1].foot[2] - if low { 0.006 } else { 0.0 };
            let stance = phase(&cmds[l1]) == StepPhase::Stance;
            if t > 4.0 && stance && !was_stance {
                landings += 1;
            }
            was_stance = stance;
            t += DT;
        }
        (w.hole_replacements, landings)
    }

    #[test]
    fn a_touch_down_that_looks_perched_only_on_its_first_frames_is_looked_at_again_and_lands() {
        let (replacements, landings) = walk_with_l1_reading_low(GaitParams::default().touch_down_ticks);
        assert_eq!(replacements, 0, "a noisy first look re-places nothing");
        assert!(landings >= 1, "L1 lands after its second look ({landings} landings)");
    }

    #[test]
    fn a_touch_down_that_still_looks_perched_on_the_second_look_is_re_placed() {
        let (replacements, _) = walk_with_l1_reading_low(u32::MAX);
        assert!(replacements >= 1, "the perched foot is re-placed");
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

    /// Walks flat ground; L1's first step-down after 4 s finds the ground 40 ms late, 6 mm low,
    /// and, if `r3_leaves`, R3 leaves the walk (its potentiometer declared broken) while L1 is
    /// still landing. Returns the re-placements made by 7 s.
    fn l1_lands_low_as_r3_leaves(r3_leaves: bool) -> u32 {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l1 = Leg::L1.index();
        let (mut t, mut lifted, mut found, mut leaving) = (0.0, false, false, false);
        while t < 7.0 {
            let late_s = w.landing_late[l1].map(|since| t - since);
            if r3_leaves && late_s.is_some() {
                let mut in_use = [true; LEG_COUNT];
                in_use[Leg::R3.index()] = false;
                w.set_legs_in_use(in_use);
            }
            let cmds = w.tick(t, &obs);
            lifted |= t > 4.0 && phase(&cmds[l1]) == StepPhase::Swing;
            // Its first step-down after 4 s: no ground until 40 ms late, then 6 mm low there.
            let landing = lifted && phase(&cmds[l1]) == StepPhase::StepDown && late_s.is_none_or(|s| s <= 0.04);
            if landing && !found {
                obs[l1].ground_contact = false;
            } else if lifted && !found && late_s.is_some() {
                found = true;
                leaving = matches!(w.change.map(|c| c.stage), Some(Stage::ToSafeMoment { .. }));
                obs[l1].ground_contact = true;
                obs[l1].foot[2] -= 0.006;
            } else if found && phase(&cmds[l1]) == StepPhase::Lift {
                obs[l1].foot[2] = standing_on_flat_ground()[l1].foot[2];
            }
            t += DT;
        }
        assert!(found, "L1 stepped after 4 s and landed late");
        assert_eq!(leaving, r3_leaves, "L1 found the ground while R3 left the walk");
        w.hole_replacements
    }

    #[test]
    fn a_touch_down_while_a_leg_leaves_the_walk_is_not_taken_for_a_perch() {
        assert!(l1_lands_low_as_r3_leaves(false) >= 1, "6 mm low is a perch on six legs");
        assert_eq!(
            l1_lands_low_as_r3_leaves(true),
            0,
            "the body tipping over the corner R3 left is no perch"
        );
    }

    #[test]
    fn a_leg_whose_contact_sensors_change_learns_its_touch_down_height_anew() {
        // As above, L1's foot comes down 6 mm lower after 4 s, but because its leg-proc lost a
        // contact sensor then and decides contact later, with the foot pressed further down: a
        // change of its sensors, not a rim. Its landings are learnt anew, and none is a perch.
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground().map(|o| LegObservation {
            contact_sensors: 3,
            ..o
        });
        let l1 = Leg::L1.index();
        let mut t = 0.0;
        while t < 8.0 {
            let cmds = w.tick(t, &obs);
            let reconfigured = t > 4.0;
            obs[l1].contact_sensors = if reconfigured { 2 } else { 3 };
            let low = reconfigured && phase(&cmds[l1]) == StepPhase::StepDown;
            obs[l1].foot[2] = standing_on_flat_ground()[l1].foot[2] - if low { 0.006 } else { 0.0 };
            t += DT;
        }
        assert_eq!(w.hole_replacements, 0, "no perch");
        assert!(w.step_cycles > 6, "the walk went on");
    }

    /// How far below the ground a foot put down on a rim stands (m): `landed_m` from its
    /// step-down through its first 10 frames of stance (`stance_frames` counts them), then
    /// `sunk_m` as it takes its share of the load; on the ground while not `on_the_rim`, or in
    /// the air.
    fn sinking_on_a_rim(
        stance_frames: &mut u32,
        on_the_rim: bool,
        phase: StepPhase,
        landed_m: f32,
        sunk_m: f32,
    ) -> f32 {
        let down = on_the_rim && matches!(phase, StepPhase::StepDown | StepPhase::Stance);
        *stance_frames = if down && phase == StepPhase::Stance {
            *stance_frames + 1
        } else {
            0
        };
        match *stance_frames {
            _ if !down => 0.0,
            0..=10 => landed_m,
            _ => sunk_m,
        }
    }

    #[test]
    fn a_foot_that_sinks_on_a_rim_after_it_landed_is_re_placed_before_the_other_legs_lift() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l1 = Leg::L1.index();
        let ground = standing_on_flat_ground()[l1].foot[2];
        let mut t = 0.0;
        // After 4 s, L1's foot comes down 3 mm low, within the perch depth, so it lands; on the
        // rim of a hole, it slides 3 mm further down as it takes its share of the load.
        let (mut stance_frames, mut found) = (0, None);
        while t < 6.0 {
            let cmds = w.tick(t, &obs);
            if let Some(f) = w.findings().first() {
                found = Some((*f, [Leg::L2, Leg::R1, Leg::R3].map(|l| phase(&cmds[l.index()]))));
                break;
            }
            let low = sinking_on_a_rim(&mut stance_frames, t > 4.0, phase(&cmds[l1]), 0.003, 0.006);
            obs[l1].foot[2] = ground - low;
            t += DT;
        }
        let (finding, others) = found.expect("the sinking foot is found");
        assert!(t > 4.0, "no false alarm on flat ground");
        assert_eq!(finding, (Finding::Perch, Leg::L1));
        assert_eq!(others, [StepPhase::Stance; 3], "the other tripod still stands");
        assert_eq!(w.hole_replacements, 1, "the sinking foot is re-placed");
    }

    /// Walks flat ground on six legs for 4 s; then `lost` leaves the walk. From 10 s on the
    /// five-legged gait, the foot of `sinking` comes down `landed_m` low and slides to `sunk_m`
    /// low after 50 ms of stance, as on the rim of a hole nobody found. Returns the first finding
    /// after 10 s, the phases of the four other legs when it came, and the re-placements made.
    fn foot_sinking_on_five_legs(
        lost: Leg,
        sinking: Leg,
        landed_m: f32,
        sunk_m: f32,
    ) -> (Option<(Finding, Leg)>, [StepPhase; 4], u32) {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let k = sinking.index();
        let ground = obs[k].foot[2];
        let (mut t, mut stance_frames) = (0.0, 0);
        let mut others = Leg::ALL.iter().copied().filter(|l| *l != lost && *l != sinking);
        let others: [Leg; 4] = std::array::from_fn(|_| others.next().unwrap());
        let mut phases = [StepPhase::Stance; 4];
        while t < 16.0 {
            take_out_of_use_after_4_s(&mut w, t, lost);
            let cmds = w.tick(t, &obs);
            if t > 10.0 && !w.findings().is_empty() {
                phases = others.map(|l| phase(&cmds[l.index()]));
                return (w.findings().first().copied(), phases, w.hole_replacements);
            }
            contact_where_commanded(&mut obs, &cmds);
            let low = sinking_on_a_rim(&mut stance_frames, t > 10.0, phase(&cmds[k]), landed_m, sunk_m);
            obs[k].foot[2] = ground - low;
            t += DT;
        }
        (None, phases, w.hole_replacements)
    }

    #[test]
    fn on_five_legs_the_lone_rear_foot_sinking_on_a_rim_is_re_placed_before_the_middle_legs_lift() {
        let (finding, others, replacements) = foot_sinking_on_five_legs(Leg::R3, Leg::L3, 0.003, 0.007);
        assert_eq!(finding, Some((Finding::Perch, Leg::L3)));
        assert_eq!(others, [StepPhase::Stance; 4], "every other foot still stands");
        assert_eq!(replacements, 1, "the sinking foot is re-placed");
        // A foot that lands as high as usual and stands a little low is not judged a rim.
        let (finding, _, _) = foot_sinking_on_five_legs(Leg::R3, Leg::L3, 0.0, 0.003);
        assert_eq!(finding, None);
    }

    #[test]
    fn on_five_legs_a_front_foot_sinking_on_a_rim_is_judged_before_a_lift_only_as_the_one_front_foot_left() {
        // R1 lost: L1 is the one front foot, and is re-placed while every other foot stands.
        let (finding, others, _) = foot_sinking_on_five_legs(Leg::R1, Leg::L1, 0.003, 0.007);
        assert_eq!(finding, Some((Finding::Perch, Leg::L1)));
        assert_eq!(others, [StepPhase::Stance; 4], "every other foot still stands");
        // R3 lost, both front legs walking: a perch of L1 would count towards a cliff, and the
        // check is not made for it (the slip check is left to find it once it is loaded).
        let (finding, others, _) = foot_sinking_on_five_legs(Leg::R3, Leg::L1, 0.003, 0.007);
        assert!(
            finding != Some((Finding::Perch, Leg::L1)) || others != [StepPhase::Stance; 4],
            "{finding:?} with {others:?}"
        );
    }

    /// Walks flat ground on six legs for 4 s; then R3 leaves the walk (lesioned), and L1's foot
    /// stands `low_m` lower than before through its first step on the five-legged gait (from
    /// step-down to lift). Returns the findings and how many steps L1 began on the new gait.
    fn first_step_on_five_legs_landing_low(low_m: f32) -> (Vec<(Finding, Leg)>, u32) {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let (l1, r3) = (Leg::L1.index(), Leg::R3.index());
        let ground = obs[l1].foot[2];
        let (mut t, mut steps, mut was_stepping_down) = (0.0, 0, false);
        let mut findings = Vec::new();
        while t < 10.0 {
            take_out_of_use_after_4_s(&mut w, t, Leg::R3);
            let cmds = w.tick(t, &obs);
            findings.extend_from_slice(w.findings());
            contact_where_commanded(&mut obs, &cmds);
            let new_gait = !w.gait().usable[r3] && w.state() != WalkState::ChangingGait;
            let stepping_down = phase(&cmds[l1]) == StepPhase::StepDown;
            if new_gait && stepping_down && !was_stepping_down {
                steps += 1;
            }
            was_stepping_down = stepping_down;
            let down = stepping_down || phase(&cmds[l1]) == StepPhase::Stance;
            obs[l1].foot[2] = ground - if steps == 1 && down { low_m } else { 0.0 };
            t += DT;
        }
        (findings, steps)
    }

    #[test]
    fn the_first_touch_downs_of_a_new_gait_are_judged_against_the_gait_before() {
        // A foot come down 12 mm low, in a hole's corner, before the new gait has learnt its
        // usual height: perched, and re-placed.
        let (findings, _) = first_step_on_five_legs_landing_low(0.012);
        assert_eq!(findings.first(), Some(&(Finding::Perch, Leg::L1)), "{findings:?}");
        // 5 mm low is within what the body's other place over the feet moves a leg's height by.
        let (findings, steps) = first_step_on_five_legs_landing_low(0.005);
        assert!(findings.is_empty(), "{findings:?}");
        assert!(steps >= 3, "the five-legged walk goes on ({steps} steps of L1)");
    }

    #[test]
    fn one_odd_landing_among_the_first_does_not_set_a_legs_usual_touch_down_height() {
        let mut h = TouchDownHeight::default();
        for height in [0.0016, 0.0026, 0.031] {
            h.learn(height, 0.004);
        }
        assert!((h.usual - 0.0026).abs() < 1e-6, "{}", h.usual);
        let depth = h.perch_depth_m(0.004, 2.8);
        assert!(h.usual - 0.0013 < depth, "an ordinary landing after it is not perched");
    }

    #[test]
    fn a_leg_whose_touch_downs_scatter_widely_takes_a_deeper_perch_depth() {
        let quiet = TouchDownHeight {
            usual: 0.0,
            learnt: 20,
            scatter_m2: 0.001f32.powi(2),
            ..Default::default()
        };
        assert_eq!(
            quiet.perch_depth_m(0.004, 2.8),
            0.004,
            "the perch depth where the sensors are quiet"
        );
        let noisy = TouchDownHeight {
            scatter_m2: 0.002f32.powi(2),
            ..quiet
        };
        assert!((noisy.perch_depth_m(0.004, 2.8) - 0.0056).abs() < 1e-6);
        assert_eq!(noisy.perch_depth_m(0.004, 0.0), 0.004, "0 turns the scatter off");

        // A leg whose sensed touch-downs alternate 4.5 mm above and below its usual height would
        // take every other one for a perch at a fixed depth: it learns its scatter, and walks on.
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let l2 = Leg::L2.index();
        let ground = standing_on_flat_ground()[l2].foot[2];
        let (mut t, mut sign, mut was_down) = (0.0, 1.0, false);
        let mut replaced_by_8_s = 0;
        while t < 14.0 {
            let cmds = w.tick(t, &obs);
            let down = phase(&cmds[l2]) == StepPhase::StepDown;
            if down && !was_down {
                sign = -sign;
            }
            was_down = down;
            obs[l2].foot[2] = ground + sign * 0.0045;
            if t < 8.0 {
                replaced_by_8_s = w.hole_replacements;
            }
            t += DT;
        }
        assert_eq!(
            w.hole_replacements, replaced_by_8_s,
            "no re-placements once the scatter is learnt"
        );
        assert!(w.step_cycles >= 10, "{}", w.step_cycles);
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
                obs[slipped].foot_z_quick -= 0.03;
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
                obs[slipped].foot_z_quick += 0.03;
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
            w.footholds.replacing,
            w.support.catching
        );
    }

    /// Mid-swing of one tripod, `sink` lowers a supporting foot of the other (the tripod carries
    /// the body alone: two other feet down) and holds it there for a few frames more than a slip
    /// takes: whether the walk took it for a slip (the foot re-placed).
    fn slips_when(sink: impl Fn(&mut LegObservation)) -> bool {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let mut t = 0.0;
        while t < 4.0 {
            let cmds = w.tick(t, &obs);
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
            }
            if t > 2.0 && (0..LEG_COUNT).any(|i| phase(&cmds[i]) == StepPhase::Swing) {
                let foot = (0..LEG_COUNT).find(|i| phase(&cmds[*i]) == StepPhase::Stance).unwrap();
                sink(&mut obs[foot]);
                let mut next = cmds;
                for k in 1..=GaitParams::default().slip_frames + 2 {
                    next = w.tick(t + k as f64 * DT, &obs);
                }
                return phase(&next[foot]) != StepPhase::Stance;
            }
            t += DT;
        }
        panic!("no tripod swung");
    }

    #[test]
    fn a_foot_sinking_against_two_others_is_judged_in_the_level_frame_that_follows_the_tilt_at_once() {
        assert!(slips_when(|o| o.foot_z_quick -= 0.03));
        assert!(
            !slips_when(|o| o.foot_z_level -= 0.03),
            "the filtered frame alone is not what the slip check judges by"
        );
    }

    #[test]
    fn a_foot_that_still_carries_its_load_as_it_sinks_against_the_others_has_not_slipped() {
        let sink = |load_n: Option<f32>| {
            move |o: &mut LegObservation| {
                o.foot_z_quick -= 0.03;
                o.foot_z_level -= 0.03;
                o.foot_load_n = load_n;
            }
        };
        let slip_load_n = GaitParams::default().slip_load_n;
        assert!(
            !slips_when(sink(Some(slip_load_n + 5.0))),
            "the body tipped off another foot"
        );
        assert!(
            slips_when(sink(Some(0.5))),
            "a foot that slid off a rim carries nothing"
        );
        assert!(slips_when(sink(None)), "a broken gauge does not hide a slip");
    }

    #[test]
    fn a_foot_whose_contact_decision_chatters_as_it_lands_has_not_slipped_when_it_comes_down() {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let r1 = Leg::R1.index();
        let ground = standing_on_flat_ground()[r1];
        let above = 2.0 * GaitParams::default().support_slip_m;
        // Once after 2 s: R1's contact is decided while its foot is still `above` the ground; as
        // the stance that follows begins, the decision drops out for 10 frames while the foot
        // comes down the rest of the way, and then it stands on the ground (as seen on five legs
        // in closed loop, flat ground).
        let (mut early, mut coming_down) = (false, None::<u32>);
        let mut slips = 0;
        let mut t = 0.0;
        while t < 3.5 {
            let cmds = w.tick(t, &obs);
            slips += w.findings().iter().filter(|f| f.0 == Finding::Slip).count();
            for i in 0..LEG_COUNT {
                obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
            }
            let height = match (phase(&cmds[r1]), coming_down) {
                (StepPhase::StepDown, None) if t > 2.0 => {
                    early = true;
                    above
                }
                (StepPhase::Stance, None) if early => {
                    coming_down = Some(0);
                    obs[r1].ground_contact = false;
                    above
                }
                (_, Some(k)) if k < 10 => {
                    coming_down = Some(k + 1);
                    obs[r1].ground_contact = false;
                    above * (1.0 - k as f32 / 10.0)
                }
                _ => 0.0,
            };
            obs[r1].foot[2] = ground.foot[2] + height;
            obs[r1].foot_z_level = ground.foot_z_level + height;
            obs[r1].foot_z_quick = ground.foot_z_quick + height;
            t += DT;
        }
        assert_eq!(coming_down, Some(10), "the scenario happened");
        assert_eq!(
            slips, 0,
            "coming down to the ground is not slipping, for it or the others"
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
                obs[l1].foot_z_quick -= 0.03;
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

    /// Walks on flat ground until R1 steps down while L1 stands, then has L1 slide off an edge
    /// (3 cm down) with R1 `r1_ahead_m` ahead of it and `r1_low_m` below the ground, its
    /// tripod still without contact; returns the walker just after the slip, the observations and the time.
    fn l1_slips_while_r1_steps_down(r1_ahead_m: f32, r1_low_m: f32) -> (Walker, [LegObservation; LEG_COUNT], f64) {
        let params = GaitParams::default();
        let mut w = Walker::new(params.clone(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let (l1, r1) = (Leg::L1.index(), Leg::R1.index());
        let mut t = 0.0;
        while t < 4.0 {
            let cmds = w.tick(t, &obs);
            contact_where_commanded(&mut obs, &cmds);
            if t > 2.0 && phase(&cmds[r1]) == StepPhase::StepDown && phase(&cmds[l1]) == StepPhase::Stance {
                // R1's tripod is still landing: no contact yet.
                for i in (0..LEG_COUNT).filter(|&i| phase(&cmds[i]) == StepPhase::StepDown) {
                    obs[i].ground_contact = false;
                }
                obs[r1].foot[0] += r1_ahead_m;
                obs[r1].foot_z_level -= r1_low_m;
                obs[l1].foot_z_level -= 0.03;
                obs[l1].foot_z_quick -= 0.03;
                obs[l1].foot[2] -= 0.03;
                for _ in 1..=params.slip_frames {
                    t += DT;
                    w.tick(t, &obs);
                }
                assert!(w.findings().contains(&(Finding::Slip, Leg::L1)));
                return (w, obs, t);
            }
            t += DT;
        }
        panic!("R1 never stepped down while L1 stood");
    }

    #[test]
    fn a_front_foot_caught_already_in_the_drop_beyond_an_edge_comes_straight_down_and_finds_the_cliff() {
        let r1 = Leg::R1.index();
        // R1 is 3 cm past the line where L1 slid off, and 1 cm below the ground the others
        // stand on: moving back to its safe spot it would sweep into the edge's wall.
        let (mut w, mut obs, t) = l1_slips_while_r1_steps_down(0.03, 0.01);
        let cmds = w.tick(t + DT, &obs);
        assert_eq!(phase(&cmds[r1]), StepPhase::StepDown);
        assert_eq!(cmds[r1].foothold_dx, w.foothold_where_it_stands(r1, &obs[r1]));
        // Its probe finds no ground: the edge runs across the front. With L1 being re-placed,
        // R1 is not held up but goes down as far back as it reaches.
        obs[r1].step_in_hole = true;
        w.tick(t + 2.0 * DT, &obs);
        assert_eq!(w.state(), WalkState::BackingOff);
        assert!(w.findings().contains(&(Finding::Cliff, Leg::R1)));
        assert!(w.footholds.replacing[r1].is_some());
        assert_eq!(w.cliff.held_up, None);
        // Still above the ground there, it comes down at its safe spot instead.
        let (mut w, obs, t) = l1_slips_while_r1_steps_down(0.03, -0.005);
        let cmds = w.tick(t + DT, &obs);
        assert_eq!(cmds[r1].foothold_dx, w.safe_foothold(r1));
    }

    #[test]
    fn a_caught_foot_that_bottoms_out_its_probe_away_from_an_edge_waits_for_the_ground() {
        let l2 = Leg::L2.index();
        let (mut w, mut obs, t) = l1_slips_while_r1_steps_down(0.0, 0.0);
        assert_eq!(w.support.catching[l2], Some(false));
        // The body tipping towards L1 lifts L2's side: its probe ends above the ground.
        obs[l2].ground_contact = false;
        obs[l2].step_in_hole = true;
        let replaced_before = w.hole_replacements;
        w.tick(t + DT, &obs);
        assert_eq!(w.support.catching[l2], Some(false));
        assert!(w.footholds.replacing[l2].is_none());
        assert_eq!(w.hole_replacements, replaced_before);
    }

    /// Ground contact for every foot its command has stepping down or standing (flat ground).
    fn contact_where_commanded(obs: &mut [LegObservation; LEG_COUNT], cmds: &[LegCommand; LEG_COUNT]) {
        for i in 0..LEG_COUNT {
            obs[i].ground_contact = matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance);
        }
    }

    /// `frames` more ticks of `w` on flat ground from `t`, every foot stepping down or standing
    /// with contact; `cmds` are the last commands.
    fn walk_on(
        w: &mut Walker,
        obs: &mut [LegObservation; LEG_COUNT],
        cmds: &mut [LegCommand; LEG_COUNT],
        t: &mut f64,
        frames: usize,
    ) {
        for _ in 0..frames {
            *t += DT;
            contact_where_commanded(obs, cmds);
            *cmds = w.tick(*t, obs);
        }
    }

    /// A walker on default parameters, walked on flat ground (every foot stepping down or
    /// standing has contact) until `leg` stands while the other tripod swings: the walker, what
    /// it sees, and the time of the next tick.
    fn walk_until_standing_beside_a_swing(leg: usize) -> (Walker, [LegObservation; LEG_COUNT], f64) {
        let mut w = Walker::new(GaitParams::default(), &BodyGeometry::default());
        let mut obs = standing_on_flat_ground();
        let mut t = 0.0;
        loop {
            let cmds = w.tick(t, &obs);
            contact_where_commanded(&mut obs, &cmds);
            t += DT;
            let swinging = (0..LEG_COUNT).any(|i| phase(&cmds[i]) == StepPhase::Swing);
            if t > 2.0 && phase(&cmds[leg]) == StepPhase::Stance && swinging {
                return (w, obs, t);
            }
            assert!(t < 5.0, "the scenario never came");
        }
    }

    #[test]
    fn a_supporting_leg_whose_leg_proc_falls_silent_brings_every_foot_down_and_the_gait_changes_from_there() {
        let l3 = Leg::L3.index();
        let (mut w, mut obs, mut t) = walk_until_standing_beside_a_swing(l3);
        // L3's leg-proc falls silent: its leg is limp, and the body would tip over its corner.
        obs[l3].alive = false;
        let clock = w.cycle_clock();
        let mut cmds = w.tick(t, &obs);
        let in_air: Vec<usize> = (0..LEG_COUNT).filter(|&i| !w.in_stance(i, &obs) && i != l3).collect();
        assert!(!in_air.is_empty());
        for &i in &in_air {
            assert_eq!(phase(&cmds[i]), StepPhase::StepDown, "{} comes down", Leg::ALL[i]);
        }
        // The walk holds, every other foot down, while the leg is silent and in the walk.
        walk_on(&mut w, &mut obs, &mut cmds, &mut t, 40);
        assert_eq!(w.cycle_clock(), clock, "the walk holds");
        the_lesion_changes_the_gait_from_where_the_walk_holds(w, obs, cmds, t, l3);
    }

    /// The lesion takes `lost` out of a walk that holds for it: the gait changes from there, no
    /// foot lifted first.
    fn the_lesion_changes_the_gait_from_where_the_walk_holds(
        mut w: Walker,
        mut obs: [LegObservation; LEG_COUNT],
        mut cmds: [LegCommand; LEG_COUNT],
        mut t: f64,
        lost: usize,
    ) {
        let mut in_use = [true; LEG_COUNT];
        in_use[lost] = false;
        w.set_legs_in_use(in_use);
        for _ in 0..100 {
            t += DT;
            contact_where_commanded(&mut obs, &cmds);
            cmds = w.tick(t, &obs);
            if w.state() == WalkState::ChangingGait {
                return;
            }
            for i in (0..LEG_COUNT).filter(|&i| i != lost) {
                assert!(
                    matches!(phase(&cmds[i]), StepPhase::StepDown | StepPhase::Stance),
                    "{} stays down until the gait changes",
                    Leg::ALL[i]
                );
            }
        }
        panic!("the gait never changed: {:?}", w.state());
    }

    #[test]
    fn a_supporting_leg_that_gives_way_brings_every_foot_down_and_the_gait_changes_from_there() {
        let r3 = Leg::R3.index();
        let params = GaitParams::default();
        let (mut w, mut obs, mut t) = walk_until_standing_beside_a_swing(r3);
        let clock = w.cycle_clock();
        // R3's shoulder folds under the body: its sensed foot rises towards the body, ahead of
        // its planted mean. One frame over the give-way rise is not yet a leg giving way.
        obs[r3].foot_z_above_mean = params.give_way_m + 0.002;
        let mut cmds = w.tick(t, &obs);
        let in_air: Vec<usize> = (0..LEG_COUNT).filter(|&i| !w.in_stance(i, &obs)).collect();
        assert!(!in_air.is_empty());
        for &i in &in_air {
            assert_ne!(
                phase(&cmds[i]),
                StepPhase::StepDown,
                "one frame: {} walks on",
                Leg::ALL[i]
            );
        }
        for _ in 1..params.give_way_frames {
            t += DT;
            cmds = w.tick(t, &obs);
        }
        for &i in &in_air {
            assert_eq!(phase(&cmds[i]), StepPhase::StepDown, "{} comes down", Leg::ALL[i]);
        }
        // The walk holds, every other foot down, while the leg stays in the walk.
        walk_on(&mut w, &mut obs, &mut cmds, &mut t, 40);
        assert!(
            (w.cycle_clock() - clock).abs() < 0.02,
            "the walk holds: {} against {clock}",
            w.cycle_clock()
        );
        the_lesion_changes_the_gait_from_where_the_walk_holds(w, obs, cmds, t, r3);
    }

    #[test]
    fn a_shoulder_driven_flat_out_while_every_foot_is_down_gives_way_before_the_others_lift() {
        let r3 = Leg::R3.index();
        let params = GaitParams::default();
        let (mut w, mut obs, mut t) = walk_until_standing_beside_a_swing(r3);
        // Driven flat out while the other tripod is in the air (the body tips onto its
        // tripod at a hole, say): a working servo's strain, not a leg giving way.
        obs[r3].shoulder_duty = -1.0;
        let mut cmds = w.tick(t, &obs);
        let mut frames = 0;
        while (0..LEG_COUNT).any(|i| phase(&cmds[i]) != StepPhase::Stance) && frames < 100 {
            t += DT;
            contact_where_commanded(&mut obs, &cmds);
            cmds = w.tick(t, &obs);
            frames += 1;
        }
        assert!(
            frames >= params.give_way_saturated_frames,
            "the swing lasts {frames} frames"
        );
        assert_eq!(w.legs_given_way, 0, "straining beside a swing is not giving way");
        // Every foot is down now, each with its share of the body: a shoulder still driven flat
        // out cannot hold its place, and the tripod beside it must not lift off it.
        let clock = w.cycle_clock();
        for _ in 0..params.give_way_saturated_frames {
            t += DT;
            contact_where_commanded(&mut obs, &cmds);
            cmds = w.tick(t, &obs);
        }
        assert_eq!(w.legs_given_way, 1);
        obs[r3].shoulder_duty = 0.0;
        for _ in 0..40 {
            t += DT;
            contact_where_commanded(&mut obs, &cmds);
            cmds = w.tick(t, &obs);
            for i in (0..LEG_COUNT).filter(|&i| i != r3) {
                assert_eq!(phase(&cmds[i]), StepPhase::Stance, "{} stays down", Leg::ALL[i]);
            }
        }
        assert!(w.cycle_clock() - clock < 0.1, "the walk holds");
    }

    #[test]
    fn a_leg_that_gave_way_but_is_not_lesioned_steps_at_its_place_and_the_walk_goes_on() {
        let r3 = Leg::R3.index();
        let params = GaitParams::default();
        let (mut w, mut obs, mut t) = walk_until_standing_beside_a_swing(r3);
        let mut cmds = w.tick(t, &obs);
        let mut step = |w: &mut Walker, obs: &mut [LegObservation; LEG_COUNT], t: &mut f64| {
            *t += DT;
            contact_where_commanded(obs, &cmds);
            cmds = w.tick(*t, obs);
            cmds
        };
        // A working servo gives a little as its tripod takes the load: no reason to hold.
        obs[r3].foot_z_above_mean = params.give_way_m - 0.002;
        let clock = w.cycle_clock();
        for _ in 0..10 {
            step(&mut w, &mut obs, &mut t);
        }
        assert!(w.cycle_clock() > clock, "a servo's give is no reason to hold");
        // Then it gives way; its network declares nothing.
        obs[r3].foot_z_above_mean = params.give_way_m + 0.002;
        for _ in 0..params.give_way_frames {
            step(&mut w, &mut obs, &mut t);
        }
        obs[r3].foot_z_above_mean = 0.0;
        let held = w.cycle_clock();
        let hold_end = t + params.give_way_hold_s as f64;
        while t < hold_end - DT {
            let c = step(&mut w, &mut obs, &mut t);
            assert_eq!(phase(&c[r3]), StepPhase::Stance, "it stands through the hold");
        }
        assert!((w.cycle_clock() - held).abs() < 0.02, "the walk holds for the lesion");
        // Not lesioned: it steps at its place while every other foot stands.
        let mut lifted = false;
        for _ in 0..200 {
            let c = step(&mut w, &mut obs, &mut t);
            if phase(&c[r3]) == StepPhase::Lift {
                lifted = true;
            }
            if lifted && phase(&c[r3]) == StepPhase::Stance {
                break;
            }
            if lifted {
                for i in (0..LEG_COUNT).filter(|&i| i != r3) {
                    assert_eq!(phase(&c[i]), StepPhase::Stance, "{} stands", Leg::ALL[i]);
                }
            }
        }
        assert!(lifted, "it steps");
        assert!((w.cycle_clock() - held).abs() < 0.02, "the walk held through the step");
        // Down again, the walk goes on with it.
        for _ in 0..40 {
            step(&mut w, &mut obs, &mut t);
        }
        assert!(
            w.cycle_clock() > held + 0.05,
            "then walks on: {} against {held}",
            w.cycle_clock()
        );
        assert_eq!(w.state(), WalkState::Walking);
    }

    #[test]
    fn a_leg_whose_leg_proc_falls_silent_in_the_air_does_not_hold_the_walk() {
        let l3 = Leg::L3.index();
        let (mut w, mut obs, mut t) = walk_until_standing_beside_a_swing(l3);
        let swinging = (0..LEG_COUNT).find(|&i| w.prev_phase[i] == StepPhase::Swing).unwrap();
        obs[swinging].alive = false;
        let clock = w.cycle_clock();
        for _ in 0..20 {
            let cmds = w.tick(t, &obs);
            contact_where_commanded(&mut obs, &cmds);
            t += DT;
        }
        assert!(w.cycle_clock() > clock, "the walk goes on until the lesion");
    }
}
