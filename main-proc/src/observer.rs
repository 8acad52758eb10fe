//! What main-proc makes of its inputs before the walking behaviour sees them: each leg's sensed
//! foot, in the body frame and in a level frame at the body (the leg's kinematics turned by the
//! inclinometer's roll and pitch), and the body's turn from its gyro ([`GyroHeading`]).
//!
//! The inclinometer is an 8-bit reading like every other (pitch spans a full turn, 1.4° a count),
//! so a single frame of it carries a degree or more of noise, and now and then a glitch: the
//! level frame uses its filtered attitude ([`Inclinometer`]): a median of three frames, which
//! drops a single glitch, then a first-order low-pass.

use ipc_types::{Channel, Joint, LEG_COUNT, Leg};
use robot_model::StackConfig;
use robot_model::calibration::InclinometerCalibration;
use robot_model::kinematics::{LegKinematics, Vec3, level_height};

use crate::gyro::GyroHeading;
use crate::walking::LegObservation;

/// The median of three readings (a single glitch among them is dropped).
pub(crate) fn median3<T: PartialOrd + Copy>(a: T, b: T, c: T) -> T {
    let (low, high) = if a <= b { (a, b) } else { (b, a) };
    if c <= low {
        low
    } else if c >= high {
        high
    } else {
        c
    }
}

/// The weight a first-order low-pass of time constant `filter_s` gives a sample that comes
/// `elapsed_s` after the one before.
fn low_pass_weight(elapsed_s: f64, filter_s: f64) -> f64 {
    (elapsed_s.max(0.0) / filter_s.max(1e-6)).min(1.0)
}

/// The body's roll and pitch from the inclinometer's counts, filtered.
#[derive(Debug, Clone)]
pub struct Inclinometer {
    calibration: InclinometerCalibration,
    /// Time constant of the low-pass (s).
    filter_s: f64,
    /// The last three raw readings (degrees), newest last.
    recent: Option<[[f32; 2]; 3]>,
    /// The filtered roll and pitch (degrees), and when they were last updated (s).
    filtered: Option<([f32; 2], f64)>,
}

impl Inclinometer {
    pub fn new(config: &StackConfig) -> Self {
        Inclinometer {
            calibration: InclinometerCalibration::new(&config.sensors),
            filter_s: config.gait.inclinometer_filter_s as f64,
            recent: None,
            filtered: None,
        }
    }

    /// Takes one reading at simulation time `now_s`; returns the filtered roll and pitch (rad).
    pub fn update(&mut self, roll_counts: u8, pitch_counts: u8, now_s: f64) -> (f32, f32) {
        let (roll, pitch) = self.calibration.to_degrees(roll_counts, pitch_counts);
        let reading = [roll, pitch];
        let recent = self.recent.get_or_insert([reading; 3]);
        *recent = [recent[1], recent[2], reading];
        let r = *recent;
        let median = [median3(r[0][0], r[1][0], r[2][0]), median3(r[0][1], r[1][1], r[2][1])];
        let filtered = match self.filtered {
            Some((old, t)) => {
                let a = low_pass_weight(now_s - t, self.filter_s) as f32;
                [old[0] + a * (median[0] - old[0]), old[1] + a * (median[1] - old[1])]
            }
            None => median,
        };
        self.filtered = Some((filtered, now_s));
        (filtered[0].to_radians(), filtered[1].to_radians())
    }
}

/// The body's roll and pitch for a check that must see a tilt at once: the filtered
/// inclinometer's (right on average, but its filter's time late) with the gyro's change of
/// attitude over that time added. A complementary filter: the gyro's integrated roll and pitch,
/// high-passed by the inclinometer's own low-pass, carries what the low-pass has not yet let
/// through, and the gyro's slow drift does not pass.
#[derive(Debug, Clone)]
pub struct QuickTilt {
    /// Time constant of the inclinometer's low-pass (s).
    filter_s: f64,
    /// The gyro's roll and pitch low-passed as the inclinometer is (rad), and when (s).
    gyro_low_passed: Option<((f64, f64), f64)>,
}

impl QuickTilt {
    pub fn new(filter_s: f64) -> Self {
        QuickTilt {
            filter_s,
            gyro_low_passed: None,
        }
    }

    /// Takes the filtered inclinometer's roll and pitch and the gyro's integrated ones (rad) at
    /// simulation time `now_s`; returns the quick roll and pitch (rad).
    pub fn update(&mut self, inclined: (f32, f32), gyro: (f64, f64), now_s: f64) -> (f32, f32) {
        let low = match self.gyro_low_passed {
            Some((old, t)) => {
                let a = low_pass_weight(now_s - t, self.filter_s);
                (old.0 + a * (gyro.0 - old.0), old.1 + a * (gyro.1 - old.1))
            }
            None => gyro,
        };
        self.gyro_low_passed = Some((low, now_s));
        (
            inclined.0 + (gyro.0 - low.0) as f32,
            inclined.1 + (gyro.1 - low.1) as f32,
        )
    }
}

/// The mean of a value's samples since it was last reset, over at most a window of frames. A
/// planted foot's place (`RecentMean<3>`, since the foot found the ground): a planted foot hardly
/// moves, so the mean keeps its place and drops most of the potentiometers' noise, and a foot in
/// the air is taken as it is sensed. A foot's load (`RecentMean<1>`).
#[derive(Debug, Clone)]
struct RecentMean<const D: usize> {
    recent: [[f32; D]; MAX_FOOT_WINDOW],
    len: usize,
    next: usize,
}

/// Longest window of a mean (frames).
const MAX_FOOT_WINDOW: usize = 32;

impl<const D: usize> RecentMean<D> {
    fn new() -> Self {
        RecentMean {
            recent: [[0.0; D]; MAX_FOOT_WINDOW],
            len: 0,
            next: 0,
        }
    }

    /// Takes `value` into the mean over the last `window` frames and returns the mean; with
    /// `keep` false, forgets every sample and returns `value` as it is.
    fn update(&mut self, value: [f32; D], keep: bool, window: usize) -> [f32; D] {
        if !keep {
            self.len = 0;
            self.next = 0;
            return value;
        }
        let window = window.clamp(1, MAX_FOOT_WINDOW);
        self.recent[self.next] = value;
        self.next = (self.next + 1) % window;
        self.len = (self.len + 1).min(window);
        let mut sum = [0.0f32; D];
        for f in &self.recent[..self.len] {
            for k in 0..D {
                sum[k] += f[k];
            }
        }
        sum.map(|s| s / self.len as f32)
    }
}

/// Turns each leg's sensed foot into the walking behaviour's observation of it.
#[derive(Debug, Clone)]
pub struct Observer {
    neutral_x: [f32; LEG_COUNT],
    inclinometer: Inclinometer,
    roll_pitch: (f32, f32),
    /// The quick level frame of the slip check (`None` without the gyro: the filtered one).
    quick_tilt: Option<QuickTilt>,
    quick_roll_pitch: (f32, f32),
    /// The gyro's heading, `None` if leg odometry takes the turn from the feet alone
    /// (`gait.heading_from_gyro` false).
    gyro: Option<GyroHeading>,
    planted: [RecentMean<3>; LEG_COUNT],
    foot_window: usize,
    /// Per leg: its planted foot's mean over the slip check's shorter window.
    slip_feet: [RecentMean<3>; LEG_COUNT],
    slip_foot_window: usize,
    /// Per leg: the mean of its foot's load over that window (N).
    loads: [RecentMean<1>; LEG_COUNT],
}

/// One leg's report, as its leg status carries it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegReport {
    pub ground_contact: bool,
    pub step_in_hole: bool,
    /// Sensed foot centre in the body frame (m).
    pub foot: Vec3,
    /// How many ground-contact sensors the contact decision used.
    pub contact_sensors: u8,
    /// The shoulder servo's duty cycle (−1 to 1).
    pub shoulder_duty: f32,
    /// The foot's vertical load by the leg's strain gauge (N); `None` if that gauge is declared
    /// broken.
    pub load_n: Option<f32>,
}

/// The foot's vertical load as a leg status reports it (N): `None` if the strain gauge it comes
/// from (the shoulder's force channel) is declared broken (`broken_channels`, one bit per
/// channel).
pub fn believed_load(broken_channels: u16, load_n: f32) -> Option<f32> {
    let gauge = Channel::force_of(Joint::Shoulder).index();
    (broken_channels >> gauge & 1 == 0).then_some(load_n)
}

impl Observer {
    pub fn new(config: &StackConfig) -> Self {
        Observer {
            neutral_x: std::array::from_fn(|i| {
                LegKinematics::new(Leg::ALL[i], &config.body).neutral_foot(&config.gait)[0]
            }),
            inclinometer: Inclinometer::new(config),
            roll_pitch: (0.0, 0.0),
            quick_tilt: config
                .gait
                .heading_from_gyro
                .then(|| QuickTilt::new(config.gait.inclinometer_filter_s as f64)),
            quick_roll_pitch: (0.0, 0.0),
            gyro: config
                .gait
                .heading_from_gyro
                .then(|| GyroHeading::new(config.sensors.gyro_counts_per_dps)),
            planted: std::array::from_fn(|_| RecentMean::new()),
            foot_window: config.gait.foot_average_frames as usize,
            slip_feet: std::array::from_fn(|_| RecentMean::new()),
            slip_foot_window: config.gait.slip_foot_frames as usize,
            loads: std::array::from_fn(|_| RecentMean::new()),
        }
    }

    /// Takes the body frame's inclinometer and gyro readings at simulation time `now_s`.
    pub fn body_frame(&mut self, roll_counts: u8, pitch_counts: u8, rate_counts: [i16; 3], now_s: f64) {
        self.roll_pitch = self.inclinometer.update(roll_counts, pitch_counts, now_s);
        self.quick_roll_pitch = self.roll_pitch;
        if let Some(gyro) = &mut self.gyro {
            gyro.update(rate_counts, self.roll_pitch, now_s);
            if let (Some(quick), Some(gyro_tilt)) = (&mut self.quick_tilt, gyro.roll_pitch()) {
                self.quick_roll_pitch = quick.update(self.roll_pitch, gyro_tilt, now_s);
            }
        }
    }

    /// The body's turn by the gyro since this was last called (rad), for leg odometry; `None`
    /// without the gyro.
    pub fn take_turn(&mut self) -> Option<f64> {
        self.gyro.as_mut().and_then(GyroHeading::take_turn)
    }

    /// The observation of leg `i` this frame: `None` if its leg-proc is silent. A planted foot
    /// (with ground contact) is the mean of its positions since it found the ground.
    pub fn observe(&mut self, i: usize, report: Option<LegReport>) -> LegObservation {
        let Some(r) = report else {
            self.planted[i].update([0.0; 3], false, self.foot_window);
            self.slip_feet[i].update([0.0; 3], false, self.slip_foot_window);
            self.loads[i].update([0.0], false, self.slip_foot_window);
            return LegObservation::default();
        };
        let foot = self.planted[i].update(r.foot, r.ground_contact, self.foot_window);
        let (roll, pitch) = self.roll_pitch;
        let slip_foot = self.slip_feet[i].update(r.foot, r.ground_contact, self.slip_foot_window);
        let (quick_roll, quick_pitch) = self.quick_roll_pitch;
        let [load] = self.loads[i].update([r.load_n.unwrap_or(0.0)], r.load_n.is_some(), self.slip_foot_window);
        let foot_load_n = r.load_n.map(|_| load);
        LegObservation {
            alive: true,
            ground_contact: r.ground_contact,
            step_in_hole: r.step_in_hole,
            foot_dx: foot[0] - self.neutral_x[i],
            foot_z_level: level_height(foot, roll, pitch),
            foot_z_quick: level_height(slip_foot, quick_roll, quick_pitch),
            foot_load_n,
            foot,
            foot_z_above_mean: r.foot[2] - foot[2],
            contact_sensors: r.contact_sensors,
            shoulder_duty: r.shoulder_duty,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_model::calibration::quantise;

    #[test]
    fn a_planted_foot_is_the_mean_since_it_landed_and_a_lifted_one_is_taken_as_it_is() {
        let mut o = Observer::new(&StackConfig::default());
        let report = |z: f32, contact: bool| {
            Some(LegReport {
                ground_contact: contact,
                step_in_hole: false,
                foot: [0.2, 0.18, z],
                contact_sensors: 3,
                shoulder_duty: 0.0,
                load_n: None,
            })
        };
        assert_eq!(o.observe(0, report(-0.05, false)).foot[2], -0.05);
        assert_eq!(o.observe(0, report(-0.090, true)).foot[2], -0.090);
        let mean = o.observe(0, report(-0.094, true)).foot[2];
        assert!((mean + 0.092).abs() < 1e-6, "{mean}");
        assert_eq!(o.observe(0, report(-0.06, false)).foot[2], -0.06);
    }

    #[test]
    fn a_single_glitch_of_the_inclinometer_does_not_move_the_level_frame() {
        let config = StackConfig::default();
        let cal = InclinometerCalibration::new(&config.sensors);
        let mut inc = Inclinometer::new(&config);
        let (r, p) = cal.to_counts(2.0, -3.0);
        let (r, p) = (quantise(r), quantise(p));
        let mut t = 0.0;
        for _ in 0..100 {
            inc.update(r, p, t);
            t += 0.005;
        }
        let (roll, pitch) = inc.update(255, 0, t);
        assert!((roll.to_degrees() - 2.0).abs() < 0.4 && (pitch.to_degrees() + 3.0).abs() < 1.5);
    }

    #[test]
    fn the_quick_tilt_follows_a_fast_tilt_at_once_and_keeps_the_inclinometers_level_against_gyro_drift() {
        const TAU: f64 = 0.1;
        const DT: f64 = 0.005;
        let mut quick = QuickTilt::new(TAU);
        // The body pitches by 3 degrees in 50 ms (a foot sliding off a rim), then stands. The
        // gyro's integrated pitch starts 0.5 degrees off and drifts by 0.2 degrees a second.
        let true_pitch = |t: f64| 3f64.to_radians() * ((t - 1.0) / 0.05).clamp(0.0, 1.0);
        let gyro_pitch = |t: f64| true_pitch(t) + 0.5f64.to_radians() + 0.2f64.to_radians() * t;
        let mut inclined = 0.0f64;
        let mut t = 0.0;
        let mut at_end_of_tilt = None;
        while t < 3.0 {
            inclined += DT / TAU * (true_pitch(t) - inclined);
            let (_, pitch) = quick.update((0.0, inclined as f32), (0.0, gyro_pitch(t)), t);
            if (t - 1.05).abs() < DT / 2.0 {
                at_end_of_tilt = Some((pitch as f64, inclined));
            }
            t += DT;
        }
        let (quick_pitch, inclined_pitch) = at_end_of_tilt.unwrap();
        let target = 3f64.to_radians();
        assert!(
            (target - inclined_pitch).to_degrees() > 1.0,
            "the inclinometer lags: {inclined_pitch}"
        );
        assert!(
            (target - quick_pitch).abs().to_degrees() < 0.2,
            "{}",
            quick_pitch.to_degrees()
        );
        let (_, settled) = quick.update((0.0, inclined as f32), (0.0, gyro_pitch(t)), t);
        assert!(
            (settled as f64 - target).abs().to_degrees() < 0.1,
            "the gyro's offset and drift do not pass: {}",
            settled.to_degrees()
        );
    }

    #[test]
    fn a_foots_load_is_its_mean_over_the_slip_window_and_unknown_once_its_gauge_is_declared_broken() {
        let config = StackConfig::default();
        let window = config.gait.slip_foot_frames as usize;
        let mut o = Observer::new(&config);
        let report = |load_n: Option<f32>| {
            Some(LegReport {
                ground_contact: true,
                foot: [0.2, 0.18, -0.09],
                contact_sensors: 3,
                load_n,
                ..Default::default()
            })
        };
        for _ in 0..window {
            o.observe(0, report(Some(12.0)));
        }
        let mut load = None;
        for _ in 0..window - 1 {
            load = o.observe(0, report(Some(0.0))).foot_load_n;
        }
        let expected = 12.0 / window as f32;
        assert!((load.unwrap() - expected).abs() < 1e-5, "{load:?}");
        assert_eq!(o.observe(0, report(None)).foot_load_n, None);
        let gauge = Channel::force_of(Joint::Shoulder).index();
        assert_eq!(believed_load(1 << gauge, 12.0), None);
        assert_eq!(believed_load(1 << Channel::Ankle.index(), 12.0), Some(12.0));
    }
}
