//! The one sensor pipeline every reading goes through (DESIGN §5): a channel's physical value →
//! its own gain and offset (each real channel deviates a little from the nominal calibration) →
//! Gaussian noise → the 8-bit A/D converter. Faults act on this pipeline.

use ipc_types::{CHANNELS_PER_LEG, Channel, LEG_COUNT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use robot_model::calibration::{ChannelCalibration, InclinometerCalibration, quantise};
use robot_model::config::SensorParams;

/// One physical channel: its true calibration.
#[derive(Debug, Clone, Copy)]
pub struct ChannelModel {
    pub calibration: ChannelCalibration,
}

/// Every channel of every leg, plus the inclinometer, with a seeded noise source.
pub struct SensorPipeline {
    channels: [[ChannelModel; CHANNELS_PER_LEG]; LEG_COUNT],
    rng: ChaCha8Rng,
    noise: Normal<f32>,
    inclinometer: InclinometerCalibration,
}

impl SensorPipeline {
    /// Draws each channel's true gain and offset around nominal from `seed`.
    pub fn new(params: &SensorParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let spread = Normal::new(0.0f32, 1.0).expect("unit normal");
        let channels = std::array::from_fn(|_| {
            std::array::from_fn(|c| {
                let nominal = ChannelCalibration::nominal(params, Channel::ALL[c]);
                let gain = nominal.gain * (1.0 + params.gain_spread * spread.sample(&mut rng));
                let offset = nominal.offset + params.offset_spread_counts * spread.sample(&mut rng);
                ChannelModel {
                    calibration: ChannelCalibration { gain, offset },
                }
            })
        });
        SensorPipeline {
            channels,
            noise: Normal::new(0.0, params.noise_counts.max(0.0)).expect("noise sigma is finite"),
            rng,
            inclinometer: InclinometerCalibration::new(params),
        }
    }

    /// Reads one leg's ten physical values (in [`Channel`] order) as raw counts.
    pub fn read_leg(&mut self, leg: usize, values: &[f32; CHANNELS_PER_LEG]) -> [u8; CHANNELS_PER_LEG] {
        std::array::from_fn(|c| {
            let counts = self.channels[leg][c].calibration.to_counts(values[c]) + self.noise.sample(&mut self.rng);
            quantise(counts)
        })
    }

    /// The inclinometer: roll over ±range and pitch over a full turn, as counts.
    pub fn read_inclinometer(&mut self, roll_deg: f32, pitch_deg: f32) -> (u8, u8) {
        let (roll, pitch) = self.inclinometer.to_counts(roll_deg, pitch_deg);
        let roll = roll + self.noise.sample(&mut self.rng);
        let pitch = pitch + self.noise.sample(&mut self.rng);
        (quantise(roll), quantise(pitch))
    }

    /// A uniform random number in [0, 1) from the pipeline's seeded source.
    pub fn uniform(&mut self) -> f32 {
        self.rng.random()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_reads_the_same_counts() {
        let p = SensorParams::default();
        let values = [0.1, 0.2, 1.4, 0.0, 0.5, -0.5, 0.1, 9.0, -0.2, 0.003];
        let mut a = SensorPipeline::new(&p, 7);
        let mut b = SensorPipeline::new(&p, 7);
        for _ in 0..10 {
            assert_eq!(a.read_leg(3, &values), b.read_leg(3, &values));
        }
    }

    #[test]
    fn counts_stay_within_a_few_counts_of_the_nominal_calibration() {
        let p = SensorParams::default();
        let mut s = SensorPipeline::new(&p, 1);
        let values = [0.1, 0.2, 1.4, 0.0, 0.5, -0.5, 0.1, 9.0, -0.2, 0.003];
        let counts = s.read_leg(0, &values);
        for (c, ch) in Channel::ALL.iter().enumerate() {
            let nominal = ChannelCalibration::nominal(&p, *ch).to_counts(values[c]);
            assert!(
                (counts[c] as f32 - nominal).abs() < 5.0,
                "{ch}: {} vs {nominal}",
                counts[c]
            );
        }
    }
}
