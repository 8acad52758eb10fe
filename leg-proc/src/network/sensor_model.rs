//! The sensor model (paper §7.1.1): what plausible readings of a working sensor look like, so that
//! a sensor monitor can tell when one does not.
//!
//! - **The plausible band** of each channel's counts: a working sensor on a walking leg stays
//!   inside it; a broken wire pulls the converter to a rail outside it.
//! - **Erratic samples**: a band-limited analog signal does not jump away and back in one sample;
//!   a sample that lies far from both its neighbours on the same side is a spike. A rare glitch
//!   is one spike; a sensor giving erroneous readings gives many.
//! - **The allowed state sequence of each phase** with its timing windows, for the load sensors
//!   (states from [`super::leg_state`]): a lift ends unloaded within its window; a swing stays
//!   unloaded but for a short exception; a step-down ends in contact or in a hole; a stance
//!   carries load for a while.

use ipc_types::StepPhase;
use robot_model::config::NetworkParams;

use super::leg_state::LegState;

/// Counts of one sensor over a short window, for the checks that look at samples.
pub const MAX_WINDOW: usize = 32;

/// How many samples of `window` lie outside the plausible band `[low, high]`.
pub fn outside_band(window: &[u8], low: u8, high: u8) -> usize {
    window.iter().filter(|&&c| c < low || c > high).count()
}

/// How many samples of `window` are spikes: farther than `limit` counts from both neighbours,
/// on the same side of both (a step leaves one neighbour close; a spike leaves neither).
pub fn spikes(window: &[u8], limit: f32) -> usize {
    window
        .windows(3)
        .filter(|w| {
            let (a, b, c) = (w[0] as f32, w[1] as f32, w[2] as f32);
            let (up, down) = (b - a.max(c), a.min(c) - b);
            up > limit || down > limit
        })
        .count()
}

/// What one phase of a load sensor looked like, as its sensor monitor records it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PhaseRecord {
    /// Frames judged (after the phase's settling frames, including the grace frames after it).
    pub frames: u32,
    /// The state at the end of the record.
    pub last: Option<LegState>,
    /// Longest run of frames in S_middle (stance: loaded) and in S_exception.
    pub longest_middle: u32,
    pub longest_exception: u32,
    /// Frame (from the phase's start) at which S_end was first reached.
    pub end_at: Option<u32>,
    /// The phase the walker moved the leg on to.
    pub next: Option<StepPhase>,
    /// Some frame read off the converter's rails (not 0 or 255). A phase read wholly on a rail
    /// shows nothing of the sensor: a dead wire reads the rail too.
    pub off_rail: bool,
    run_middle: u32,
    run_exception: u32,
}

impl PhaseRecord {
    /// One more frame in `state`, `frame` frames after the phase began; `on_rail`: the reading
    /// sat on a rail of the converter.
    pub fn push(&mut self, state: LegState, frame: u32, on_rail: bool) {
        self.frames += 1;
        self.off_rail |= !on_rail;
        self.last = Some(state);
        self.run_middle = if state == LegState::Middle {
            self.run_middle + 1
        } else {
            0
        };
        self.run_exception = if state == LegState::Exception {
            self.run_exception + 1
        } else {
            0
        };
        self.longest_middle = self.longest_middle.max(self.run_middle);
        self.longest_exception = self.longest_exception.max(self.run_exception);
        if state == LegState::End && self.end_at.is_none() {
            self.end_at = Some(frame);
        }
    }
}

/// The state a phase's record comes to, for its consensus vote: S_end for a step-down that
/// reached contact, else the last state for lift and step-down, S_middle for a swing without a long exception and for a stance that carried load,
/// else S_exception; `None` if too short to say.
pub fn phase_outcome(phase: StepPhase, record: &PhaseRecord, params: &NetworkParams) -> Option<LegState> {
    if record.frames < params.phase_min_frames {
        return None;
    }
    match phase {
        StepPhase::StepDown if record.end_at.is_some() => Some(LegState::End),
        StepPhase::Stance if record.frames < 3 * params.stance_loaded_frames => None,
        StepPhase::Lift | StepPhase::StepDown => record.last,
        StepPhase::Swing if record.longest_exception > params.swing_exception_frames => Some(LegState::Exception),
        StepPhase::Stance if record.longest_middle < params.stance_loaded_frames => Some(LegState::Exception),
        StepPhase::Swing | StepPhase::Stance => Some(LegState::Middle),
    }
}

/// The verdict of the sensor model on one phase of a load sensor: `Some(true)` if its states
/// followed an allowed sequence in time, `Some(false)` if not, `None` if the phase was too short
/// to judge.
pub fn phase_plausible(phase: StepPhase, record: &PhaseRecord, params: &NetworkParams) -> Option<bool> {
    if record.frames < params.phase_min_frames {
        return None;
    }
    Some(match phase {
        // Unloaded within the lift's window, and still unloaded at its end.
        StepPhase::Lift => {
            record.end_at.is_some_and(|f| f <= params.lift_unload_frames) && record.last == Some(LegState::End)
        }
        // In the air: an exception (a load) only briefly.
        StepPhase::Swing => record.longest_exception <= params.swing_exception_frames,
        // Contact (a fresh foot's load may hover about the threshold after it), or a hole; a
        // step-down the walker broke off (to re-place the foot, or to back off) need not end in
        // either.
        StepPhase::StepDown => {
            record.end_at.is_some()
                || record.last == Some(LegState::Exception)
                || record.next.is_some_and(|n| n != StepPhase::Stance)
        }
        // The foot carried load for a while (judged on a part long enough to hold that while).
        StepPhase::Stance if record.frames < 3 * params.stance_loaded_frames => return None,
        StepPhase::Stance => record.longest_middle >= params.stance_loaded_frames,
    })
}

/// The sensor model of a driven joint through a lift and swing (paper §7.5.1): `moved`, how far
/// its command has moved so far (rad, as a working servo would follow it); `lag_growth`, how
/// much further from that command the potentiometer sees the joint than the closest it has been
/// since the lift began. A working servo lags a little and catches up; a joint without its
/// actuator (or a potentiometer that lies) falls behind by the whole motion. `Some(false)`: it
/// does not follow; `None`: too little commanded yet to tell.
pub fn joint_follows(moved: f32, lag_growth: f32, params: &NetworkParams) -> Option<bool> {
    if lag_growth > params.follow_lag_rad {
        return Some(false);
    }
    (moved >= params.follow_min_path_rad).then_some(true)
}

/// A driven joint held still in the air (a leg held up out of the way) is where it is held:
/// `off`, how far from its command its potentiometer sees it (rad).
pub fn joint_held(off: f32, params: &NetworkParams) -> bool {
    off.abs() <= params.follow_hold_rad
}

/// In a step's swing, the lift over, the shoulder `off` its command (rad) by no more than
/// `follow_swing_rad` holds the foot up; one that stays below the lift has lost its actuator.
pub fn joint_lifted(off: f32, params: &NetworkParams) -> bool {
    off.abs() <= params.follow_swing_rad
}

/// In stance, a driven joint `off` its command (rad) by more than `follow_stance_rad`, its foot
/// `foot_off_m` from where it is servoed by more than `follow_stance_m`, gives way under its load:
/// its actuator is lost (or its potentiometer lies).
pub fn joint_gives_way(off: f32, foot_off_m: f32, params: &NetworkParams) -> bool {
    off.abs() > params.follow_stance_rad && foot_off_m > params.follow_stance_m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_joint_that_does_not_follow_its_command_in_the_air_fails() {
        let p = NetworkParams::default();
        assert_eq!(joint_follows(0.8, 0.15, &p), Some(true), "a lagging servo follows");
        assert_eq!(joint_follows(0.4, 0.4, &p), Some(false), "a motor that is off does not");
        assert_eq!(
            joint_follows(0.4, 0.45, &p),
            Some(false),
            "a joint falling the other way"
        );
        assert_eq!(joint_follows(0.4, -0.5, &p), Some(true), "a joint catching up");
        assert_eq!(joint_follows(0.05, 0.0, &p), None, "too little commanded to tell");
        assert_eq!(
            joint_follows(0.05, 0.5, &p),
            Some(false),
            "but a joint left behind fails at once"
        );
        assert!(joint_held(-0.05, &p) && !joint_held(0.4, &p), "held up, or hanging");
        assert!(
            !joint_gives_way(0.3, 0.06, &p) && joint_gives_way(-1.0, 0.06, &p),
            "loaded, or folded"
        );
        assert!(
            !joint_gives_way(-0.6, 0.012, &p),
            "a knee far off its command at the edge of the reach, its foot where it is servoed"
        );
        assert!(
            joint_lifted(-0.05, &p) && !joint_lifted(-0.3, &p),
            "a shoulder holding its lift, or one left below it"
        );
    }

    #[test]
    fn a_rail_is_outside_the_band_and_a_working_reading_inside() {
        assert_eq!(outside_band(&[0, 0, 0], 20, 255), 3);
        assert_eq!(outside_band(&[43, 44, 90], 20, 255), 0);
    }

    #[test]
    fn a_spike_is_counted_but_a_step_is_not() {
        assert_eq!(spikes(&[40, 41, 200, 42, 41], 24.0), 1);
        assert_eq!(spikes(&[40, 41, 200, 201, 199], 24.0), 0, "a step");
        assert_eq!(spikes(&[200, 201, 10, 200], 24.0), 1, "a spike downwards");
        assert_eq!(spikes(&[10, 200, 10, 200, 10], 24.0), 3);
    }

    fn record(states: &[LegState]) -> PhaseRecord {
        let mut r = PhaseRecord::default();
        for (i, s) in states.iter().enumerate() {
            r.push(*s, i as u32, false);
        }
        r
    }

    #[test]
    fn each_phase_has_its_allowed_sequence() {
        use LegState::*;
        let p = NetworkParams::default();
        let n = 3 * p.stance_loaded_frames as usize + 5;
        let lift = |unload_at: usize| {
            let mut s = vec![Start; unload_at];
            s.resize(n, End);
            record(&s)
        };
        assert_eq!(phase_plausible(StepPhase::Lift, &lift(2), &p), Some(true));
        assert_eq!(
            phase_plausible(StepPhase::Lift, &lift(n), &p),
            Some(false),
            "a foot that never unloads"
        );
        assert_eq!(phase_plausible(StepPhase::Lift, &record(&[End]), &p), None, "too short");
        let mut swing = vec![Middle; n];
        swing[3] = Exception;
        assert_eq!(phase_plausible(StepPhase::Swing, &record(&swing), &p), Some(true));
        assert_eq!(
            phase_plausible(StepPhase::Swing, &record(&vec![Exception; n]), &p),
            Some(false)
        );
        let mut down = vec![Start; n];
        assert_eq!(phase_plausible(StepPhase::StepDown, &record(&down), &p), Some(false));
        down[n - 1] = End;
        assert_eq!(phase_plausible(StepPhase::StepDown, &record(&down), &p), Some(true));
        assert_eq!(
            phase_plausible(StepPhase::Stance, &record(&vec![Exception; n]), &p),
            Some(false)
        );
        assert_eq!(
            phase_plausible(StepPhase::Stance, &record(&vec![Middle; n]), &p),
            Some(true)
        );
    }
}
