//! The sensor-state processes (paper §7.1.1, Fig 2): each sensor's reading classified into the
//! leg states of the current step-cycle phase, S_start, S_middle, S_end and S_exception. The
//! states give sensors of different kinds a common measure, so that the sensor monitors can check
//! a sensor's sequence of states against the sensor model and the consensus monitors can compare
//! complementary sensors.
//!
//! What the states mean in each phase, for the ground-contact sensors:
//!
//! | phase | S_start | S_middle | S_end | S_exception |
//! |---|---|---|---|---|
//! | lift | foot loaded | | foot unloaded | |
//! | swing | | foot in the air, unloaded | | foot loaded: it hit something |
//! | step-down | foot in the air | | ground contact | stepped in a hole |
//! | stance | | foot loaded | | foot unloaded: it lost the ground |
//!
//! A load sensor (vertical force, ankle) reads "loaded" or "unloaded" with hysteresis and a
//! debounce, so that one glitch or the noise about a threshold does not change its state. The
//! position sensor (shoulder potentiometer and velocity) says "loaded" when the thigh has been
//! stopped above where the servo drives it, "hole" when it went as deep as the leg probes.

use ipc_types::StepPhase;

/// A leg state of the current phase, as a sensor sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegState {
    Start,
    Middle,
    End,
    Exception,
}

impl LegState {
    /// The leg state a load reading means in `phase`; `hole` is the step-down's "as deep as the
    /// leg probes" (only the position sensor knows it; a load sensor passes `false`).
    pub fn of_load(phase: StepPhase, loaded: bool, hole: bool) -> LegState {
        match (phase, loaded) {
            (StepPhase::Lift, true) => LegState::Start,
            (StepPhase::Lift, false) => LegState::End,
            (StepPhase::Swing, false) => LegState::Middle,
            (StepPhase::Swing, true) => LegState::Exception,
            (StepPhase::StepDown, true) => LegState::End,
            (StepPhase::StepDown, false) if hole => LegState::Exception,
            (StepPhase::StepDown, false) => LegState::Start,
            (StepPhase::Stance, true) => LegState::Middle,
            (StepPhase::Stance, false) => LegState::Exception,
        }
    }
}

/// The sensor-state process of a load sensor: "loaded" above `on`, "unloaded" below `off`
/// (`off < on`: hysteresis), a change believed once `debounce` samples in a row say so.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadState {
    loaded: bool,
    /// Samples in a row that disagree with the current state.
    against: u32,
}

impl LoadState {
    /// One sample (physical units); returns whether the sensor reads the foot loaded.
    pub fn update(&mut self, value: f32, on: f32, off: f32, debounce: u32) -> bool {
        let disagrees = if self.loaded { value < off } else { value > on };
        self.against = if disagrees { self.against + 1 } else { 0 };
        if self.against >= debounce.max(1) {
            self.loaded = !self.loaded;
            self.against = 0;
        }
        self.loaded
    }

    pub fn loaded(&self) -> bool {
        self.loaded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_load_state_changes_only_on_a_run_of_samples_past_its_threshold() {
        let mut s = LoadState::default();
        assert!(!s.update(5.0, 2.0, 1.0, 2), "one sample above is not enough");
        assert!(!s.update(0.0, 2.0, 1.0, 2));
        assert!(!s.update(5.0, 2.0, 1.0, 2));
        assert!(s.update(5.0, 2.0, 1.0, 2), "two in a row are");
        assert!(s.update(1.5, 2.0, 1.0, 2), "between the thresholds it holds");
        assert!(s.update(1.5, 2.0, 1.0, 2));
        assert!(s.update(0.5, 2.0, 1.0, 2));
        assert!(!s.update(0.5, 2.0, 1.0, 2));
    }

    #[test]
    fn the_same_reading_means_the_state_of_its_phase() {
        use LegState::*;
        use StepPhase::*;
        assert_eq!(LegState::of_load(Lift, true, false), Start);
        assert_eq!(LegState::of_load(Swing, true, false), Exception);
        assert_eq!(LegState::of_load(StepDown, true, false), End);
        assert_eq!(LegState::of_load(StepDown, false, true), Exception, "a hole");
        assert_eq!(LegState::of_load(Stance, false, false), Exception);
        assert_eq!(LegState::of_load(Stance, true, false), Middle);
    }
}
