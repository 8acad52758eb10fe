//! How each sensor channel's physical value maps to raw 8-bit A/D counts (DESIGN §5).
//!
//! The nominal calibration is linear over the channel's range in [`SensorParams::range`]:
//! the range's low end reads 0 counts, its high end 255. A real channel deviates from nominal in
//! gain and offset; leg-proc decodes with the nominal calibration and recalibrates offsets.

use ipc_types::Channel;

use crate::config::SensorParams;

/// Full-scale count of the 8-bit A/D converter.
pub const FULL_SCALE_COUNTS: f32 = 255.0;

/// A linear map between a physical value and counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelCalibration {
    /// Counts per physical unit.
    pub gain: f32,
    /// Counts at physical value zero.
    pub offset: f32,
}

impl ChannelCalibration {
    /// The nominal calibration of `channel`.
    pub fn nominal(sensors: &SensorParams, channel: Channel) -> Self {
        let [lo, hi] = sensors.range[channel.index()];
        let gain = FULL_SCALE_COUNTS / (hi - lo);
        ChannelCalibration {
            gain,
            offset: -lo * gain,
        }
    }

    /// Counts for a physical value, before quantisation and clamping.
    pub fn to_counts(&self, value: f32) -> f32 {
        self.offset + self.gain * value
    }

    /// The physical value of a count.
    pub fn to_value(&self, counts: f32) -> f32 {
        (counts - self.offset) / self.gain
    }
}

/// The inclinometer's nominal calibration: roll over ±`roll_range_deg` and pitch over
/// ±`pitch_range_deg`, each centred on count 127.5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InclinometerCalibration {
    pub roll_range_deg: f32,
    pub pitch_range_deg: f32,
}

impl InclinometerCalibration {
    pub fn new(sensors: &SensorParams) -> Self {
        InclinometerCalibration {
            roll_range_deg: sensors.roll_range_deg,
            pitch_range_deg: sensors.pitch_range_deg,
        }
    }

    /// Counts for roll and pitch (degrees), before noise and quantisation.
    pub fn to_counts(&self, roll_deg: f32, pitch_deg: f32) -> (f32, f32) {
        let half = 0.5 * FULL_SCALE_COUNTS;
        (
            roll_deg / self.roll_range_deg * half + half,
            pitch_deg / self.pitch_range_deg * half + half,
        )
    }

    /// Roll and pitch (degrees) of a reading.
    pub fn to_degrees(&self, roll_counts: u8, pitch_counts: u8) -> (f32, f32) {
        let half = 0.5 * FULL_SCALE_COUNTS;
        (
            (roll_counts as f32 - half) / half * self.roll_range_deg,
            (pitch_counts as f32 - half) / half * self.pitch_range_deg,
        )
    }
}

/// Quantises to the 8-bit converter: rounds and clamps at the rails.
pub fn quantise(counts: f32) -> u8 {
    if counts.is_nan() {
        0
    } else {
        counts.round().clamp(0.0, FULL_SCALE_COUNTS) as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_ends_read_the_rails_and_values_round_trip() {
        let s = SensorParams::default();
        for ch in Channel::ALL {
            let c = ChannelCalibration::nominal(&s, *ch);
            let [lo, hi] = s.range[ch.index()];
            assert_eq!(quantise(c.to_counts(lo)), 0);
            assert_eq!(quantise(c.to_counts(hi)), 255);
            let mid = 0.5 * (lo + hi);
            assert!((c.to_value(c.to_counts(mid)) - mid).abs() < 1e-5);
        }
        assert_eq!(quantise(-3.0), 0);
        assert_eq!(quantise(300.0), 255);
    }

    #[test]
    fn the_inclinometer_reads_back_within_a_count() {
        let c = InclinometerCalibration::new(&SensorParams::default());
        for (roll, pitch) in [(0.0, 0.0), (10.0, -5.0), (-30.0, 60.0)] {
            let (r, p) = c.to_counts(roll, pitch);
            let (r2, p2) = c.to_degrees(quantise(r), quantise(p));
            assert!((r2 - roll).abs() <= c.roll_range_deg / 127.5 && (p2 - pitch).abs() <= c.pitch_range_deg / 127.5);
        }
    }
}
