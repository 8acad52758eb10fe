//! The one sensor pipeline every reading goes through (DESIGN §5), a real robot's and not an
//! ideal one:
//!
//! physical value → the channel's own gain and offset (each real channel deviates a little from
//! the nominal calibration) → its slow natural offset wander → Gaussian noise → the 8-bit A/D
//! converter, where a rare glitch replaces the sample with a random count.
//!
//! The joint velocity channels measure no true rate: they are the potentiometer signal, with its
//! analog noise, differentiated in analog and band-limited by a first-order low-pass
//! ([`AnalogDifferentiator`], stepped with the physics), so they lag and carry noise. Injected
//! faults ([`crate::faults`]) act on this pipeline: an offset or drift on the analog signal, a
//! disconnected, stuck or noisy channel on the converter's output.
//!
//! The body's rate gyro ([`RateGyro`], three axes) is a digital part beside the A/D: it averages
//! the body's rates of turn over each frame, and adds on each axis the zero-rate offset left by
//! its calibration, its slow in-run wander and white noise. It draws from its own noise stream,
//! so the channels above read the same with or without it.

use ipc_types::{CHANNELS_PER_LEG, Channel, JOINTS_PER_LEG, Joint, LEG_COUNT, Leg};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier3d::glamx::Quat;
use robot_model::calibration::{ChannelCalibration, FULL_SCALE_COUNTS, InclinometerCalibration, quantise};
use robot_model::config::{Rates, SensorParams};

use crate::faults::SensorFaults;
use crate::hexapod::Hexapod;

/// One frame of raw counts: every leg's channels, the inclinometer and the gyro.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameCounts {
    pub legs: [[u8; CHANNELS_PER_LEG]; LEG_COUNT],
    pub roll_counts: u8,
    pub pitch_counts: u8,
    pub rate_counts: [i16; 3],
}

/// One physical channel: its true calibration.
#[derive(Debug, Clone, Copy)]
pub struct ChannelModel {
    pub calibration: ChannelCalibration,
}

/// A potentiometer signal differentiated in analog: `τ·ẏ + y = du/dt`, stepped at the physics
/// rate on the potentiometer's analog signal `u` (rad).
#[derive(Debug, Clone, Copy, Default)]
pub struct AnalogDifferentiator {
    last_input: Option<f32>,
    /// The output (rad/s).
    pub rate: f32,
}

impl AnalogDifferentiator {
    /// One step of `dt` seconds to input `u`, with time constant `tau` (s).
    pub fn step(&mut self, u: f32, dt: f32, tau: f32) {
        if let Some(last) = self.last_input {
            let derivative = (u - last) / dt;
            self.rate += (derivative - self.rate) * (dt / tau.max(dt));
        }
        self.last_input = Some(u);
    }
}

/// A channel's slow natural offset wander (counts): an Ornstein-Uhlenbeck drift about zero.
#[derive(Debug, Clone, Copy, Default)]
struct Wander {
    counts: f32,
}

impl Wander {
    /// Advances by `dt` seconds: relaxes toward zero with time constant `time_s`, and is driven
    /// so that its standard deviation stays `sigma`.
    fn step(&mut self, dt: f32, sigma: f32, time_s: f32, unit_normal: f32) {
        if time_s <= 0.0 || sigma <= 0.0 {
            return;
        }
        let a = dt / time_s;
        self.counts += -self.counts * a + sigma * (2.0 * a).sqrt() * unit_normal;
    }
}

/// A glitch: with probability `p` per sample, the sample is replaced by a random value
/// (`any`), as a converter's rare wrong reading is.
fn glitch<T>(rng: &mut ChaCha8Rng, p: f32, any: impl FnOnce(&mut ChaCha8Rng) -> T) -> Option<T> {
    (p > 0.0 && rng.random::<f32>() < p).then(|| any(rng))
}

/// The body's rate gyro: on each axis the mean rate of turn over a frame, with the part's offset,
/// its wander and noise, as signed 16-bit counts.
#[derive(Debug, Clone)]
pub struct RateGyro {
    rng: ChaCha8Rng,
    unit: Normal<f32>,
    /// Per axis, the zero-rate offset left after calibration (°/s).
    bias_dps: [f32; 3],
    /// Per axis, its in-run wander (°/s; [`Wander`] in °/s instead of counts).
    wander: [Wander; 3],
    /// The body's orientation at the last physics step.
    last_orientation: Option<Quat>,
    /// The body's turn about each of its axes since the last reading (rad), and the time it
    /// took (s).
    turned_rad: [f32; 3],
    turned_s: f32,
}

/// The gyro's noise stream, apart from the channels' (a ChaCha stream number).
const GYRO_NOISE_STREAM: u64 = 1;

impl RateGyro {
    pub fn new(params: &SensorParams, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(GYRO_NOISE_STREAM);
        let unit = Normal::new(0.0f32, 1.0).expect("unit normal");
        let bias_dps = std::array::from_fn(|_| params.gyro_bias_spread_dps * unit.sample(&mut rng));
        let wander = std::array::from_fn(|_| Wander {
            counts: params.gyro_bias_wander_dps * unit.sample(&mut rng),
        });
        RateGyro {
            rng,
            unit,
            bias_dps,
            wander,
            last_orientation: None,
            turned_rad: [0.0; 3],
            turned_s: 0.0,
        }
    }

    /// One physics step of `dt` seconds, after which the body's orientation is `orientation`
    /// (a unit quaternion x, y, z, w). The turn is taken from the orientations, not from the
    /// solver's angular velocity: the solver also moves the body by its position corrections,
    /// which no velocity shows.
    pub fn sense(&mut self, orientation: [f32; 4], dt: f32) {
        let now = Quat::from_array(orientation);
        if let Some(last) = self.last_orientation {
            // The turn from the last orientation to this one, in the body's frame; q and −q are
            // the same orientation.
            let mut turn = last.inverse() * now;
            if turn.w < 0.0 {
                turn = -turn;
            }
            let v = turn.to_scaled_axis();
            for (turned, v) in self.turned_rad.iter_mut().zip([v.x, v.y, v.z]) {
                *turned += v;
            }
            self.turned_s += dt;
        }
        self.last_orientation = Some(now);
    }

    /// The reading of the frame that ends now (counts per axis), `frame_dt` seconds after the
    /// last.
    pub fn read(&mut self, params: &SensorParams, frame_dt: f32) -> [i16; 3] {
        let span_s = self.turned_s;
        let turned = std::mem::take(&mut self.turned_rad);
        self.turned_s = 0.0;
        std::array::from_fn(|k| {
            let rate_dps = if span_s > 0.0 {
                (turned[k] / span_s).to_degrees()
            } else {
                0.0
            };
            let unit = self.unit.sample(&mut self.rng);
            let (sigma, time_s) = (params.gyro_bias_wander_dps, params.gyro_bias_wander_time_s);
            self.wander[k].step(frame_dt, sigma, time_s, unit);
            if let Some(any) = glitch(&mut self.rng, params.glitch_probability, |rng| rng.random()) {
                return any;
            }
            let noise = params.gyro_noise_dps * self.unit.sample(&mut self.rng);
            let counts = (rate_dps + self.bias_dps[k] + self.wander[k].counts + noise) * params.gyro_counts_per_dps;
            counts.round().clamp(i16::MIN as f32, i16::MAX as f32) as i16
        })
    }

    /// The gyro's zero-rate offset on each axis right now (°/s): what its reading of a still
    /// body averages.
    pub fn offset_dps(&self) -> [f32; 3] {
        std::array::from_fn(|k| self.bias_dps[k] + self.wander[k].counts)
    }
}

/// Every channel of every leg, plus the inclinometer and the gyro, with a seeded noise source.
pub struct SensorPipeline {
    params: SensorParams,
    channels: [[ChannelModel; CHANNELS_PER_LEG]; LEG_COUNT],
    wander: [[Wander; CHANNELS_PER_LEG]; LEG_COUNT],
    inclinometer_wander: [Wander; 2],
    differentiators: [[AnalogDifferentiator; JOINTS_PER_LEG]; LEG_COUNT],
    rng: ChaCha8Rng,
    unit: Normal<f32>,
    inclinometer: InclinometerCalibration,
    gyro: RateGyro,
    physics_dt: f32,
    frame_dt: f32,
    /// The injected sensor faults.
    pub faults: SensorFaults,
}

impl SensorPipeline {
    /// Draws each channel's true gain and offset around nominal from `seed`.
    pub fn new(params: &SensorParams, rates: &Rates, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0f32, 1.0).expect("unit normal");
        let channels = std::array::from_fn(|_| {
            std::array::from_fn(|c| {
                let nominal = ChannelCalibration::nominal(params, Channel::ALL[c]);
                let gain = nominal.gain * (1.0 + params.gain_spread * unit.sample(&mut rng));
                let offset = nominal.offset + params.offset_spread_counts * unit.sample(&mut rng);
                ChannelModel {
                    calibration: ChannelCalibration { gain, offset },
                }
            })
        });
        // Each channel's wander starts somewhere in its range, not at zero.
        let wander = std::array::from_fn(|_| {
            std::array::from_fn(|_| Wander {
                counts: params.wander_counts * unit.sample(&mut rng),
            })
        });
        let inclinometer_wander = std::array::from_fn(|_| Wander {
            counts: params.wander_counts * unit.sample(&mut rng),
        });
        SensorPipeline {
            params: params.clone(),
            channels,
            wander,
            inclinometer_wander,
            differentiators: [[AnalogDifferentiator::default(); JOINTS_PER_LEG]; LEG_COUNT],
            unit,
            rng,
            inclinometer: InclinometerCalibration::new(params),
            gyro: RateGyro::new(params, seed),
            physics_dt: rates.physics_dt() as f32,
            frame_dt: rates.frame_dt() as f32,
            faults: SensorFaults::new(seed),
        }
    }

    /// The analog stage, once per physics step: every potentiometer's signal, with its analog
    /// noise, goes through its leg's analog differentiators, and the gyro averages the body's
    /// rates of turn.
    pub fn sense_analog(&mut self, hexapod: &Hexapod) {
        self.gyro.sense(hexapod.body_pose().1, self.physics_dt);
        let tau = self.params.velocity_filter_s;
        for (i, leg) in Leg::ALL.iter().enumerate() {
            let (angles, _) = hexapod.joint_state(*leg);
            for (j, joint) in Joint::ALL.iter().enumerate() {
                let pot = self.channels[i][Channel::position_of(*joint).index()].calibration;
                let noise_rad =
                    self.params.potentiometer_analog_noise_counts * self.unit.sample(&mut self.rng) / pot.gain;
                self.differentiators[i][j].step(angles[j] + noise_rad, self.physics_dt, tau);
            }
        }
    }

    /// The analog differentiator outputs of a leg (rad/s), in joint order.
    pub fn differentiated(&self, leg: usize) -> [f32; JOINTS_PER_LEG] {
        self.differentiators[leg].map(|d| d.rate)
    }

    /// One A/D conversion: noise, then the converter, where a rare glitch replaces the sample.
    fn convert(&mut self, counts: f32) -> u8 {
        let full_scale = |rng: &mut ChaCha8Rng| rng.random_range(0..=FULL_SCALE_COUNTS as u8);
        if let Some(any) = glitch(&mut self.rng, self.params.glitch_probability, full_scale) {
            return any;
        }
        quantise(counts + self.params.noise_counts * self.unit.sample(&mut self.rng))
    }

    /// Reads one leg's ten channels as raw counts, once per sensor frame. `values` are the
    /// physical values in [`Channel`] order; the velocity channels read the analog
    /// differentiators instead of the true rates given there.
    pub fn read_leg(&mut self, leg: usize, values: &[f32; CHANNELS_PER_LEG]) -> [u8; CHANNELS_PER_LEG] {
        let mut physical = *values;
        for (j, joint) in Joint::ALL.iter().enumerate() {
            physical[Channel::velocity_of(*joint).index()] = self.differentiators[leg][j].rate;
        }
        std::array::from_fn(|c| {
            let unit = self.unit.sample(&mut self.rng);
            let (sigma, time_s) = (self.params.wander_counts, self.params.wander_time_s);
            self.wander[leg][c].step(self.frame_dt, sigma, time_s, unit);
            let counts = self.channels[leg][c].calibration.to_counts(physical[c])
                + self.wander[leg][c].counts
                + self.faults.analog_shift_counts(leg, c);
            let converted = self.convert(counts);
            self.faults.output(leg, c, converted, self.params.disconnected_counts)
        })
    }

    /// The inclinometer: roll over ±range and pitch over a full turn, as counts, through the same
    /// wander, noise and converter as every channel.
    pub fn read_inclinometer(&mut self, roll_deg: f32, pitch_deg: f32) -> (u8, u8) {
        let (roll, pitch) = self.inclinometer.to_counts(roll_deg, pitch_deg);
        let mut read = |k: usize, counts: f32| {
            let unit = self.unit.sample(&mut self.rng);
            let (sigma, time_s) = (self.params.wander_counts, self.params.wander_time_s);
            self.inclinometer_wander[k].step(self.frame_dt, sigma, time_s, unit);
            let counts = counts + self.inclinometer_wander[k].counts;
            self.convert(counts)
        };
        let roll = read(0, roll);
        (roll, read(1, pitch))
    }

    /// Reads the frame body-sim sends: every leg's ten channels in leg order, then the
    /// inclinometer (so the noise stream is the same wherever a frame is read), then the gyro.
    pub fn read_frame(&mut self, hexapod: &Hexapod, ankle_stiffness_n_m: f32) -> FrameCounts {
        let legs = std::array::from_fn(|i| self.read_leg(i, &hexapod.channel_values(Leg::ALL[i], ankle_stiffness_n_m)));
        let [roll, pitch, _] = hexapod.body_roll_pitch_yaw();
        let (roll_counts, pitch_counts) = self.read_inclinometer(roll.to_degrees(), pitch.to_degrees());
        let rate_counts = self.gyro.read(&self.params, self.frame_dt);
        self.faults.advance(self.frame_dt);
        FrameCounts {
            legs,
            roll_counts,
            pitch_counts,
            rate_counts,
        }
    }

    /// How far one channel's reading is off its nominal calibration's zero right now (counts):
    /// its own calibration offset, its wander and an injected offset or drift. What a perfect
    /// recalibration of its DC offset would find.
    pub fn true_offset_counts(&self, leg: usize, channel: Channel) -> f32 {
        let c = channel.index();
        let nominal = ChannelCalibration::nominal(&self.params, channel);
        self.channels[leg][c].calibration.offset - nominal.offset
            + self.wander[leg][c].counts
            + self.faults.analog_shift_counts(leg, c)
    }

    /// The current natural offset wander of one channel (counts).
    pub fn wander_counts(&self, leg: usize, channel: Channel) -> f32 {
        self.wander[leg][channel.index()].counts
    }

    /// A uniform random number in [0, 1) from the pipeline's seeded source.
    pub fn uniform(&mut self) -> f32 {
        self.rng.random()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VALUES: [f32; CHANNELS_PER_LEG] = [0.1, 0.2, 1.4, 0.0, 0.0, 0.0, 0.1, 9.0, -0.2, 0.003];

    fn pipeline(params: &SensorParams, seed: u64) -> SensorPipeline {
        SensorPipeline::new(params, &Rates::default(), seed)
    }

    #[test]
    fn the_same_seed_reads_the_same_counts() {
        let p = SensorParams::default();
        let mut a = pipeline(&p, 7);
        let mut b = pipeline(&p, 7);
        for _ in 0..10 {
            assert_eq!(a.read_leg(3, &VALUES), b.read_leg(3, &VALUES));
        }
    }

    #[test]
    fn counts_scatter_about_the_calibration_by_the_noise_and_wander_of_the_model() {
        let p = SensorParams::default();
        let mut s = pipeline(&p, 1);
        let ch = Channel::ShoulderForce;
        let nominal = ChannelCalibration::nominal(&p, ch).to_counts(VALUES[ch.index()]);
        let n = 2000;
        let reads: Vec<f32> = (0..n).map(|_| s.read_leg(0, &VALUES)[ch.index()] as f32).collect();
        let mean = reads.iter().sum::<f32>() / n as f32;
        let sd = (reads.iter().map(|r| (r - mean).powi(2)).sum::<f32>() / n as f32).sqrt();
        // Over 10 s the wander hardly moves: the spread is the noise (and quantisation).
        assert!((sd - p.noise_counts).abs() < 0.25, "noise s.d. {sd}");
        assert!((mean - nominal).abs() < 6.0, "mean {mean} vs nominal {nominal}");
    }

    /// Guards the faults' place in the pipeline: an offset shifts the converted counts, a
    /// disconnect reads the rail, a cleared channel reads as before.
    #[test]
    fn injected_faults_act_on_the_counts_and_a_clear_ends_them() {
        use crate::faults::SensorFault;
        use ipc_types::FaultMode;
        let p = SensorParams {
            glitch_probability: 0.0,
            ..SensorParams::default()
        };
        let mut s = pipeline(&p, 3);
        let mean_of = |s: &mut SensorPipeline, ch: Channel| {
            (0..400).map(|_| s.read_leg(2, &VALUES)[ch.index()] as f32).sum::<f32>() / 400.0
        };
        let force = Channel::ShoulderForce;
        let before = mean_of(&mut s, force);
        let offset = SensorFault::new(FaultMode::Offset, Some(-20.0)).unwrap();
        s.faults.inject(Leg::L3, force, offset);
        let shifted = mean_of(&mut s, force);
        assert!((shifted - (before - 20.0)).abs() < 1.0, "{before} → {shifted}");
        s.faults.inject(Leg::L3, Channel::Ankle, SensorFault::Disconnect);
        let read = s.read_leg(2, &VALUES);
        assert_eq!(read[Channel::Ankle.index()], p.disconnected_counts);
        s.faults.clear(Leg::L3, force);
        s.faults.clear(Leg::L3, Channel::Ankle);
        assert!((mean_of(&mut s, force) - before).abs() < 1.0);
        assert_ne!(s.read_leg(2, &VALUES)[Channel::Ankle.index()], p.disconnected_counts);
    }

    /// Guards the sensor noise stream: a fault changes its own channel's counts and nothing else,
    /// so a run with a fault is the run without it on every other reading.
    #[test]
    fn a_fault_leaves_every_other_reading_as_it_would_have_been() {
        use crate::faults::SensorFault;
        use ipc_types::FaultMode;
        let p = SensorParams::default();
        let mut clean = pipeline(&p, 11);
        let mut faulty = pipeline(&p, 11);
        faulty.faults.inject(
            Leg::L1,
            Channel::Ankle,
            SensorFault::new(FaultMode::Noise, Some(0.5)).unwrap(),
        );
        faulty.faults.inject(
            Leg::R2,
            Channel::HipPos,
            SensorFault::new(FaultMode::Stuck, None).unwrap(),
        );
        let mut differed = 0;
        for _ in 0..300 {
            for leg in 0..LEG_COUNT {
                let (a, b) = (clean.read_leg(leg, &VALUES), faulty.read_leg(leg, &VALUES));
                for c in 0..CHANNELS_PER_LEG {
                    let faulted = (leg, c) == (Leg::L1.index(), Channel::Ankle.index())
                        || (leg, c) == (Leg::R2.index(), Channel::HipPos.index());
                    if faulted {
                        differed += usize::from(a[c] != b[c]);
                    } else {
                        assert_eq!(a[c], b[c], "leg {leg} channel {c}");
                    }
                }
            }
        }
        assert!(differed > 100, "the faults acted: {differed}");
    }

    #[test]
    fn glitches_are_rare_random_counts() {
        let p = SensorParams {
            glitch_probability: 0.01,
            ..SensorParams::default()
        };
        let mut s = pipeline(&p, 3);
        let ch = Channel::Ankle.index();
        let typical = s.read_leg(1, &VALUES)[ch] as i32;
        let n = 20_000;
        let far = (0..n)
            .filter(|_| (s.read_leg(1, &VALUES)[ch] as i32 - typical).abs() > 10)
            .count();
        let rate = far as f32 / n as f32;
        // A random count lands more than 10 counts away about 92 % of the time.
        assert!((0.006..0.013).contains(&rate), "glitch rate {rate}");
    }

    #[test]
    fn the_offset_wander_is_slow_and_stays_within_its_spread() {
        let p = SensorParams::default();
        let mut s = pipeline(&p, 5);
        let ch = Channel::HipPos;
        let start = s.wander_counts(2, ch);
        let mut seen = Vec::new();
        // 10 minutes of frames.
        for k in 0..120_000 {
            s.read_leg(2, &VALUES);
            if k == 200 {
                // One second on: it has hardly moved.
                let moved = (s.wander_counts(2, ch) - start).abs();
                assert!(moved < 0.5, "moved {moved} counts in 1 s");
            }
            seen.push(s.wander_counts(2, ch));
        }
        let sd = (seen.iter().map(|w| w * w).sum::<f32>() / seen.len() as f32).sqrt();
        assert!(
            sd > 0.3 * p.wander_counts && sd < 2.5 * p.wander_counts,
            "wander s.d. {sd}"
        );
    }

    #[test]
    fn the_analog_differentiator_lags_the_rate_of_a_ramp_by_its_time_constant() {
        let tau = 0.01;
        let dt = 0.001;
        let mut d = AnalogDifferentiator::default();
        let rate = 2.0;
        let mut t = 0.0;
        let mut at_tau = None;
        while t < 0.1 {
            d.step(rate * t, dt, tau);
            t += dt;
            if at_tau.is_none() && t >= tau {
                at_tau = Some(d.rate);
            }
        }
        assert!((d.rate - rate).abs() < 1e-3, "settles on the rate: {}", d.rate);
        // A first-order lag: about 1 − 1/e of the step after one time constant.
        let early = at_tau.unwrap() / rate;
        assert!((0.55..0.72).contains(&early), "{early}");
    }

    /// The orientation of a body turned by `yaw` about the vertical and rolled by `roll` (rad).
    fn orientation(yaw: f32, roll: f32) -> [f32; 4] {
        (Quat::from_rotation_z(yaw) * Quat::from_rotation_x(roll)).to_array()
    }

    #[test]
    fn the_gyro_reads_the_mean_rate_of_each_frame_about_the_bodys_own_axes() {
        let p = SensorParams {
            gyro_noise_dps: 0.0,
            gyro_bias_spread_dps: 0.0,
            gyro_bias_wander_dps: 0.0,
            glitch_probability: 0.0,
            ..SensorParams::default()
        };
        let mut gyro = RateGyro::new(&p, 3);
        let (dt, frame_dt) = (0.001, 0.005);
        // Rolled by 90° (its y axis up): a turn about the vertical is a turn about the body's y.
        let roll = std::f32::consts::FRAC_PI_2;
        let rate = 10.0f32.to_radians();
        for k in 0..=5 {
            gyro.sense(orientation(rate * k as f32 * dt, roll), dt);
        }
        let counts = gyro.read(&p, frame_dt);
        assert_eq!(counts, [0, 1000, 0], "10 °/s at 100 counts per °/s");
        // Still: nothing.
        gyro.sense(orientation(rate * 5.0 * dt, roll), dt);
        assert_eq!(gyro.read(&p, frame_dt), [0, 0, 0]);
    }

    #[test]
    fn a_still_gyro_reads_its_offset_and_its_noise_stream_is_its_own() {
        // (Without glitches: two or three in these frames would move the mean by 0.02 °/s.)
        let p = SensorParams {
            glitch_probability: 0.0,
            ..SensorParams::default()
        };
        let mut gyro = RateGyro::new(&p, 11);
        let frames = 20_000;
        let mut sum = [0.0f64; 3];
        let mut offset = [0.0f64; 3];
        for _ in 0..frames {
            for _ in 0..5 {
                gyro.sense(orientation(0.3, 0.0), 0.001);
            }
            let counts = gyro.read(&p, 0.005);
            for k in 0..3 {
                sum[k] += counts[k] as f64 / p.gyro_counts_per_dps as f64;
                offset[k] += gyro.offset_dps()[k] as f64;
            }
        }
        for k in 0..3 {
            let (mean, offset) = (sum[k] / frames as f64, offset[k] / frames as f64);
            // The noise averages out to 0.04 °/s / √20000 = 0.0003 °/s (quantisation adds less).
            assert!((mean - offset).abs() < 0.002, "axis {k}: {mean} against {offset}");
            assert!(offset.abs() < 5.0 * (p.gyro_bias_spread_dps + p.gyro_bias_wander_dps) as f64);
        }
        // The channels' counts do not depend on whether the gyro is read.
        let mut a = pipeline(&p, 4);
        let mut b = pipeline(&p, 4);
        b.gyro.read(&p, 0.005);
        assert_eq!(a.read_leg(0, &VALUES), b.read_leg(0, &VALUES));
    }
}
