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
}
