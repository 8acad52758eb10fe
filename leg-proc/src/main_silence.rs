//! main-proc's silence as a leg processor sees it: no gait command for
//! `timing.main_silent_after_s` of simulated time. The leg then holds (its foot comes down and
//! stands, [`crate::trajectory::FootTrajectory::hold`]) until gait commands come again.

/// A change of main-proc's state, as one leg-proc sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MainChange {
    /// No gait command for too long.
    Silent,
    /// Gait commands again.
    Back,
}

/// Watches the gait commands' simulation times.
#[derive(Debug, Clone)]
pub struct MainSilence {
    /// Simulation time of the newest gait command; before the first, of the first frame.
    heard_s: Option<f64>,
    after_s: f64,
    silent: bool,
}

impl MainSilence {
    pub fn new(after_s: f64) -> Self {
        MainSilence {
            heard_s: None,
            after_s,
            silent: false,
        }
    }

    /// A gait command for the frame at `sim_s`.
    pub fn heard(&mut self, sim_s: f64) {
        self.heard_s = Some(self.heard_s.map_or(sim_s, |h| h.max(sim_s)));
    }

    /// The frame at `now_s`; the change it brings, if any.
    pub fn frame(&mut self, now_s: f64) -> Option<MainChange> {
        let heard_s = *self.heard_s.get_or_insert(now_s);
        let silent = now_s - heard_s > self.after_s + 1e-9;
        if silent == self.silent {
            return None;
        }
        self.silent = silent;
        Some(if silent { MainChange::Silent } else { MainChange::Back })
    }

    pub fn silent(&self) -> bool {
        self.silent
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn main_proc_is_silent_only_after_its_deadline_and_back_with_its_next_gait_command() {
        let mut m = MainSilence::new(0.25);
        // A leg-proc that starts in the middle of a run counts from its first frame.
        assert_eq!(m.frame(10.0), None);
        m.heard(10.0);
        // Late gait commands (a frame or two) are not silence.
        assert_eq!(m.frame(10.2), None);
        assert_eq!(m.frame(10.26), Some(MainChange::Silent));
        assert!(m.silent());
        assert_eq!(m.frame(11.0), None);
        // An old command that arrives late does not bring it back.
        m.heard(9.0);
        assert_eq!(m.frame(11.005), None);
        m.heard(11.0);
        assert_eq!(m.frame(11.005), Some(MainChange::Back));
        assert!(!m.silent());
    }
}
