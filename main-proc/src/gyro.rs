//! The body's turn from its rate gyro, for leg odometry's heading.
//!
//! The supporting feet do not see most of the body's turning: their sensors' calibration errors
//! steer the feet along paths that are straight in the sensed angles but not in the true ones, so
//! the feet slip and the body turns with whichever gives (the README's "Holding the heading"). A
//! rate gyro sees the turn whatever the feet do. What it adds is what is left of its zero-rate
//! offset after its calibration at power-up, and noise, which integrates to little.
//!
//! The heading is not the integral of the rate about the body's z axis alone: a walking body
//! rocks in roll and pitch together, and a rocking that goes round (roll leading pitch) turns the
//! heading with no rate about z at all, by some degrees in 20 m here. So the gyro's three axes are
//! integrated into the body's attitude (a unit quaternion), and the heading is the attitude's
//! yaw. A single glitch on an axis is dropped by a median of three readings.

use crate::observer::median3;

/// A rotation as a unit quaternion `[w, x, y, z]`.
type Quaternion = [f64; 4];

fn multiply(a: Quaternion, b: Quaternion) -> Quaternion {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// The rotation by the rotation vector `v` (rad).
fn from_rotation_vector(v: [f64; 3]) -> Quaternion {
    let angle = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if angle < 1e-12 {
        return [1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]];
    }
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * v[0] / angle, s * v[1] / angle, s * v[2] / angle]
}

/// The attitude of roll `roll` and pitch `pitch` (rad) at zero yaw (z-y-x convention).
fn from_roll_pitch(roll: f64, pitch: f64) -> Quaternion {
    multiply(
        from_rotation_vector([0.0, pitch, 0.0]),
        from_rotation_vector([roll, 0.0, 0.0]),
    )
}

/// The yaw of an attitude (rad; z-y-x convention).
fn yaw(q: Quaternion) -> f64 {
    let [w, x, y, z] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The angle `a` brought into (−π, π].
fn wrap(a: f64) -> f64 {
    let a = a.rem_euclid(std::f64::consts::TAU);
    if a > std::f64::consts::PI {
        a - std::f64::consts::TAU
    } else {
        a
    }
}

/// The body's attitude and heading from the gyro, reading by reading.
#[derive(Debug, Clone)]
pub struct GyroHeading {
    counts_per_dps: f64,
    /// The last three readings per axis (°/s), newest last.
    recent: Option<[[f64; 3]; 3]>,
    /// The body's attitude, from its roll and pitch at the first reading.
    attitude: Option<Quaternion>,
    last_s: Option<f64>,
    /// The turn since it was last taken (rad).
    turn: Option<f64>,
}

impl GyroHeading {
    /// A gyro whose readings have `counts_per_dps` counts per °/s.
    pub fn new(counts_per_dps: f32) -> Self {
        GyroHeading {
            counts_per_dps: counts_per_dps as f64,
            recent: None,
            attitude: None,
            last_s: None,
            turn: None,
        }
    }

    /// Takes one reading (the mean rates about the body's x, y and z axes over the frame that
    /// ends now) at simulation time `now_s`; `roll_pitch` is the body's roll and pitch (rad) by
    /// the inclinometer, which the attitude starts from.
    pub fn update(&mut self, counts: [i16; 3], roll_pitch: (f32, f32), now_s: f64) {
        let reading = counts.map(|c| c as f64 / self.counts_per_dps);
        let recent = self.recent.get_or_insert([reading; 3]);
        *recent = [recent[1], recent[2], reading];
        let r = *recent;
        let rates: [f64; 3] = std::array::from_fn(|k| median3(r[0][k], r[1][k], r[2][k]).to_radians());
        let dt = self.last_s.map(|t| (now_s - t).max(0.0)).unwrap_or(0.0);
        self.last_s = Some(now_s);
        let attitude = self
            .attitude
            .get_or_insert_with(|| from_roll_pitch(roll_pitch.0 as f64, roll_pitch.1 as f64));
        let before = yaw(*attitude);
        let q = multiply(*attitude, from_rotation_vector(rates.map(|w| w * dt)));
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        *attitude = q.map(|c| c / norm);
        *self.turn.get_or_insert(0.0) += wrap(yaw(*attitude) - before);
    }

    /// The body's roll and pitch by the integrated rates (rad; they drift: what the gyro adds to
    /// the inclinometer is their change over a short time), once it has a reading.
    pub fn roll_pitch(&self) -> Option<(f64, f64)> {
        let [w, x, y, z] = self.attitude?;
        Some((
            (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y)),
            (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin(),
        ))
    }

    /// The body's turn since this was last called (rad, counter-clockwise), or `None` if no
    /// reading came since.
    pub fn take_turn(&mut self) -> Option<f64> {
        self.turn.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COUNTS_PER_DPS: f32 = 100.0;
    const DT: f64 = 0.005;

    fn counts(dps: [f64; 3]) -> [i16; 3] {
        dps.map(|d| (d * COUNTS_PER_DPS as f64).round() as i16)
    }

    #[test]
    fn a_steady_rate_about_z_turns_the_heading_by_rate_times_time() {
        let mut g = GyroHeading::new(COUNTS_PER_DPS);
        let mut turned = 0.0;
        // 2 °/s for 10 s turns 20°.
        for k in 0..=2000 {
            g.update(counts([0.0, 0.0, 2.0]), (0.0, 0.0), k as f64 * DT);
            turned += g.take_turn().unwrap();
        }
        assert!((turned.to_degrees() - 20.0).abs() < 1e-6, "{}", turned.to_degrees());
    }

    /// The rocking of a walk: roll and pitch a quarter cycle apart, 2° each at 1 Hz, and no
    /// turn. The rate about the body's z axis is then not nil (−pitch rate · sin roll): taken
    /// alone it would turn the heading by 0.2° a cycle.
    #[test]
    fn a_rocking_that_goes_round_does_not_turn_the_heading() {
        let (amplitude, omega) = (2.0f64.to_radians(), std::f64::consts::TAU);
        let roll = |t: f64| amplitude * (omega * t).sin();
        let pitch = |t: f64| amplitude * (omega * t).cos();
        let mut g = GyroHeading::new(COUNTS_PER_DPS);
        let (mut turned, mut z_alone) = (0.0, 0.0);
        for k in 0..=20_000 {
            let t = k as f64 * DT;
            // The frame's mean body rates (z-y-x, no yaw rate), at its middle.
            let mid = t - 0.5 * DT;
            let (roll_rate, pitch_rate) = (
                amplitude * omega * (omega * mid).cos(),
                -amplitude * omega * (omega * mid).sin(),
            );
            let rates = [roll_rate, pitch_rate * roll(mid).cos(), -pitch_rate * roll(mid).sin()];
            g.update(counts(rates.map(f64::to_degrees)), (roll(t) as f32, pitch(t) as f32), t);
            turned += g.take_turn().unwrap();
            z_alone += rates[2] * DT;
        }
        assert!(z_alone.to_degrees() > 20.0, "{}", z_alone.to_degrees());
        assert!(turned.to_degrees().abs() < 0.1, "{}", turned.to_degrees());
    }

    #[test]
    fn a_single_glitch_of_the_gyro_does_not_turn_the_heading() {
        let mut g = GyroHeading::new(COUNTS_PER_DPS);
        let mut turned = 0.0;
        for k in 0..200 {
            let reading = if k == 50 { [i16::MAX; 3] } else { [0; 3] };
            g.update(reading, (0.0, 0.0), k as f64 * DT);
            turned += g.take_turn().unwrap();
        }
        assert_eq!(turned, 0.0);
    }

    #[test]
    fn turns_add_up_until_they_are_taken() {
        let mut g = GyroHeading::new(COUNTS_PER_DPS);
        g.update([0; 3], (0.0, 0.0), 0.0);
        for k in 1..=4 {
            g.update(counts([0.0, 0.0, 10.0]), (0.0, 0.0), k as f64 * DT);
        }
        // Three frames at 10 °/s get past the median (the first is held back by it).
        let turn = g.take_turn().unwrap().to_degrees();
        assert!((turn - 0.15).abs() < 1e-9, "{turn}");
        assert_eq!(g.take_turn(), None);
    }
}
