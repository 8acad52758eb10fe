//! The ground-contact and step-in-hole virtual sensors (paper §7.2, §7.3.3, Fig 6).
//!
//! Each of the three sensors the ground-contact virtual sensor uses passes through a filter that
//! says "contact" or not: the shoulder position (potentiometer and velocity: the thigh stopped
//! above its lowest position while the servo drives it down), the vertical force strain gauge,
//! and the ankle displacement. A decision process combines the filters of the sensors declared
//! working, and ignores the others. *Reconfiguration*: the more sensors work, the more relaxed
//! each one's condition; with the position sensor alone, the leg must come to a complete stop,
//! which takes longer (paper Fig 8).
//!
//! Once a stepping foot has found the ground, the sensor says "contact" until the leg lifts
//! again: a foot that has been stopped by the ground stays on it, while the load of a foot that
//! has only just landed, with the other feet still carrying the body, hovers about the filters'
//! thresholds. A foot that then slips off an edge is the step-in-hole sensor's to report.

use ipc_types::StepPhase;
use robot_model::config::ContactParams;

use crate::sensing::SensedLeg;

/// Which of the ground-contact virtual sensor's three sensors are declared working.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ContactSensorsWorking {
    /// Shoulder potentiometer and shoulder velocity sensor.
    pub position: bool,
    /// Vertical force strain gauge (shoulder-force).
    pub force: bool,
    /// Ankle displacement sensor.
    pub ankle: bool,
}

impl ContactSensorsWorking {
    pub const ALL: ContactSensorsWorking = ContactSensorsWorking {
        position: true,
        force: true,
        ankle: true,
    };

    pub fn count(&self) -> u8 {
        self.position as u8 + self.force as u8 + self.ankle as u8
    }
}

/// What the leg is doing, as the filters need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegContext {
    pub phase: StepPhase,
    /// The shoulder angle the servo is driving to (rad).
    pub commanded_shoulder: f32,
    /// The shoulder angle at the deepest step-down probe position (rad).
    pub lowest_shoulder: f32,
    /// The shoulder angle with the foot at the stance height, where the ground is expected (rad).
    pub ground_shoulder: f32,
    /// True once the step-down command has reached the probe depth.
    pub probe_at_bottom: bool,
    /// The step-down command has been taking the foot down for a few frames: a thigh that is
    /// slow now has been stopped by something.
    pub command_descending: bool,
}

/// Each filter's output, relaxed and strict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ContactFilters {
    pub position_relaxed: bool,
    pub position_strict: bool,
    pub force_relaxed: bool,
    pub force_strict: bool,
    pub ankle_relaxed: bool,
    pub ankle_strict: bool,
    /// The thigh is at its deepest probe position and still.
    pub position_at_bottom: bool,
    /// In this step-down, the thigh has been held back by the ground (below where the ground is
    /// expected, far behind its command, for a while): the foot found ground.
    pub position_found_ground: bool,
}

/// The ground-contact virtual sensor of one leg.
#[derive(Debug, Clone)]
pub struct GroundContactSensor {
    params: ContactParams,
    stopped_frames: u32,
    /// Frames in a row the thigh has been held back far behind its command, above the bottom.
    held_frames: u32,
    /// The thigh was held back in this step-down.
    held_in_step_down: bool,
    /// The foot found the ground in this step-down (cleared when the leg lifts).
    touched_down: bool,
}

/// One decision of the ground-contact virtual sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ContactDecision {
    pub contact: bool,
    /// How many sensors the decision used.
    pub sensors_used: u8,
    pub filters: ContactFilters,
}

impl GroundContactSensor {
    pub fn new(params: ContactParams) -> Self {
        GroundContactSensor {
            params,
            stopped_frames: 0,
            held_frames: 0,
            held_in_step_down: false,
            touched_down: false,
        }
    }

    /// Runs every filter on one frame's sensed values.
    pub fn filters(&mut self, sensed: &SensedLeg, ctx: &LegContext) -> ContactFilters {
        let p = &self.params;
        let angle = sensed.joint_angle[1];
        let speed = sensed.joint_velocity[1].abs();
        let loading_phase = matches!(ctx.phase, StepPhase::StepDown | StepPhase::Stance);
        let above_bottom = angle > ctx.lowest_shoulder + p.hole_depth_margin_rad;
        // Stopped by the ground: held above where the servo drives it, or slow while the command
        // still takes it down. (This leg is strong enough to lift the body a little on a planted
        // foot, so the lag alone can stay small.)
        let held_up = ctx.phase == StepPhase::Stance
            || angle - ctx.commanded_shoulder > p.position_stall_rad
            || ctx.command_descending;
        // Counted from the step-down on: a thigh held still at the end of a swing (while the
        // walk waits for another leg) was not stopped by the ground.
        self.stopped_frames = if loading_phase && speed < p.position_stopped_rad_s {
            self.stopped_frames + 1
        } else {
            0
        };
        let stalled = loading_phase && above_bottom && held_up;
        // Held back by the ground: down where the ground is expected, and far behind the command
        // for a while, and slow (a compliant probe lets a planted foot creep on, so it need not
        // come to a full stop; higher up, or at full speed, a thigh that lags is only catching
        // up with its command).
        let held_back = ctx.phase == StepPhase::StepDown
            && above_bottom
            && angle <= ctx.ground_shoulder
            && angle - ctx.commanded_shoulder > p.position_held_rad
            && speed < p.position_held_max_rad_s;
        self.held_frames = if held_back { self.held_frames + 1 } else { 0 };
        if ctx.phase != StepPhase::StepDown {
            self.held_in_step_down = false;
        }
        self.held_in_step_down |= self.held_frames >= p.position_stopped_frames;
        // In step-down, a foot that has come down to where the ground is expected.
        let at_ground = ctx.phase == StepPhase::StepDown && above_bottom && angle <= ctx.ground_shoulder;
        let load = sensed.gauge[1];
        ContactFilters {
            position_relaxed: (stalled && speed < p.position_slow_rad_s) || at_ground,
            position_strict: stalled
                && (self.stopped_frames >= p.position_stopped_frames || self.held_frames >= p.position_stopped_frames),
            force_relaxed: load > p.force_relaxed_n,
            force_strict: load > p.force_strict_n,
            ankle_relaxed: sensed.ankle > p.ankle_relaxed_m,
            ankle_strict: sensed.ankle > p.ankle_strict_m,
            position_found_ground: self.held_in_step_down,
            position_at_bottom: ctx.probe_at_bottom
                && angle < ctx.lowest_shoulder + p.hole_depth_margin_rad
                && speed < p.position_slow_rad_s,
        }
    }

    /// The decision process: combines the filters of the working sensors only; the fewer work,
    /// the stricter the conditions (reconfiguration, paper §7.3.3).
    pub fn decide(filters: &ContactFilters, working: ContactSensorsWorking) -> ContactDecision {
        let f = filters;
        let contact = match (working.position, working.force, working.ankle) {
            // All three: relaxed conditions, two of three agree.
            (true, true, true) => (f.position_relaxed as u8 + f.force_relaxed as u8 + f.ankle_relaxed as u8) >= 2,
            // Position and one load sensor: the load sensor strict, the position relaxed; or the
            // position's own strict condition, as reliable as the position sensor alone (a load
            // sensor that has died, and is not yet declared broken, does not hold the leg up).
            (true, true, false) => (f.force_strict && f.position_relaxed) || f.position_strict,
            (true, false, true) => (f.ankle_strict && f.position_relaxed) || f.position_strict,
            // Both load sensors, no position: both strict.
            (false, true, true) => f.force_strict && f.ankle_strict,
            // One sensor alone: its strict condition (position: the leg has come to a stop).
            (true, false, false) => f.position_strict,
            (false, true, false) => f.force_strict,
            (false, false, true) => f.ankle_strict,
            (false, false, false) => false,
        };
        ContactDecision {
            contact,
            sensors_used: working.count(),
            filters: *filters,
        }
    }

    /// Filters and decides in one go, holding a touch-down until the leg lifts.
    pub fn update(&mut self, sensed: &SensedLeg, ctx: &LegContext, working: ContactSensorsWorking) -> ContactDecision {
        let filters = self.filters(sensed, ctx);
        self.decide_held(&filters, ctx.phase, working)
    }

    /// Decides on filters already run, holding a touch-down until the leg lifts.
    pub fn decide_held(
        &mut self,
        filters: &ContactFilters,
        phase: StepPhase,
        working: ContactSensorsWorking,
    ) -> ContactDecision {
        let mut decision = Self::decide(filters, working);
        match phase {
            StepPhase::StepDown | StepPhase::Stance => self.touched_down |= decision.contact,
            StepPhase::Lift | StepPhase::Swing => self.touched_down = false,
        }
        decision.contact = self.touched_down && working.count() > 0;
        decision
    }
}

/// The step-in-hole virtual sensor: in step-down, the foot went as deep as the leg probes and
/// none of the working load sensors feels the ground. (A supporting foot that slips off an edge
/// later is found by main-proc, which compares it with the other supporting feet in a level
/// frame: the body tilts with such a foot, so the leg's own frame does not see it sink.)
pub fn step_in_hole(ctx: &LegContext, decision: &ContactDecision, working: ContactSensorsWorking) -> bool {
    let f = &decision.filters;
    let loaded = (working.force && f.force_relaxed) || (working.ankle && f.ankle_relaxed);
    let deep = if working.position {
        f.position_at_bottom
    } else {
        ctx.probe_at_bottom
    };
    // A thigh the ground held back found ground, whatever the load sensors say.
    let found_ground = working.position && f.position_found_ground;
    ctx.phase == StepPhase::StepDown && ctx.probe_at_bottom && deep && !loaded && !found_ground && !decision.contact
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The position sensor is the only one working.
    const ONLY_POSITION: ContactSensorsWorking = ContactSensorsWorking {
        position: true,
        force: false,
        ankle: false,
    };

    fn ctx(phase: StepPhase) -> LegContext {
        LegContext {
            phase,
            commanded_shoulder: -0.3,
            lowest_shoulder: -0.4,
            ground_shoulder: -0.25,
            probe_at_bottom: false,
            command_descending: false,
        }
    }

    fn sensed(shoulder: f32, velocity: f32, load: f32, ankle: f32) -> SensedLeg {
        SensedLeg {
            joint_angle: [0.0, shoulder, 1.4],
            joint_velocity: [0.0, velocity, 0.0],
            gauge: [0.0, load, 0.0],
            ankle,
            ..Default::default()
        }
    }

    #[test]
    fn with_all_sensors_two_relaxed_filters_make_contact() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        let loaded = sensed(-0.1, 0.0, 3.0, 0.001);
        let free = sensed(-0.25, -3.0, 0.0, 0.0);
        assert!(
            !gc.update(&free, &ctx(StepPhase::StepDown), ContactSensorsWorking::ALL)
                .contact
        );
        let d = gc.update(&loaded, &ctx(StepPhase::StepDown), ContactSensorsWorking::ALL);
        assert!(d.contact);
        assert_eq!(d.sensors_used, 3);
    }

    #[test]
    fn a_touch_down_holds_until_the_leg_lifts_while_the_fresh_load_hovers_at_the_threshold() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        let loaded = sensed(-0.1, 0.0, 3.0, 0.001);
        let unloaded = sensed(-0.1, 0.0, 0.0, 0.0);
        let down = ctx(StepPhase::StepDown);
        assert!(!gc.update(&unloaded, &down, ContactSensorsWorking::ALL).contact);
        assert!(gc.update(&loaded, &down, ContactSensorsWorking::ALL).contact);
        assert!(gc.update(&unloaded, &down, ContactSensorsWorking::ALL).contact);
        assert!(
            gc.update(&unloaded, &ctx(StepPhase::Stance), ContactSensorsWorking::ALL)
                .contact
        );
        assert!(
            !gc.update(&loaded, &ctx(StepPhase::Lift), ContactSensorsWorking::ALL)
                .contact
        );
        assert!(
            !gc.update(&unloaded, &down, ContactSensorsWorking::ALL).contact,
            "a new step-down starts afresh"
        );
    }

    #[test]
    fn a_broken_sensor_is_ignored_and_the_others_get_stricter() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        // A force gauge stuck high in the air must not make contact when it is declared broken.
        let in_air = sensed(-0.25, -3.0, 20.0, 0.0);
        let working = ContactSensorsWorking {
            force: false,
            ..ContactSensorsWorking::ALL
        };
        assert!(!gc.update(&in_air, &ctx(StepPhase::StepDown), working).contact);
        // A light load satisfies the relaxed but not the strict force condition.
        let light = sensed(-0.1, 0.0, 3.0, 0.0);
        let pf = ContactSensorsWorking {
            ankle: false,
            ..ContactSensorsWorking::ALL
        };
        assert!(!gc.update(&light, &ctx(StepPhase::StepDown), pf).contact);
    }

    #[test]
    fn the_position_sensor_alone_needs_the_leg_to_stop() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        let stalled = sensed(-0.1, 0.0, 0.0, 0.0);
        let frames = ContactParams::default().position_stopped_frames;
        for _ in 1..frames {
            assert!(!gc.update(&stalled, &ctx(StepPhase::StepDown), ONLY_POSITION).contact);
        }
        assert!(gc.update(&stalled, &ctx(StepPhase::StepDown), ONLY_POSITION).contact);
    }

    #[test]
    fn a_thigh_held_still_at_the_end_of_a_swing_is_not_stopped_by_the_ground_as_the_step_down_begins() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        let still = sensed(-0.1, 0.0, 0.0, 0.0);
        let frames = ContactParams::default().position_stopped_frames;
        for _ in 0..2 * frames {
            assert!(!gc.update(&still, &ctx(StepPhase::Swing), ONLY_POSITION).contact);
        }
        let descending = LegContext {
            command_descending: true,
            ..ctx(StepPhase::StepDown)
        };
        assert!(
            !gc.update(&still, &descending, ONLY_POSITION).contact,
            "its first frame of step-down"
        );
    }

    #[test]
    fn a_foot_at_the_probe_bottom_with_no_load_stepped_in_a_hole() {
        let mut gc = GroundContactSensor::new(ContactParams::default());
        let c = LegContext {
            probe_at_bottom: true,
            commanded_shoulder: -0.4,
            ..ctx(StepPhase::StepDown)
        };
        let bottom = sensed(-0.39, 0.0, 0.1, 0.0);
        let d = gc.update(&bottom, &c, ContactSensorsWorking::ALL);
        assert!(step_in_hole(&c, &d, ContactSensorsWorking::ALL));
        let on_ground = sensed(-0.2, 0.0, 6.0, 0.002);
        let d = gc.update(&on_ground, &c, ContactSensorsWorking::ALL);
        assert!(!step_in_hole(&c, &d, ContactSensorsWorking::ALL));
    }

    /// In step-down, the command at -0.4 rad, below where the ground is expected (-0.2 rad);
    /// `at_bottom`: the probe is at its deepest.
    fn stepping_down_below_the_ground(at_bottom: bool) -> LegContext {
        LegContext {
            probe_at_bottom: at_bottom,
            commanded_shoulder: -0.4,
            ground_shoulder: -0.2,
            ..ctx(StepPhase::StepDown)
        }
    }

    #[test]
    fn a_foot_the_ground_held_back_is_not_in_a_hole_when_it_reaches_the_bottom() {
        let p = ContactParams::default();
        let mut gc = GroundContactSensor::new(p.clone());
        // Dead load sensors (not yet declared broken) feel nothing; the thigh is held back below
        // where the ground is expected, far behind its command, for a while...
        let held = stepping_down_below_the_ground(false);
        for _ in 0..p.position_stopped_frames {
            gc.update(&sensed(-0.25, -1.0, 0.0, 0.0), &held, ContactSensorsWorking::ALL);
        }
        // ... then the compliant probe lets it creep down to the bottom.
        let bottom = stepping_down_below_the_ground(true);
        let d = gc.update(&sensed(-0.39, 0.0, 0.0, 0.0), &bottom, ContactSensorsWorking::ALL);
        assert!(d.filters.position_found_ground);
        assert!(
            !step_in_hole(&bottom, &d, ContactSensorsWorking::ALL),
            "it found ground"
        );
        // A new step-down starts afresh: a foot that goes straight to the bottom is in a hole.
        gc.update(
            &sensed(0.2, 0.0, 0.0, 0.0),
            &ctx(StepPhase::Swing),
            ContactSensorsWorking::ALL,
        );
        let d = gc.update(&sensed(-0.39, 0.0, 0.0, 0.0), &bottom, ContactSensorsWorking::ALL);
        assert!(step_in_hole(&bottom, &d, ContactSensorsWorking::ALL));
    }

    /// Regression: seed 3 at twice the default noise, L1 stepping down beyond the cliff's edge.
    /// The step-down command outran the thigh by 0.1 to 0.24 rad for 30 ms while it swung down
    /// at 5 to 6 rad/s; that was taken for the ground holding it back, so the foot at the probe's
    /// bottom was not in a hole, and the walk waited 0.6 s for it.
    #[test]
    fn a_thigh_that_lags_a_fast_command_at_full_speed_was_not_held_back_by_the_ground() {
        let p = ContactParams::default();
        let mut gc = GroundContactSensor::new(p.clone());
        let outrun = stepping_down_below_the_ground(false);
        for _ in 0..2 * p.position_stopped_frames {
            let d = gc.update(&sensed(-0.25, -5.5, 0.0, 0.0), &outrun, ContactSensorsWorking::ALL);
            assert!(!d.filters.position_found_ground);
        }
        let bottom = stepping_down_below_the_ground(true);
        let d = gc.update(&sensed(-0.39, 0.0, 0.0, 0.0), &bottom, ContactSensorsWorking::ALL);
        assert!(step_in_hole(&bottom, &d, ContactSensorsWorking::ALL));
    }
}
