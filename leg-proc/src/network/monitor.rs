//! The sensor monitors (paper §7.1.2, Fig 3): one per sensor, checking the sensor's readings
//! against the sensor model over time. Each check it passes inhibits the sensor's pain, each it
//! fails excites it:
//!
//! - every window of `network.window_frames` samples: no run of samples outside the plausible
//!   band (a broken wire), no more than a few spikes (erroneous readings), and no count repeated
//!   for `network.frozen_frames` samples (a frozen reading). A window read wholly on a
//!   converter rail that holds says nothing (a dead wire reads a rail) and is not counted;
//! - for a load sensor, every phase of the step cycle: its leg states followed an allowed
//!   sequence within the phase's timing windows ([`super::sensor_model::phase_plausible`]).
//!
//! A phase is recorded from its `network.phase_settle_frames`-th frame (the leg has only just
//! changed what it does) to its end; a step-down and a lift run on `network.phase_grace_frames`
//! frames into the next phase (a landing that settles, or a foot that lets go, just after the
//! walker moved on belongs to the phase that caused it).

use ipc_types::StepPhase;
use robot_model::config::NetworkParams;

use super::leg_state::LegState;
use super::sensor_model::{MAX_WINDOW, PhaseRecord, outside_band, spikes};

/// Records a sensor's leg states phase by phase, and hands over each finished phase once its
/// grace frames are over. A phase may come in parts (a stance is judged in halves: each half
/// holds part of the single support, when every stance foot carries load), each handed over on
/// its own.
#[derive(Debug, Clone, Default)]
pub struct PhaseRecorder {
    /// The phase being recorded, its part, its record, and frames since the phase began.
    current: Option<(StepPhase, u8, PhaseRecord, u32)>,
    /// A finished phase still taking its grace frames: phase, record, frames it lasted, grace left.
    finishing: Option<(StepPhase, PhaseRecord, u32, u32)>,
}

impl PhaseRecorder {
    /// One frame in part `part` of `phase`, in which the sensor's state would be
    /// `state_in(phase)` (`on_rail`: its reading sat on a converter rail); returns a phase (or
    /// part) whose recording is complete.
    pub fn push(
        &mut self,
        phase: StepPhase,
        part: u8,
        state_in: impl Fn(StepPhase) -> LegState,
        on_rail: bool,
        params: &NetworkParams,
    ) -> Option<(StepPhase, PhaseRecord)> {
        let mut done = None;
        match &mut self.current {
            Some((p, q, record, frames)) if *p == phase && *q == part => {
                if *frames >= params.phase_settle_frames {
                    record.push(state_in(phase), *frames, on_rail);
                }
                *frames += 1;
                self.push_grace(&state_in, on_rail, &mut done);
            }
            Some((p, _, record, frames)) if *p == phase => {
                // The next part of the same phase: the part before is done, and the new one
                // records at once (the phase has settled).
                let mut finished = *record;
                finished.next = Some(phase);
                done = Some((phase, finished));
                let mut record = PhaseRecord::default();
                record.push(state_in(phase), *frames, on_rail);
                self.current = Some((phase, part, record, *frames + 1));
            }
            _ => {
                // A phase change while the one before is still in its grace: that one ends now.
                if let Some((q, r, _, _)) = self.finishing.take() {
                    done = Some((q, r));
                }
                if let Some((p, _, mut record, frames)) = self.current.take() {
                    record.next = Some(phase);
                    // Only a step-down (a landing settles) and a lift (a foot lets go) run on
                    // into the next phase; the load at the start of a step-down or a lift is the
                    // new phase's own.
                    let grace = match p {
                        StepPhase::StepDown | StepPhase::Lift => params.phase_grace_frames,
                        StepPhase::Swing | StepPhase::Stance => 0,
                    };
                    self.finishing = Some((p, record, frames, grace));
                    self.push_grace(&state_in, on_rail, &mut done);
                }
                self.current = Some((phase, part, PhaseRecord::default(), 1));
            }
        }
        done
    }

    fn push_grace(
        &mut self,
        state_in: &impl Fn(StepPhase) -> LegState,
        on_rail: bool,
        done: &mut Option<(StepPhase, PhaseRecord)>,
    ) {
        let Some((p, record, frames, grace)) = &mut self.finishing else {
            return;
        };
        if *grace > 0 {
            record.push(state_in(*p), *frames, on_rail);
            *frames += 1;
            *grace -= 1;
        }
        if *grace == 0 {
            *done = done.or(Some((*p, *record)));
            self.finishing = None;
        }
    }
}

/// The outcome of one check of a sensor monitor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    Passed,
    Failed,
}

impl Check {
    pub fn of(passed: bool) -> Check {
        if passed { Check::Passed } else { Check::Failed }
    }
}

/// The sensor monitor of one sensor.
#[derive(Debug, Clone)]
pub struct SensorMonitor {
    band: (u8, u8),
    /// The spike limit while the signal may chatter (counts).
    loaded_spike_counts: f32,
    window: [u8; MAX_WINDOW],
    len: usize,
    /// Every sample of the window came while the sensor's signal should be quiet.
    quiet: bool,
    /// The last sample, and how many samples in a row have read exactly it.
    last: Option<u8>,
    same_run: u32,
    /// Spikes found since [`Self::take_spikes`] was last called.
    spikes: u32,
    /// The last window had samples outside the band (a rail: a broken wire).
    railed: bool,
}

impl SensorMonitor {
    /// A monitor whose plausible band is `[low, high]` counts, and whose spikes while the signal
    /// may chatter are `loaded_spike_counts` from both neighbours.
    pub fn new(low: u8, high: u8, loaded_spike_counts: f32) -> Self {
        SensorMonitor {
            band: (low, high),
            loaded_spike_counts,
            window: [0; MAX_WINDOW],
            len: 0,
            quiet: true,
            last: None,
            same_run: 0,
            spikes: 0,
            railed: false,
        }
    }

    /// One raw sample (counts); the check of a window once it is full. `quiet`: the sensor's
    /// signal should be smooth now, so that spikes in it are erratic readings (a joint's signals
    /// always are; a load sensor's only while its foot is in the air, for a foot's contact load
    /// chatters as the foot settles: on the ground, only larger and more frequent spikes count). The last two samples of a window begin the next one, so
    /// every sample is judged as a spike with both its neighbours.
    pub fn sample(&mut self, counts: u8, quiet: bool, params: &NetworkParams) -> Option<Check> {
        let n = (params.window_frames as usize).clamp(4, MAX_WINDOW);
        self.window[self.len] = counts;
        self.len += 1;
        self.quiet &= quiet;
        self.same_run = if self.last == Some(counts) {
            self.same_run + 1
        } else {
            1
        };
        self.last = Some(counts);
        if self.len < n {
            return None;
        }
        let w = &self.window[..n];
        let railed = outside_band(w, self.band.0, self.band.1) >= params.band_violations as usize;
        let (found, allowed) = if self.quiet {
            (spikes(w, params.spike_counts), params.spikes_allowed)
        } else {
            (spikes(w, self.loaded_spike_counts), params.loaded_spikes_allowed)
        };
        self.spikes += found as u32;
        let erratic = found > allowed as usize;
        // A converter reading a live signal through a count of noise does not repeat one count
        // for long; a frozen reading does (a reading on a rail may: that is the band's to judge).
        let frozen = params.frozen_frames > 0 && self.same_run >= params.frozen_frames && !matches!(counts, 0 | 255);
        // A window read wholly on a rail passes only the checks a dead wire passes too: it says
        // nothing for the sensor.
        let informative = w.iter().any(|c| !matches!(c, 0 | 255));
        self.window.copy_within(n - 2..n, 0);
        self.len = 2;
        self.quiet = quiet;
        self.railed = railed;
        let ok = !railed && !erratic && !frozen;
        (informative || !ok).then_some(Check::of(ok))
    }
}

impl SensorMonitor {
    /// True if the last window failed for samples outside the band.
    pub fn railed(&self) -> bool {
        self.railed
    }

    /// The spikes found since the last call (for the sensor model's check of a whole phase).
    pub fn take_spikes(&mut self) -> u32 {
        std::mem::take(&mut self.spikes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wire_at_the_rail_fails_its_windows_and_a_lone_glitch_does_not() {
        let p = NetworkParams::default();
        let mut m = SensorMonitor::new(20, 255, 48.0);
        let mut checks = Vec::new();
        for i in 0..100 {
            let c = if i == 17 { 0 } else { 43 + (i % 3) as u8 };
            checks.extend(m.sample(c, true, &p));
        }
        assert!(
            checks.len() >= 10 && checks.iter().all(|c| *c == Check::Passed),
            "{checks:?}"
        );
        let checks: Vec<_> = (0..30).filter_map(|_| m.sample(0, true, &p)).collect();
        assert!(
            checks.len() >= 3 && checks.iter().all(|c| *c == Check::Failed),
            "{checks:?}"
        );
    }

    #[test]
    fn a_frozen_reading_fails_but_a_quiet_one_with_noise_does_not() {
        let p = NetworkParams::default();
        let mut m = SensorMonitor::new(3, 252, 80.0);
        let noisy: Vec<_> = (0..60)
            .filter_map(|i| m.sample(120 + (i * 7 % 3) as u8, true, &p))
            .collect();
        assert!(noisy.iter().all(|c| *c == Check::Passed));
        let frozen: Vec<_> = (0..60).filter_map(|_| m.sample(131, true, &p)).collect();
        assert_eq!(frozen.last(), Some(&Check::Failed));
        let mut rail = SensorMonitor::new(0, 255, 80.0);
        let zeros: Vec<_> = (0..60).filter_map(|_| rail.sample(0, true, &p)).collect();
        assert!(
            zeros.is_empty(),
            "a window wholly on a rail: neither a pass nor a failure (a dead wire reads it too)"
        );
    }

    #[test]
    fn erratic_readings_fail_their_windows() {
        let p = NetworkParams::default();
        let mut m = SensorMonitor::new(3, 252, 80.0);
        let checks: Vec<_> = (0..60)
            .filter_map(|i| m.sample(if i % 2 == 0 { 120 } else { 220 }, true, &p))
            .collect();
        assert!(!checks.is_empty() && checks.iter().all(|c| *c == Check::Failed));
    }

    #[test]
    fn a_phase_is_handed_over_after_its_grace_frames_with_them_in_it() {
        let p = NetworkParams::default();
        let mut r = PhaseRecorder::default();
        let load = |loaded: bool| move |phase| LegState::of_load(phase, loaded, false);
        let n = p.phase_settle_frames + 10;
        let mut done = Vec::new();
        for _ in 0..n {
            done.extend(r.push(StepPhase::Swing, 0, load(false), false, &p));
        }
        // Step-down: the foot lands just after it, in the grace frames.
        for _ in 0..n {
            done.extend(r.push(StepPhase::StepDown, 0, load(false), false, &p));
        }
        assert_eq!(done.len(), 1, "the swing is handed over during the step-down");
        assert_eq!(done[0].0, StepPhase::Swing);
        for _ in 0..p.phase_grace_frames {
            done.extend(r.push(StepPhase::Stance, 0, load(true), false, &p));
        }
        let (phase, record) = done[1];
        assert_eq!(phase, StepPhase::StepDown);
        assert_eq!(record.last, Some(LegState::End), "the landing in its grace counts");
        assert_eq!(record.frames, 10 + p.phase_grace_frames);
    }
}
