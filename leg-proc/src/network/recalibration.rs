//! Dynamic recalibration (paper §7.3.2): each sensor's DC offset is re-estimated from the leg
//! states in which its true value is known, and the decoder subtracts it, so that the sensor
//! model's reference values stay right as a sensor decalibrates. As in the paper, the gain is
//! taken as constant and any decalibration as DC offset.
//!
//! - **Load sensors** ([`ZeroLoadRecalibration`]): in the air, during a swing, a load sensor reads
//!   zero load. The median of its last few in-band samples is its offset, and successive swings
//!   give the rate at which it drifts, so that the estimate keeps up with a drift between swings.
//! - **Velocity sensors** ([`RateRecalibration`]): the velocity reading integrated over a window
//!   must match the change of the joint's potentiometer over it; the mean residual is the
//!   velocity sensor's offset, tracked with its drift rate by an alpha-beta filter.
//!
//! The potentiometers have no such reference on the leg (the servo closes on them), so they are
//! not recalibrated. A broken sensor is not recalibrated; an estimate beyond
//! `network.recalibration_max_counts` is not believed (a reading that far off is a fault for
//! the monitors, not a decalibration).

use robot_model::config::NetworkParams;

/// The most recent samples of a swing the running median is taken over.
const RECENT_SAMPLES: usize = 8;

/// The offset of a load sensor from its swings.
#[derive(Debug, Clone)]
pub struct ZeroLoadRecalibration {
    /// Counts at zero load, by the nominal calibration.
    zero_counts: f32,
    /// The swing's most recent usable samples (a ring), and how many it has taken.
    recent: [u8; RECENT_SAMPLES],
    taken: usize,
    /// The offset measured in the current swing so far.
    measured: Option<f32>,
    /// The last swing's estimate and when it was made (s), and the drift rate (counts/s).
    estimate: Option<(f32, f64)>,
    drift_counts_s: f32,
    in_swing: bool,
}

impl ZeroLoadRecalibration {
    pub fn new(zero_counts: f32) -> Self {
        ZeroLoadRecalibration {
            zero_counts,
            recent: [0; RECENT_SAMPLES],
            taken: 0,
            measured: None,
            estimate: None,
            drift_counts_s: 0.0,
            in_swing: false,
        }
    }

    fn median(&self) -> f32 {
        let mut s = self.recent;
        let s = &mut s[..self.taken.min(RECENT_SAMPLES)];
        s.sort_unstable();
        let n = s.len();
        if n % 2 == 1 {
            s[n / 2] as f32
        } else {
            0.5 * (s[n / 2 - 1] as f32 + s[n / 2] as f32)
        }
    }

    /// One frame: `counts` is the raw sample, `in_air` whether the leg is in the settled part of
    /// a swing, `usable` whether the sample may be used (in band, sensor not broken). In the air,
    /// the median of the swing's last few samples is the offset at once, so that a step of the
    /// offset is followed within a few samples; at the swing's end it is kept, and successive
    /// swings give the drift.
    pub fn update(&mut self, counts: u8, in_air: bool, usable: bool, now_s: f64, params: &NetworkParams) {
        if in_air {
            self.in_swing = true;
            if usable {
                self.recent[self.taken % RECENT_SAMPLES] = counts;
                self.taken += 1;
                let n = self.taken.min(RECENT_SAMPLES);
                let recent = &self.recent[..n];
                let spread = recent.iter().max().unwrap_or(&0) - recent.iter().min().unwrap_or(&0);
                if self.taken >= params.recalibration_min_samples as usize
                    && spread as f32 <= params.recalibration_spread_counts
                {
                    let m = self.median() - self.zero_counts;
                    self.measured = (m.abs() <= params.recalibration_max_counts).then_some(m);
                }
            }
            return;
        }
        if !std::mem::take(&mut self.in_swing) {
            return;
        }
        if let Some(measured) = self.measured.take() {
            if let Some((previous, at)) = self.estimate {
                let dt = (now_s - at) as f32;
                if dt > 0.0 {
                    let max = params.recalibration_max_drift_counts_s;
                    let rate = (measured - previous) / dt;
                    self.drift_counts_s += params.recalibration_drift_gain * (rate - self.drift_counts_s);
                    self.drift_counts_s = self.drift_counts_s.clamp(-max, max);
                }
            }
            self.estimate = Some((measured, now_s));
        }
        self.taken = 0;
    }

    /// Forgets the drift (the sensor was declared broken: what it read is no guide to it).
    pub fn forget_drift(&mut self) {
        self.drift_counts_s = 0.0;
    }

    /// The offset (counts) at `now_s`: in the air the swing's own, else the last swing's moved on
    /// by the drift (for at most `network.recalibration_extrapolate_s`: a leg that stopped
    /// stepping keeps a bounded guess).
    pub fn offset(&self, now_s: f64, params: &NetworkParams) -> f32 {
        if let Some(m) = self.measured {
            return m;
        }
        self.estimate.map_or(0.0, |(e, at)| {
            let dt = ((now_s - at) as f32).clamp(0.0, params.recalibration_extrapolate_s);
            e + self.drift_counts_s * dt
        })
    }
}

/// The offset of a velocity sensor from its joint's potentiometer: over a step cycle, the
/// velocity reading's mean must be the potentiometer's change over the cycle divided by its time
/// (about zero: the leg comes back to where it was). The cycle's residual is the velocity
/// sensor's offset at the cycle's middle; successive cycles give its drift.
#[derive(Debug, Clone, Copy, Default)]
pub struct RateRecalibration {
    /// Offset (counts of the velocity channel) at `at_s`, and its drift (counts/s).
    offset: f32,
    at_s: f64,
    drift_counts_s: f32,
    /// This cycle so far: the sum of the velocity's counts, their number, and the
    /// potentiometer's angle (rad) and the time at its start.
    sum_counts: f64,
    frames: u32,
    start: Option<(f32, f64)>,
    /// Offset, its time and drift before the last cycle changed them.
    before_last_cycle: Option<(f32, f64, f32)>,
}

impl RateRecalibration {
    /// Takes back what the last cycle taught: its potentiometer was declared broken since, and
    /// may have been failing in it already.
    pub fn undo_last_cycle(&mut self) {
        if let Some((offset, at_s, drift)) = self.before_last_cycle.take() {
            self.offset = offset;
            self.at_s = at_s;
            self.drift_counts_s = drift;
        }
    }

    /// The offset (counts) at `now_s`, moved on by its drift (for at most
    /// `network.recalibration_extrapolate_s` past the last cycle).
    pub fn offset(&self, now_s: f64, params: &NetworkParams) -> f32 {
        let dt = ((now_s - self.at_s) as f32).clamp(0.0, params.recalibration_extrapolate_s);
        self.offset + self.drift_counts_s * dt
    }

    /// One frame's velocity reading (counts), usable for the cycle's mean.
    pub fn sample(&mut self, counts: f32) {
        self.sum_counts += counts as f64;
        self.frames += 1;
    }

    /// A frame the reading could not be used in (out of band, erratic, the sensor broken): the
    /// cycle is not judged.
    pub fn spoil(&mut self) {
        self.start = None;
    }

    /// A new step cycle begins at `now_s` with the potentiometer at `angle_rad`. The velocity
    /// channel reads `zero_counts` at rest and `gain` counts per rad/s.
    pub fn cycle(&mut self, angle_rad: f32, now_s: f64, zero_counts: f32, gain: f32, params: &NetworkParams) {
        if let Some((start_angle, start_s)) = self.start
            && self.frames >= params.recalibration_min_cycle_frames
        {
            let span = (now_s - start_s) as f32;
            let expected = zero_counts + gain * (angle_rad - start_angle) / span;
            let measured = (self.sum_counts / self.frames as f64) as f32 - expected;
            let middle = start_s + 0.5 * span as f64;
            if measured.abs() <= params.recalibration_max_counts {
                self.before_last_cycle = Some((self.offset, self.at_s, self.drift_counts_s));
                let predicted = self.offset(middle, params);
                let error = measured - predicted;
                let max = params.recalibration_max_drift_counts_s;
                self.drift_counts_s =
                    (self.drift_counts_s + params.recalibration_drift_gain * error / span).clamp(-max, max);
                self.offset = predicted + params.rate_recalibration_gain * error;
                self.at_s = middle;
            }
        }
        self.sum_counts = 0.0;
        self.frames = 0;
        self.start = Some((angle_rad, now_s));
    }

    /// Jumps to a new offset at `now_s` (a DC step the monitors saw as a steady residual).
    pub fn step_to(&mut self, offset_counts: f32, now_s: f64, params: &NetworkParams) {
        let max = params.recalibration_max_counts;
        self.offset = offset_counts.clamp(-max, max);
        self.at_s = now_s;
        self.drift_counts_s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn swing(r: &mut ZeroLoadRecalibration, level: f32, t0: f64, p: &NetworkParams) {
        for i in 0..40 {
            let noise = [0.0, 1.0, -1.0, 0.0, 2.0][i % 5];
            r.update(
                (level + noise).round().clamp(0.0, 255.0) as u8,
                true,
                true,
                t0 + i as f64 * 0.005,
                p,
            );
        }
        r.update(0, false, true, t0 + 0.2, p);
    }

    /// The vertical force's counts at zero load, by the default nominal calibration.
    const ZERO_LOAD: f32 = 82.7;

    #[test]
    fn a_load_sensors_offset_is_its_median_in_the_air() {
        let p = NetworkParams::default();
        for offset in [51.0, -51.0] {
            let mut r = ZeroLoadRecalibration::new(ZERO_LOAD);
            assert_eq!(r.offset(0.0, &p), 0.0);
            swing(&mut r, ZERO_LOAD + offset, 0.0, &p);
            assert!((r.offset(0.2, &p) - offset).abs() <= 1.0, "{}", r.offset(0.2, &p));
        }
    }

    #[test]
    fn a_drifting_load_sensor_is_followed_between_swings() {
        let p = NetworkParams::default();
        let mut r = ZeroLoadRecalibration::new(ZERO_LOAD);
        let rate = 2.55f32;
        let mut worst = 0.0f32;
        for cycle in 0..20 {
            let t0 = cycle as f64 * 1.1;
            swing(&mut r, ZERO_LOAD + rate * (t0 as f32 + 0.1), t0, &p);
            if cycle >= 5 {
                for k in 0..10 {
                    let t = t0 + 0.2 + k as f64 * 0.09;
                    worst = worst.max((r.offset(t, &p) - rate * t as f32).abs());
                }
            }
        }
        assert!(worst < 2.0, "off by {worst} counts");
    }

    #[test]
    fn a_reading_far_off_zero_is_not_taken_for_an_offset() {
        let p = NetworkParams::default();
        let mut r = ZeroLoadRecalibration::new(ZERO_LOAD);
        swing(&mut r, 250.0, 0.0, &p);
        assert_eq!(r.offset(0.2, &p), 0.0);
    }

    #[test]
    fn a_velocity_offset_and_its_drift_are_tracked_cycle_by_cycle() {
        let p = NetworkParams::default();
        let mut r = RateRecalibration::default();
        let (zero, gain, dt) = (127.5f32, 255.0 / 16.0, 0.005);
        // A joint swinging ±0.3 rad at 1 Hz, its velocity sensor off by 20 counts and drifting
        // 2.55 counts/s (1 % of its range a second) for 20 s, with a count of noise.
        let noise = [0.6, -1.1, 0.2, 0.9, -0.4, -0.8, 1.2, 0.1, -0.5, 0.3];
        let mut worst = 0.0f32;
        for k in 0..(20.0 / dt) as usize {
            let t = k as f64 * dt;
            let w = std::f64::consts::TAU;
            let (angle, rate) = (0.3 * (w * t).sin(), 0.3 * w * (w * t).cos());
            let truth = 20.0 + 2.55 * t as f32;
            if k % 200 == 0 {
                r.cycle(angle as f32, t, zero, gain, &p);
            }
            let reading = zero + gain * rate as f32 + truth + noise[k % 10];
            r.sample(reading.round().clamp(0.0, 255.0));
            if t > 8.0 {
                worst = worst.max((r.offset(t, &p) - truth).abs());
            }
        }
        assert!(worst < 2.0, "off by {worst} counts");
    }
}
