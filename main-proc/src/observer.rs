//! What main-proc makes of its inputs before the walking behaviour sees them: each leg's sensed
//! foot, in the body frame and in a level frame at the body (the leg's kinematics turned by the
//! inclinometer's roll and pitch), and the body's turn from its gyro ([`GyroHeading`]).
//!
//! The inclinometer is an 8-bit reading like every other (pitch spans a full turn, 1.4° a count),
//! so a single frame of it carries a degree or more of noise, and now and then a glitch: the
//! level frame uses its filtered attitude ([`Inclinometer`]): a median of three frames, which
//! drops a single glitch, then a first-order low-pass.

use ipc_types::{LEG_COUNT, Leg};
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
                let a = ((now_s - t).max(0.0) / self.filter_s.max(1e-6)).min(1.0) as f32;
                [old[0] + a * (median[0] - old[0]), old[1] + a * (median[1] - old[1])]
            }
            None => median,
        };
        self.filtered = Some((filtered, now_s));
        (filtered[0].to_radians(), filtered[1].to_radians())
    }
}

/// The mean of a foot's sensed positions since it last found the ground, over at most a window
/// of frames: a planted foot hardly moves, so the mean keeps its place and drops most of the
/// potentiometers' noise; a foot in the air is taken as it is sensed.
#[derive(Debug, Clone)]
struct PlantedFoot {
    recent: [Vec3; MAX_FOOT_WINDOW],
    len: usize,
    next: usize,
}

/// Longest window of the planted foot's mean (frames).
const MAX_FOOT_WINDOW: usize = 32;

impl PlantedFoot {
    fn new() -> Self {
        PlantedFoot {
            recent: [[0.0; 3]; MAX_FOOT_WINDOW],
            len: 0,
            next: 0,
        }
    }

    fn update(&mut self, foot: Vec3, planted: bool, window: usize) -> Vec3 {
        if !planted {
            self.len = 0;
            self.next = 0;
            return foot;
        }
        let window = window.clamp(1, MAX_FOOT_WINDOW);
        self.recent[self.next] = foot;
        self.next = (self.next + 1) % window;
        self.len = (self.len + 1).min(window);
        let mut sum = [0.0f32; 3];
        for f in &self.recent[..self.len] {
            for k in 0..3 {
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
    /// The gyro's heading, `None` if leg odometry takes the turn from the feet alone
    /// (`gait.heading_from_gyro` false).
    gyro: Option<GyroHeading>,
    planted: [PlantedFoot; LEG_COUNT],
    foot_window: usize,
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
}

impl Observer {
    pub fn new(config: &StackConfig) -> Self {
        Observer {
            neutral_x: std::array::from_fn(|i| {
                LegKinematics::new(Leg::ALL[i], &config.body).neutral_foot(&config.gait)[0]
            }),
            inclinometer: Inclinometer::new(config),
            roll_pitch: (0.0, 0.0),
            gyro: config
                .gait
                .heading_from_gyro
                .then(|| GyroHeading::new(config.sensors.gyro_counts_per_dps)),
            planted: std::array::from_fn(|_| PlantedFoot::new()),
            foot_window: config.gait.foot_average_frames as usize,
        }
    }

    /// Takes the body frame's inclinometer and gyro readings at simulation time `now_s`.
    pub fn body_frame(&mut self, roll_counts: u8, pitch_counts: u8, rate_counts: [i16; 3], now_s: f64) {
        self.roll_pitch = self.inclinometer.update(roll_counts, pitch_counts, now_s);
        if let Some(gyro) = &mut self.gyro {
            gyro.update(rate_counts, self.roll_pitch, now_s);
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
            return LegObservation::default();
        };
        let foot = self.planted[i].update(r.foot, r.ground_contact, self.foot_window);
        let (roll, pitch) = self.roll_pitch;
        LegObservation {
            alive: true,
            ground_contact: r.ground_contact,
            step_in_hole: r.step_in_hole,
            foot_dx: foot[0] - self.neutral_x[i],
            foot_z_level: level_height(foot, roll, pitch),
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
}
