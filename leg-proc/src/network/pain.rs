//! Pain and the injury agent (paper §7.2, Fig 5): a sensor's pain is the inverse of the confidence
//! in it. Its sensor monitor and the consensus monitors excite it on each discrepancy they find
//! and inhibit it on each check it passes; the injury agent declares the sensor broken once the
//! pain rises above a threshold, and working again, reintegrated (paper §7.4), once it has fallen
//! back. A single error is averaged out by the checks that follow it: the paper's "retry".

use robot_model::config::NetworkParams;

/// What an injury agent decided about its sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Injury {
    /// The sensor's pain rose above the threshold: broken.
    Broken,
    /// A broken sensor's pain fell back: working again.
    Working,
}

/// One sensor's injury agent and the pain level it watches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InjuryAgent {
    pain: u8,
    broken: bool,
}

impl InjuryAgent {
    /// The pain level, 0..=`pain_max`.
    pub fn pain(&self) -> u8 {
        self.pain
    }

    /// True while the injury agent holds the sensor broken.
    pub fn is_broken(&self) -> bool {
        self.broken
    }

    /// A discrepancy: the pain rises by `pain_excite` (to at most `pain_max`); returns
    /// [`Injury::Broken`] when that makes the injury agent declare the sensor broken.
    pub fn excite(&mut self, params: &NetworkParams) -> Option<Injury> {
        self.pain = self.pain.saturating_add(params.pain_excite).min(params.pain_max);
        self.judge(params)
    }

    /// A check passed: the pain falls by `pain_inhibit`; returns [`Injury::Working`] when that
    /// makes the injury agent declare a broken sensor working again.
    pub fn inhibit(&mut self, params: &NetworkParams) -> Option<Injury> {
        self.inhibit_by(params.pain_inhibit, params)
    }

    /// A check passed that weighs less than a phase's: the pain falls by `step`.
    pub fn inhibit_by(&mut self, step: u8, params: &NetworkParams) -> Option<Injury> {
        self.pain = self.pain.saturating_sub(step);
        self.judge(params)
    }

    fn judge(&mut self, params: &NetworkParams) -> Option<Injury> {
        if !self.broken && self.pain > params.broken_above {
            self.broken = true;
            return Some(Injury::Broken);
        }
        if self.broken && self.pain <= params.working_at {
            self.broken = false;
            return Some(Injury::Working);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> NetworkParams {
        NetworkParams::default()
    }

    #[test]
    fn a_sensor_that_keeps_failing_is_broken_and_its_pain_stops_at_the_maximum() {
        let p = params();
        let mut h = InjuryAgent::default();
        let verdicts: Vec<Option<Injury>> = (0..6).map(|_| h.excite(&p)).collect();
        // 3, 6, 9 (not above 9), 12: broken.
        assert_eq!(verdicts, [None, None, None, Some(Injury::Broken), None, None]);
        assert!(h.is_broken());
        assert_eq!(h.pain(), p.pain_max);
    }

    #[test]
    fn a_single_error_is_averaged_out_by_the_checks_that_follow() {
        let p = params();
        let mut h = InjuryAgent::default();
        for _ in 0..200 {
            // One discrepancy in three checks: 3 up, 2 + 2 down.
            assert_eq!(h.excite(&p), None);
            for _ in 0..2 {
                assert_eq!(h.inhibit(&p), None);
            }
        }
        assert!(!h.is_broken());
        assert_eq!(h.pain(), 0);
    }

    #[test]
    fn a_repaired_sensor_is_working_again_once_its_pain_has_fallen_back() {
        let p = params();
        let mut h = InjuryAgent::default();
        for _ in 0..5 {
            h.excite(&p);
        }
        assert!(h.is_broken());
        // 15 → 3 takes six passed checks; the agent holds it broken until then.
        let verdicts: Vec<Option<Injury>> = (0..6).map(|_| h.inhibit(&p)).collect();
        assert!(verdicts[..5].iter().all(Option::is_none), "{verdicts:?}");
        assert_eq!(verdicts[5], Some(Injury::Working));
        assert!(!h.is_broken());
        // Between the two thresholds it does not flap back.
        for _ in 0..2 {
            assert_eq!(h.excite(&p), None);
        }
        assert_eq!(h.pain(), 9);
        assert!(!h.is_broken());
        // A lighter check takes off less.
        assert_eq!(h.inhibit_by(1, &p), None);
        assert_eq!(h.pain(), 8);
    }
}
