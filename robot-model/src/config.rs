//! The one typed configuration of the stack: every rate, dimension, gain and threshold lives
//! here with its default, and a TOML file may override any of them (unknown keys are errors).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// Why a config file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("malformed config file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("invalid config: {0}")]
    Invalid(String),
}

/// Everything that is a number in the stack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct StackConfig {
    pub rates: Rates,
    pub timing: Timing,
    pub body: BodyGeometry,
    pub motor: MotorParams,
    pub sensors: SensorParams,
    pub sensing: SensingParams,
    pub servo: ServoGains,
    pub gait: GaitParams,
    pub contact: ContactParams,
    pub network: NetworkParams,
    pub lesion: LesionParams,
    pub restart: RestartParams,
}

impl StackConfig {
    /// Loads a TOML file over the defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let config: StackConfig = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// Loads `path` if given, else the defaults.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// Checks the relations the stack relies on: every number finite, the ones it divides by or
    /// takes as a probability, a time constant, a length or a mass in range, every channel range
    /// with two different ends, and each leg's neutral foot place within its reach. An error
    /// names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_finite(self)?;
        self.check_ranges()?;
        self.network.check()?;
        self.lesion.check()?;
        self.restart.check()?;
        let r = &self.rates;
        if r.physics_hz == 0 || r.sensor_hz == 0 || !r.physics_hz.is_multiple_of(r.sensor_hz) {
            return Err(ConfigError::Invalid(format!(
                "rates.physics_hz ({}) must be a positive multiple of rates.sensor_hz ({})",
                r.physics_hz, r.sensor_hz
            )));
        }
        let margin = self.timing.paced_physics_margin_ms;
        if !(margin.is_finite() && margin >= 0.0 && margin < 1e3 * r.frame_dt()) {
            return Err(ConfigError::Invalid(format!(
                "timing.paced_physics_margin_ms must be at least 0 and shorter than a frame ({} ms); it is {margin}",
                1e3 * r.frame_dt()
            )));
        }
        let frame_us = (1e6 * r.frame_dt()) as u64;
        let t = &self.timing;
        if t.wake_ahead_us.saturating_add(t.wake_window_us) >= frame_us {
            return Err(ConfigError::Invalid(format!(
                "timing.wake_ahead_us ({}) and timing.wake_window_us ({}) together must be shorter than a frame \
                 ({frame_us} µs)",
                t.wake_ahead_us, t.wake_window_us
            )));
        }
        let g = &self.gait;
        let split = g.lift_fraction + g.swing_fraction + g.step_down_fraction;
        if (split - 1.0).abs() > 1e-4 {
            return Err(ConfigError::Invalid(format!(
                "gait lift/swing/step-down fractions must add up to 1 (they add up to {split})"
            )));
        }
        if !(g.cycle_s > 0.0 && g.tripod_duty_factor > 0.0 && g.tripod_duty_factor < 1.0) {
            return Err(ConfigError::Invalid(
                "gait.cycle_s must be > 0 and 0 < tripod_duty_factor < 1".into(),
            ));
        }
        for leg in ipc_types::Leg::ALL {
            let kin = crate::kinematics::LegKinematics::new(*leg, &self.body);
            let neutral = kin.neutral_foot(&self.gait);
            if kin.inverse(neutral).is_err() {
                return Err(ConfigError::Invalid(format!(
                    "leg {leg}'s neutral foot place ({:.3}, {:.3}, {:.3}) m, from gait.neutral_dx_m, gait.foot_reach_m \
                     and gait.stance_z_m, is out of the reach of body.coxa_m, body.thigh_m and body.shin_m",
                    neutral[0], neutral[1], neutral[2]
                )));
            }
        }
        Ok(())
    }

    /// The ranges of the numbers the stack divides by, or takes as probabilities, time constants,
    /// lengths and masses.
    fn check_ranges(&self) -> Result<(), ConfigError> {
        let (b, m, s, r, g) = (&self.body, &self.motor, &self.sensors, &self.rates, &self.gait);
        let c = &self.contact;
        let positive = [
            ("gait.slip_window_s", g.slip_window_s),
            ("rates.injury_period_s", r.injury_period_s as f32),
            ("rates.leg_pain_decay_period_s", r.leg_pain_decay_period_s as f32),
            ("timing.main_silent_after_s", self.timing.main_silent_after_s as f32),
            ("body.body_mass_kg", b.body_mass_kg),
            ("body.coxa_m", b.coxa_m),
            ("body.thigh_m", b.thigh_m),
            ("body.shin_m", b.shin_m),
            ("body.coxa_mass_kg", b.coxa_mass_kg),
            ("body.thigh_mass_kg", b.thigh_mass_kg),
            ("body.shin_mass_kg", b.shin_mass_kg),
            ("body.foot_radius_m", b.foot_radius_m),
            ("body.joint_limit_guard_rad", b.joint_limit_guard_rad),
            ("servo.probe_stiffness_z_n_m", self.servo.probe_stiffness_z_n_m),
            ("motor.no_load_speed_rad_s", m.no_load_speed_rad_s),
            ("sensors.velocity_filter_s", s.velocity_filter_s),
            ("contact.position_held_rad", c.position_held_rad),
            ("contact.position_held_max_rad_s", c.position_held_max_rad_s),
            ("sensors.ankle_stiffness_n_m", s.ankle_stiffness_n_m),
            ("sensors.roll_range_deg", s.roll_range_deg),
            ("sensors.pitch_range_deg", s.pitch_range_deg),
            ("sensors.gyro_counts_per_dps", s.gyro_counts_per_dps),
        ];
        let each = |key: &'static str, values: &[f32]| values.iter().map(move |v| (key, *v)).collect::<Vec<_>>();
        let positive = positive
            .into_iter()
            .chain(each("body.size", &b.size))
            .chain(each("motor.stall_torque_nm", &m.stall_torque_nm));
        for (key, v) in positive {
            if v <= 0.0 {
                return Err(ConfigError::Invalid(format!(
                    "{key} must be greater than 0 (it is {v})"
                )));
            }
        }
        let not_negative = [
            ("gait.known_hole_keep_out_m", g.known_hole_keep_out_m),
            ("gait.limp_foot_track_m", g.limp_foot_track_m),
            ("gait.limp_hole_ahead_m", g.limp_hole_ahead_m),
            ("gait.limp_hole_keep_out_m", g.limp_hole_keep_out_m),
            ("gait.max_side_stride_m", g.max_side_stride_m),
            // 0: no integral action.
            ("gait.heading_integral_s", g.heading_integral_s),
            ("gait.end_of_reach_margin_m", g.end_of_reach_margin_m),
            ("gait.end_of_reach_stance_m", g.end_of_reach_stance_m),
            // 0: the vertical place is never filtered.
            ("servo.stance_still_m_s", self.servo.stance_still_m_s),
            ("servo.stance_still_after_s", self.servo.stance_still_after_s),
            // 0: the perch depth alone.
            ("gait.perch_scatter_factor", g.perch_scatter_factor),
            ("gait.perch_new_gait_allowance_m", g.perch_new_gait_allowance_m),
            ("body.foot_friction", b.foot_friction),
            ("motor.gearbox_drag_nm_s", m.gearbox_drag_nm_s),
            ("sensors.noise_counts", s.noise_counts),
            // 0: no wander.
            ("sensors.wander_time_s", s.wander_time_s),
            ("sensors.wander_counts", s.wander_counts),
            (
                "sensors.potentiometer_analog_noise_counts",
                s.potentiometer_analog_noise_counts,
            ),
            ("sensors.offset_spread_counts", s.offset_spread_counts),
            ("sensors.gain_spread", s.gain_spread),
            ("sensors.gyro_noise_dps", s.gyro_noise_dps),
            ("sensors.gyro_bias_spread_dps", s.gyro_bias_spread_dps),
            ("sensors.gyro_bias_wander_dps", s.gyro_bias_wander_dps),
            // 0: no wander.
            ("sensors.gyro_bias_wander_time_s", s.gyro_bias_wander_time_s),
        ];
        for (key, v) in not_negative {
            if v < 0.0 {
                return Err(ConfigError::Invalid(format!("{key} must be at least 0 (it is {v})")));
            }
        }
        if !(0.0..=1.0).contains(&s.glitch_probability) {
            return Err(ConfigError::Invalid(format!(
                "sensors.glitch_probability must be between 0 and 1 (it is {})",
                s.glitch_probability
            )));
        }
        if self.gait.replace_offsets_m.is_empty() {
            return Err(ConfigError::Invalid(
                "gait.replace_offsets_m needs at least one offset (a foot that meets a hole is re-placed by one)"
                    .into(),
            ));
        }
        if self.timing.idle_wake_ms == 0 {
            return Err(ConfigError::Invalid(
                "timing.idle_wake_ms must be at least 1 (0 would make every blocked process spin)".into(),
            ));
        }
        if b.solver_iterations == 0 {
            return Err(ConfigError::Invalid("body.solver_iterations must be at least 1".into()));
        }
        if b.solver_pgs_iterations == 0 {
            return Err(ConfigError::Invalid(
                "body.solver_pgs_iterations must be at least 1".into(),
            ));
        }
        for (c, [lo, hi]) in ipc_types::Channel::ALL.iter().zip(s.range) {
            if lo >= hi {
                return Err(ConfigError::Invalid(format!(
                    "sensors.range for {c} must go from a lower to a higher value (it is [{lo}, {hi}])"
                )));
            }
        }
        for (j, [lo, hi]) in ipc_types::Joint::ALL.iter().zip(m.limits_rad) {
            if lo >= hi {
                return Err(ConfigError::Invalid(format!(
                    "motor.limits_rad for the {j} must go from a lower to a higher angle (it is [{lo}, {hi}])"
                )));
            }
        }
        Ok(())
    }
}

/// Every number of the configuration is finite; the error names the first key that is not.
fn check_finite(config: &StackConfig) -> Result<(), ConfigError> {
    fn walk(value: &toml::Value, key: &str) -> Result<(), String> {
        match value {
            toml::Value::Float(f) if !f.is_finite() => Err(format!("{key} is not a finite number ({f})")),
            toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
                walk(
                    v,
                    &if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    },
                )
            }),
            toml::Value::Array(a) => a.iter().try_for_each(|v| walk(v, key)),
            _ => Ok(()),
        }
    }
    let value = toml::Value::try_from(config).map_err(|e| ConfigError::Invalid(e.to_string()))?;
    walk(&value, "").map_err(ConfigError::Invalid)
}

/// Rates of DESIGN §3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Rates {
    /// Physics steps per simulated second.
    pub physics_hz: u32,
    /// Sensor frames per simulated second (one servo command and one leg status answer each).
    pub sensor_hz: u32,
    /// Period of the potentiometer injury message (paper §7.5.3).
    pub injury_period_s: f64,
    /// Period of the leg-pain decay in main-proc (paper §7.5.3).
    pub leg_pain_decay_period_s: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Rates {
            physics_hz: 1000,
            sensor_hz: 200,
            injury_period_s: 0.1,
            leg_pain_decay_period_s: 3.0,
        }
    }
}

impl Rates {
    /// Physics steps per sensor frame.
    pub fn steps_per_frame(&self) -> u32 {
        self.physics_hz / self.sensor_hz
    }
    pub fn physics_dt(&self) -> f64 {
        1.0 / self.physics_hz as f64
    }
    pub fn frame_dt(&self) -> f64 {
        1.0 / self.sensor_hz as f64
    }
}

/// Wall-clock limits: how long a process waits for a peer before calling it silent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Timing {
    /// Lockstep: how long body-sim waits for a leg-proc's servo command (or main-proc's gait
    /// command) before treating it as silent (ms of wall time).
    pub lockstep_answer_timeout_ms: u64,
    /// Lockstep: how long main-proc waits for a leg status before going on without it (ms).
    pub lockstep_status_timeout_ms: u64,
    /// Paced: how long main-proc waits for the statuses of a frame before going on (ms).
    pub paced_status_timeout_ms: u64,
    /// Paced: simulated time without a servo command after which a leg loses drive (s).
    pub paced_silent_after_s: f64,
    /// Simulated time without a gait command after which a leg-proc takes main-proc as silent
    /// and holds its leg: a foot in the air comes down where it is, and the robot stands (s).
    /// A quarter of a step cycle: long past a late gait command (one or two frames), short
    /// enough that a swinging foot is not left in the air.
    pub main_silent_after_s: f64,
    /// How often a blocked process wakes to check for a stop signal (ms).
    pub idle_wake_ms: u64,
    /// Paced: body-sim computes a frame's physics steps together, as soon as every process has
    /// answered the last frame, or this long before the next frame is due, whichever is first
    /// (ms of wall time). Its five steps take about 0.3 ms here; the margin leaves room for a
    /// machine that is busy. An answer that comes later drives the next frame's steps.
    pub paced_physics_margin_ms: f64,
    /// Paced: a leg-proc (or main-proc) waiting for its next frame blocks until this long before
    /// the frame is due (the last frame's stamp plus a frame period), then looks for it without
    /// blocking until `wake_window_us` after, so that its CPU is awake when the frame comes (µs;
    /// 0: it blocks on its event until the frame wakes it). Off by default: on the 2-core machine
    /// of BENCHMARKS.md it lowered the servo loop in some runs and not in others, and cost CPU.
    pub wake_ahead_us: u64,
    pub wake_window_us: u64,
    /// Lockstep: every process waiting for its next input first looks for it without blocking,
    /// yielding the CPU between looks, for up to this long, and only then blocks (µs; 0: it
    /// blocks at once). A lockstep frame's inputs come within a few hundred microseconds, so the
    /// CPUs stay awake for them instead of halting between the hops (waking a halted CPU of a
    /// virtual machine costs tens of microseconds a hop); a stack that holds still blocks after
    /// this long. It takes every CPU while the run lasts.
    pub lockstep_look_first_us: u64,
}

impl Timing {
    /// How long a process looks for its next input before it blocks: `lockstep_look_first_us`
    /// in lockstep, never when paced.
    pub fn look_first(&self, lockstep: bool) -> std::time::Duration {
        std::time::Duration::from_micros(if lockstep { self.lockstep_look_first_us } else { 0 })
    }

    /// How a leg-proc or main-proc waits for its next frame: woken `wake_ahead_us` ahead of it
    /// when paced, never in lockstep (frames come when the others are done, not on a clock).
    pub fn frame_wake(&self, rates: &Rates, lockstep: bool) -> ipc_types::bus::FrameWake {
        if lockstep {
            return ipc_types::bus::FrameWake::off();
        }
        ipc_types::bus::FrameWake::new(
            std::time::Duration::from_micros(self.wake_ahead_us),
            std::time::Duration::from_micros(self.wake_window_us),
            std::time::Duration::from_secs_f64(rates.frame_dt()),
        )
    }
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            lockstep_answer_timeout_ms: 2000,
            lockstep_status_timeout_ms: 1000,
            paced_status_timeout_ms: 3,
            paced_silent_after_s: 0.05,
            main_silent_after_s: 0.25,
            idle_wake_ms: 100,
            paced_physics_margin_ms: 1.0,
            wake_ahead_us: 0,
            wake_window_us: 300,
            lockstep_look_first_us: 1000,
        }
    }
}

/// Hannibal's body and legs (paper §2: 35 cm long, 15 cm high, 2.8 kg).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyGeometry {
    /// Body box (m): length, width, height.
    pub size: [f32; 3],
    pub body_mass_kg: f32,
    /// Fore-aft position of the front, middle and rear hips (m).
    pub hip_x: [f32; 3],
    /// Lateral distance of each hip from the body's centre line (m).
    pub hip_y: f32,
    /// Coxa (hip to shoulder), thigh (shoulder to knee), shin (knee to foot centre) lengths (m).
    pub coxa_m: f32,
    pub thigh_m: f32,
    pub shin_m: f32,
    pub coxa_mass_kg: f32,
    pub thigh_mass_kg: f32,
    pub shin_mass_kg: f32,
    pub foot_radius_m: f32,
    /// Coulomb friction coefficient of the feet.
    pub foot_friction: f32,
    /// Initial height of the body centre above the ground (m).
    pub start_height_m: f32,
    /// Physics solver iterations (substeps) per step.
    pub solver_iterations: usize,
    /// Projected Gauss-Seidel passes over the constraints in each solver iteration. The solver
    /// takes the constraints in a fixed order (leg L1's first), and with 2 × 1 passes that order
    /// turns the walk: about 3.5° to the right in 4 m on flat ground with the noise alone, on
    /// every seed; 2 × 2 passes (13 % more time) or 4 × 1 (twice the time) leave no turn of
    /// their own. The walk's thresholds are tuned on the default.
    pub solver_pgs_iterations: usize,
    /// A joint's limit is in the physics solver only while the joint is within this of either
    /// end of its range (rad). A limit costs the solver its constraint at every step, about a
    /// seventh of a physics step for the 18 joints, even when no joint is near its limit; a limit
    /// that is far away pushes nothing, so the physics is the same to the bit as long as no joint
    /// moves farther than this in one step (a joint at its motor's no-load speed moves some
    /// 6 mrad a millisecond).
    pub joint_limit_guard_rad: f32,
}

impl Default for BodyGeometry {
    fn default() -> Self {
        BodyGeometry {
            size: [0.35, 0.12, 0.05],
            body_mass_kg: 2.0,
            hip_x: [0.13, 0.0, -0.13],
            hip_y: 0.06,
            coxa_m: 0.03,
            thigh_m: 0.07,
            shin_m: 0.10,
            coxa_mass_kg: 0.03,
            thigh_mass_kg: 0.05,
            shin_mass_kg: 0.05,
            foot_radius_m: 0.01,
            foot_friction: 0.9,
            start_height_m: 0.105,
            solver_iterations: 2,
            solver_pgs_iterations: 1,
            joint_limit_guard_rad: 0.2,
        }
    }
}

/// Geared DC motors of the joints: torque = stall × duty − (stall / no-load speed) × ω, saturated
/// at the stall torque; the gearbox adds viscous drag, also with no drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorParams {
    /// Stall torque at the joint, per joint (N·m).
    pub stall_torque_nm: [f32; 3],
    /// No-load speed at the joint (rad/s).
    pub no_load_speed_rad_s: f32,
    /// Gearbox viscous drag (N·m·s/rad), present with or without drive.
    pub gearbox_drag_nm_s: f32,
    /// Joint limits (rad), per joint: [min, max].
    pub limits_rad: [[f32; 2]; 3],
    /// Rotor inertia reflected through the gearbox to each joint (kg·m²). A geared motor's rotor
    /// dominates a light link's inertia; it also keeps the physics well conditioned.
    pub reflected_inertia_kg_m2: f32,
}

impl Default for MotorParams {
    fn default() -> Self {
        MotorParams {
            stall_torque_nm: [2.0, 3.0, 2.5],
            no_load_speed_rad_s: 7.0,
            gearbox_drag_nm_s: 0.02,
            limits_rad: [[-1.0, 1.0], [-1.1, 1.4], [0.3, 2.7]],
            reflected_inertia_kg_m2: 5e-4,
        }
    }
}

/// The ten channels per leg and the inclinometer (DESIGN §5): ranges over the 8-bit A/D, noise
/// and calibration spread.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// Physical value at count 0 and at count 255, per channel in frame order. The load sensors'
    /// amplifiers are biased so that zero load reads about 30 % up the scale (82.7 counts for the
    /// vertical force, 75 for the ankle), as a strain-gauge amplifier is: a DC offset of a fifth
    /// of the range either way keeps the unloaded reading off the 0 rail, where it could not be
    /// recalibrated nor told from a broken wire. Their tops (25 N, 6 mm) saturate under a
    /// hard-pressed foot, which decides nothing the lower counts do not.
    pub range: [[f32; 2]; 10],
    /// Gaussian noise added before quantisation (counts, standard deviation). An 8-bit A/D on a
    /// robot's wiring, next to its motors, reads at least one count (the README's noise sweep
    /// shows where the walk breaks).
    pub noise_counts: f32,
    /// Probability per sample that a glitch (a spike on a wire, a bad conversion) replaces the
    /// reading with a random count.
    pub glitch_probability: f32,
    /// Natural offset wander of every channel: a slow random drift of its DC offset (counts,
    /// standard deviation of the wander about the channel's calibration) ...
    pub wander_counts: f32,
    /// ... and how slowly it changes (s, its correlation time: a temperature drift, not noise).
    pub wander_time_s: f32,
    /// The joint velocity channels are the potentiometer signal differentiated in analog: a
    /// differentiator band-limited by a first-order low-pass of this time constant (s), so the
    /// velocity reading lags the joint's true rate and carries the potentiometer's noise.
    pub velocity_filter_s: f32,
    /// Analog noise on the potentiometer signal that the differentiator sees (counts of the
    /// potentiometer channel, standard deviation per physics step).
    pub potentiometer_analog_noise_counts: f32,
    /// Spread of each channel's true offset around its nominal calibration (counts, s.d.).
    pub offset_spread_counts: f32,
    /// Spread of each channel's true gain around nominal (fraction, s.d.).
    pub gain_spread: f32,
    /// Stiffness of the spring-loaded foot (N/m): ankle displacement = load / stiffness.
    pub ankle_stiffness_n_m: f32,
    /// Inclinometer ranges (degrees): roll ±45, pitch 360.
    pub roll_range_deg: f32,
    pub pitch_range_deg: f32,
    /// What a channel with a `disconnect` fault reads (counts): its A/D input, no longer driven
    /// by the sensor, is pulled to this rail (0: the input's pull-down to ground).
    pub disconnected_counts: u8,
    /// The body's yaw-rate gyro, a digital MEMS part (not on the 8-bit A/D): its signed 16-bit
    /// reading has this many counts per °/s (100: 0.01 °/s a count, ±327 °/s) ...
    pub gyro_counts_per_dps: f32,
    /// ... white noise on each frame's reading (°/s, s.d.: 0.004 °/s/√Hz over the 100 Hz
    /// bandwidth of a 200 Hz frame, a part of the ICM-42688 class) ...
    pub gyro_noise_dps: f32,
    /// ... the zero-rate offset left after the part's calibration at power-up (°/s, s.d.;
    /// measured with the robot lying still and its motors off: a standing robot's servos jitter
    /// the body by a tenth of a degree, too much to measure it in the half second it stands
    /// before it walks) ...
    pub gyro_bias_spread_dps: f32,
    /// ... and an in-run bias instability: the offset wanders by this much (°/s, s.d., about
    /// 11 °/h) ...
    pub gyro_bias_wander_dps: f32,
    /// ... this slowly (s, its correlation time; 0: no wander). A glitch replaces a reading with
    /// a random one, with `glitch_probability`, as on every channel.
    pub gyro_bias_wander_time_s: f32,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            range: [
                [-1.2, 1.2],      // hip-pos (rad)
                [-1.2, 1.5],      // shoulder-pos (rad)
                [0.2, 2.8],       // knee-pos (rad)
                [-8.0, 8.0],      // hip-vel (rad/s)
                [-8.0, 8.0],      // shoulder-vel (rad/s)
                [-8.0, 8.0],      // knee-vel (rad/s)
                [-1.5, 1.5],      // hip-force: load torque about the hip (N·m)
                [-12.0, 25.0],    // shoulder-force: vertical load on the leg (N)
                [-1.5, 1.5],      // knee-force: load torque about the knee (N·m)
                [-0.0025, 0.006], // ankle: foot spring deflection (m)
            ],
            noise_counts: 1.0,
            glitch_probability: 1.0e-4,
            wander_counts: 1.0,
            wander_time_s: 60.0,
            velocity_filter_s: 0.01,
            potentiometer_analog_noise_counts: 0.3,
            offset_spread_counts: 0.5,
            gain_spread: 0.01,
            ankle_stiffness_n_m: 2500.0,
            roll_range_deg: 45.0,
            pitch_range_deg: 180.0,
            disconnected_counts: 0,
            gyro_counts_per_dps: 100.0,
            gyro_noise_dps: 0.04,
            gyro_bias_spread_dps: 0.004,
            gyro_bias_wander_dps: 0.003,
            gyro_bias_wander_time_s: 100.0,
        }
    }
}

/// How leg-proc reads its raw counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingParams {
    /// A potentiometer sample this far from its prediction (the last sample moved on by the
    /// velocity sensor) is a glitch (counts). Normal samples stay within a few noise s.d. of it
    /// (the velocity sensor predicts the motion to a small fraction of a count), while nine in
    /// ten random counts land farther.
    pub potentiometer_glitch_counts: f32,
}

impl Default for SensingParams {
    fn default() -> Self {
        SensingParams {
            potentiometer_glitch_counts: 8.0,
        }
    }
}

/// The leg servo, closed in leg-proc on sensed values: duty = kp·(θ* − θ) + kd·(ω* − ω).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServoGains {
    /// Proportional gain per joint (duty per rad).
    pub kp: [f32; 3],
    /// Derivative gain per joint (duty per rad/s).
    pub kd: [f32; 3],
    /// A supporting foot is servoed in Cartesian space instead, as a spring and damper between
    /// the foot and its target, body frame x, y, z: stiffness (N/m) and damping (N·s/m). A
    /// joint-space servo pressing a foot down also pushes it sideways (its stiffness is not the
    /// same about every joint), so opposite stance legs would squeeze the body between them.
    pub stance_stiffness_n_m: [f32; 3],
    pub stance_damping_n_s_m: [f32; 3],
    /// Time constant of the filter on the planted foot's place that the stance spring acts on
    /// (s): 30 ms keeps a third of one frame's potentiometer noise, and the filter's prediction
    /// (the target's motion) keeps it from lagging the sweep.
    pub stance_filter_s: f32,
    /// A supporting foot whose target has moved slower than `stance_still_m_s` (m/s) for
    /// `stance_still_after_s` (s) stands (the robot stands), and the filter then takes the
    /// foot's vertical place too: with two counts of noise, a robot standing at the cliff crept
    /// 19 cm and turned 23° in 48 s on the noise of its vertical springs, and fell. Walking, the
    /// stance sweep moves the target at 4 to 5 cm/s; the walk's short holds (a pause, a foot
    /// being re-placed, a catch) last under a second, and the vertical spring must follow the
    /// load shifts of those at once (filtered from the first frame of a hold, 2 counts of noise
    /// made 5 falls in 32 runs where there were 8, but 1 count 2 where there were none).
    pub stance_still_m_s: f32,
    /// See `stance_still_m_s` (s).
    pub stance_still_after_s: f32,
    /// With a ground-contact sensor broken, a stepping-down foot is servoed in Cartesian space
    /// like a supporting one, but this soft vertically (N/m): the full 2.5 cm of probe depth
    /// pushes 30 N, and a planted foot is held by the ground while the thigh lags its command,
    /// which the position sensor sees. The joint servo instead pushes a planted foot on at full
    /// speed, lifting the body, and the position sensor alone never finds the ground (paper
    /// §7.3.3: "the leg must come to a complete stop"). Softer makes the position sensor alone
    /// slower: with it alone, 200 touch-downs cost 102 to 185 pauses at 1200 N/m (seeds 1-4),
    /// 24 to 125 at 1300 (seeds 1-7), 6 to 56 at 1400 (seeds 1-4, and checked on 5-8), none at
    /// 1600 to 2500 N/m (seeds 1-4, and 2000 N/m on seeds 5-8); but at 2000 N/m a foot probing
    /// with the force gauge lost and the ankle failing is once taken for a perch. 1400 keeps the
    /// paper's 120 on every seed, with the pauses still growing as sensors are removed.
    pub probe_stiffness_z_n_m: f32,
}

impl Default for ServoGains {
    fn default() -> Self {
        ServoGains {
            kp: [8.0, 10.0, 8.0],
            kd: [0.04, 0.04, 0.04],
            stance_stiffness_n_m: [3000.0, 1500.0, 4000.0],
            stance_damping_n_s_m: [15.0, 15.0, 15.0],
            stance_filter_s: 0.03,
            stance_still_m_s: 0.001,
            stance_still_after_s: 2.0,
            probe_stiffness_z_n_m: 1400.0,
        }
    }
}

/// The walking behaviour (DESIGN §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaitParams {
    /// Nominal step cycle (s): every leg steps once per cycle.
    pub cycle_s: f32,
    /// Fraction of the cycle a leg is in stance, for the six-legged tripod: above 1/2, both
    /// tripods stand together for a while after each touch-down (0.17 cycle at 0.67), so that a
    /// landing foot can take its load, and a contact decided late be waited for, before the other
    /// tripod lifts.
    pub tripod_duty_factor: f32,
    /// Split of a leg's swing time into lift, swing and step-down.
    pub lift_fraction: f32,
    pub swing_fraction: f32,
    pub step_down_fraction: f32,
    /// Fore-aft travel of a foot during a stance (m).
    pub stride_m: f32,
    /// Foot lift above the stance height (m).
    pub lift_height_m: f32,
    /// A lesioned leg whose shoulder has lost its actuator hangs from it; its knee is folded to
    /// this angle (rad, within `motor.limits_rad`'s knee range) so that the shin, folded up
    /// along the hanging thigh, keeps the foot off the ground instead of dragging it.
    pub lesioned_knee_fold_rad: f32,
    /// A swing ends this far above the stance height (m), and the step-down goes on from there.
    /// A swing that ends lower lands sooner but meets the rims of holes more often (README).
    pub swing_end_height_m: f32,
    /// Nominal foot height in the body frame during stance (m, negative: below the body centre).
    pub stance_z_m: f32,
    /// Extra downward push of a supporting foot below the stance height (m).
    pub stance_preload_m: f32,
    /// Nominal horizontal distance of a foot from its hip, outwards (m).
    pub foot_reach_m: f32,
    /// Fore-aft shift of the neutral foot place from the hip, for the front, middle and rear legs
    /// (m): the front feet reach ahead of the body, so they find a cliff before the body does.
    pub neutral_dx_m: [f32; 3],
    /// Step-down: descent speed of the foot (m/s) and how far below the stance height it probes
    /// before the leg concludes it stepped in a hole (m).
    pub step_down_speed_m_s: f32,
    pub hole_probe_depth_m: f32,
    /// Extra waiting interval taken when the next leg to lift must wait for a stepping leg that
    /// has not landed yet (paper Fig 8 "pause").
    pub pause_interval_s: f32,
    /// A stepping leg lands (goes into stance) once its step-down time is over and it has had
    /// ground contact for this many frames in a row, so that its planted place is the mean of
    /// some frames when it is checked for a perch. On six legs a leg that lands after its
    /// step-down time does not stop the clock: only the next leg to lift waits for it (a pause).
    /// On fewer legs the clock waits for it at its touch-down (not a pause), but for the only
    /// front leg, which lands as on six.
    pub touch_down_ticks: u32,
    /// A touch-down that looks perched on the mean of its first frames is looked at again once
    /// the foot has had contact this many frames in a row, its place then the mean of later
    /// frames (`foot_average_frames` of them), and re-placed only if it still looks perched: at
    /// two counts of noise, one mean of four frames misjudges the height by 2 to 3 mm, so a rim
    /// needs two looks that agree (a second look costs the step cycle nothing, the other tripod
    /// still standing). At most `touch_down_ticks`: no second look.
    pub perch_confirm_ticks: u32,
    /// A stepping leg that has neither ground contact nor a hole after this long in step-down is
    /// treated as over a hole (its foot is caught on an edge) (s).
    pub step_down_timeout_s: f32,
    /// Foothold offsets (m, fore-aft) tried in turn when a foot steps in a hole.
    pub replace_offsets_m: Vec<f32>,
    /// Front legs finding holes twice within this many step cycles means a cliff ahead.
    pub cliff_window_cycles: f32,
    /// Backing off from a cliff: how far the body moves back over its planted feet (m), and in
    /// how long (s).
    pub cliff_shift_m: f32,
    pub cliff_shift_s: f32,
    /// Then the robot walks backwards this many step cycles before it stops, so that its front
    /// feet stand well behind the edge (a front foot finds the edge only once it is over it).
    pub cliff_retreat_cycles: f32,
    /// Farthest a foot may be from its neutral place, fore-aft (m).
    pub max_foot_dx_m: f32,
    /// A front foot put down by a re-placement within `end_of_reach_margin_m` of the back of its
    /// reach (`max_foot_dx_m` behind its neutral place), with more than `end_of_reach_stance_m`
    /// of its stance still to go, steps again while the others stand: held there, it would be
    /// dragged along under the body for the rest of its stance (m).
    pub end_of_reach_margin_m: f32,
    pub end_of_reach_stance_m: f32,
    /// A supporting foot that sinks this far below where it stood against the other supporting
    /// feet has slipped off an edge into a hole (m).
    pub support_slip_m: f32,
    /// ... if it sinks that far within about this time (s). A foot that slides off an edge drops
    /// the slip depth in a few frames; the reference of a foot that stands for seconds (backing
    /// off from a cliff) wanders by as much through the other feet's sensor errors as the body
    /// moves over them, and must not count as a slip. The highest place a foot has stood is
    /// forgotten at `support_slip_m` per `slip_window_s`.
    pub slip_window_s: f32,
    /// A foot whose usual foothold lands within this distance of a place where a foot found a
    /// hole (by leg odometry) steps to the re-placement offset farthest from it (m): half a
    /// hole's length, a foot's radius and a centimetre of odometry and calibration error.
    pub known_hole_keep_out_m: f32,
    /// A foot put down this far below the plane through the supporting feet stands on a rim (of
    /// a hole or an edge) and is re-placed before it takes the body's weight (m).
    pub perch_depth_m: f32,
    /// ... or this many times the root mean square of the leg's own touch-downs about its usual
    /// height, where that is more: noisier sensors scatter the heights, and a fixed depth would
    /// take every few dozenth touch-down for a perch.
    pub perch_scatter_factor: f32,
    /// Until a leg has learnt its usual touch-down height on a new gait (a leg lost or back), a
    /// touch-down is judged against its height on the gait before, this much deeper (m): the body
    /// stands elsewhere over the feet, which moves a leg's usual height by up to 5 mm.
    pub perch_new_gait_allowance_m: f32,
    /// Time constant of main-proc's low-pass on the inclinometer (s): one 8-bit pitch count is
    /// 1.4°, so a single reading is too noisy for the level frame the slip check uses.
    pub inclinometer_filter_s: f32,
    /// main-proc takes a planted foot's place as the mean of its sensed places since it found
    /// the ground, over at most this many frames (40 ms): a fifth of the noise of one frame's
    /// potentiometers, for a foot that moves a millimetre in that time.
    pub foot_average_frames: u32,
    /// The slip check against two other feet (one tripod alone on the ground) takes each foot's
    /// place as the mean of its sensed places over at most this many frames (20 ms), in a level
    /// frame that follows the body's tilt at once (the filtered inclinometer with the gyro's
    /// change of attitude added): a foot sliding off a rim tips the body with it, and the
    /// filtered inclinometer alone saw that only when the body was nearly down. The planted
    /// foot's longer mean would lag that frame.
    pub slip_foot_frames: u32,
    /// A supporting foot that sinks below the others while its strain gauge still reads more
    /// than this vertical load (the mean over `slip_foot_frames`) has not slipped (N).
    pub slip_load_n: f32,
    /// A supporting foot must be seen sunk below the others this many frames in a row to have
    /// slipped (one noisy frame is not a slip).
    pub slip_frames: u32,
    /// Holding the heading: each side's stride is lengthened or shortened by this fraction per
    /// radian the body has turned from its start heading (by leg odometry) ...
    pub heading_gain: f32,
    /// ... by at most this fraction ...
    pub heading_max_correction: f32,
    /// ... plus the heading's integral over the time walked divided by this (s; 0, the default:
    /// none): integral action, which takes out the steady turn a robot's own legs give it (the
    /// proportional correction alone leaves a heading offset of a degree or so), but made more
    /// falls on the default world at 2 counts (the README's "Holding the heading").
    pub heading_integral_s: f32,
    /// The heading is held on fewer legs than six too (false: on six legs only; the README's
    /// five-legs section measures both).
    pub heading_on_fewer_legs: bool,
    /// Leg odometry takes the body's turn from the yaw-rate gyro (true) or from the supporting
    /// feet alone (false; they do not see most of the turning, see the README).
    pub heading_from_gyro: bool,
    /// A limp leg (its leg-proc silent: no drive) drags its foot on the ground this far from the
    /// body's centre line (m; measured on the simulated robot, 0.13 to 0.17 m) ...
    pub limp_foot_track_m: f32,
    /// ... and the walk side-steps, while a known hole lies ahead of that foot within this
    /// distance along the walk (m) ...
    pub limp_hole_ahead_m: f32,
    /// ... and nearer its track sideways than this (m: from where a foot found the hole, which
    /// may be its far side, half a hole's width, a foot's radius and a centimetre to spare) ...
    pub limp_hole_keep_out_m: f32,
    /// ... each stance moving the feet at most this far sideways (m).
    pub max_side_stride_m: f32,
    /// With fewer than six usable legs (a lesion), the stride of the gait (m). The gait keeps the
    /// tripod's swing time, so its step cycle is longer; a longer stride keeps the speed up, a
    /// shorter one leaves room in the legs' reach to move the body over the feet.
    pub fewer_legs_stride_m: f32,
    /// With fewer than six usable legs, the time from one slot's touch-down to the next slot's
    /// lift (s): the landed foot takes its share of the load, and is looked at again if it looked
    /// perched, before the next slot lifts. The tripod has (tripod_duty_factor − 1/2) cycles of
    /// it; a contact comes some 0.03 to 0.06 s after a step-down's time.
    pub fewer_legs_landing_s: f32,
    /// With fewer than six usable legs, how far the body may be moved over its feet (every foot
    /// place offset the other way), fore-aft and sideways (m), so that the support polygon keeps
    /// a margin: with a rear leg lost the body goes forward, with a middle leg lost away from it.
    pub max_body_shift_m: [f32; 2],
    /// A gait whose smallest static stability margin over its cycle (the distance of the body's
    /// centre from the nearest edge of the support polygon, at the nominal foot places) is below
    /// this is not walked: the robot stands (m). Of the gaits that keep it, the one of fewest
    /// slots (the fastest) is walked: with a rear leg lost, four slots (16 mm) rather than three
    /// (9.5 mm, which the loaded legs' give and a rim under a foot use up).
    pub min_stability_margin_m: f32,
    /// With fewer than six usable legs, soon after a front foot found a hole (within
    /// `cliff_window_cycles`): legs about to lift that would leave the body's centre less than
    /// this inside the polygon of the sensed feet that stay down mean the ground ahead is gone
    /// (the foot re-placed behind the hole has narrowed the polygon), and the robot backs off as
    /// from a cliff, every foot down, instead of lifting them (m). Only for a gait planned with
    /// at least `lift_check_min_planned_margin_m`, and not for a front leg left alone.
    pub min_lift_margin_m: f32,
    /// The check of `min_lift_margin_m` judges only gaits whose own margin is at least this (m):
    /// the sensed margin of ordinary lifts falls some 9 mm below the plan (measured with a middle
    /// leg lost, 21.9 mm planned), so a gait planned closer to the threshold (a rear leg lost,
    /// 16 mm) would take ordinary lifts for unsafe ones.
    pub lift_check_min_planned_margin_m: f32,
    /// When the gait changes, the body is moved over its planted feet to the new gait's place in
    /// this long (s).
    pub body_shift_s: f32,
    /// A foot that has risen less than this above where its step began by the end of its swing
    /// (sensed) did not lift: its shoulder's actuator may be lost, and the body must not be put
    /// on it. It steps again while every other foot stands, and its leg's network judges it
    /// through another swing (m). Fault-free swings on the default world rise 21 mm or more at
    /// 2 counts (seeds 1-4, 60 s); one whose shoulder motor is off, about 6.
    pub min_swing_rise_m: f32,
    /// A supporting foot that stands this far above the lowest it stood in this stance (sensed,
    /// body frame) for `give_way_frames` frames in a row is on a leg giving way under the body
    /// (its actuator lost): every foot in the air comes down, and the walk holds for its lesion
    /// (m). A working leg's servo gives up to 16 mm as the load moves onto it (a middle leg, the
    /// default world, 1 count; 19 mm at 2 counts); a rear leg whose shoulder motor is off passes
    /// 20 mm some 60 ms before the body is down.
    pub give_way_m: f32,
    /// Frames in a row for `give_way_m` (one could be a glitch).
    pub give_way_frames: u32,
    /// A supporting leg whose shoulder servo drives at least this duty (either way) for
    /// `give_way_saturated_frames` frames in a row cannot hold its place under the body: it
    /// gives way as for `give_way_m`.
    pub give_way_duty: f32,
    /// Frames in a row for `give_way_duty`.
    pub give_way_saturated_frames: u32,
    /// How long the walk holds, every foot down, for the lesion of a leg that gave way (s): its
    /// network judges the joints that folded. A leg not lesioned by then steps at its place
    /// while the others stand, and the walk goes on once it is down.
    pub give_way_hold_s: f32,
}

impl GaitParams {
    /// Where a step puts its foot down, fore-aft from the foot's neutral place (m): half a
    /// stride ahead, moved by the step's foothold offset and the gait's shift of the feet, within
    /// the leg's reach. The leg-proc places every step there, and the walker judges a step's
    /// landing by it.
    /// The re-placement offset farthest forward (m): the foothold beyond a hole's place.
    pub fn forward_replace_offset_m(&self) -> f32 {
        self.replace_offsets_m.iter().copied().fold(f32::MIN, f32::max)
    }

    pub fn step_landing_dx(&self, stride_m: f32, foothold_dx_m: f32, foot_shift_m: f32) -> f32 {
        (0.5 * stride_m + foothold_dx_m + foot_shift_m).clamp(-self.max_foot_dx_m, self.max_foot_dx_m)
    }
}

impl Default for GaitParams {
    fn default() -> Self {
        GaitParams {
            cycle_s: 1.0,
            tripod_duty_factor: 0.67,
            lift_fraction: 0.2,
            swing_fraction: 0.5,
            step_down_fraction: 0.3,
            stride_m: 0.05,
            lift_height_m: 0.03,
            lesioned_knee_fold_rad: 2.5,
            swing_end_height_m: 0.03,
            stance_z_m: -0.09,
            stance_preload_m: 0.003,
            foot_reach_m: 0.12,
            neutral_dx_m: [0.05, 0.04, 0.0],
            step_down_speed_m_s: 0.3,
            hole_probe_depth_m: 0.025,
            pause_interval_s: 0.05,
            touch_down_ticks: 4,
            perch_confirm_ticks: 12,
            step_down_timeout_s: 0.6,
            replace_offsets_m: vec![-0.045, 0.045],
            cliff_window_cycles: 3.0,
            cliff_shift_m: 0.05,
            cliff_shift_s: 1.0,
            cliff_retreat_cycles: 2.0,
            max_foot_dx_m: 0.075,
            end_of_reach_margin_m: 0.003,
            end_of_reach_stance_m: 0.025,
            support_slip_m: 0.01,
            slip_window_s: 0.25,
            known_hole_keep_out_m: 0.045,
            perch_depth_m: 0.004,
            perch_scatter_factor: 2.8,
            perch_new_gait_allowance_m: 0.003,
            inclinometer_filter_s: 0.1,
            foot_average_frames: 8,
            slip_foot_frames: 4,
            slip_load_n: 3.0,
            slip_frames: 3,
            heading_gain: 1.0,
            heading_max_correction: 0.3,
            heading_integral_s: 0.0,
            heading_on_fewer_legs: true,
            heading_from_gyro: true,
            limp_foot_track_m: 0.155,
            limp_hole_ahead_m: 0.2,
            limp_hole_keep_out_m: 0.08,
            max_side_stride_m: 0.015,
            fewer_legs_stride_m: 0.06,
            fewer_legs_landing_s: 0.1,
            max_body_shift_m: [0.045, 0.03],
            min_stability_margin_m: 0.012,
            min_lift_margin_m: 0.012,
            lift_check_min_planned_margin_m: 0.018,
            body_shift_s: 0.6,
            min_swing_rise_m: 0.012,
            give_way_m: 0.02,
            give_way_frames: 2,
            give_way_duty: 0.99,
            give_way_saturated_frames: 12,
            give_way_hold_s: 0.5,
        }
    }
}

/// Conditions of the ground-contact and step-in-hole virtual sensors' filters (paper §7.2,
/// §7.3.3): a strict and a relaxed condition per sensor; the more sensors work, the more relaxed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactParams {
    /// Vertical load (N) for the force filter: relaxed and strict.
    pub force_relaxed_n: f32,
    pub force_strict_n: f32,
    /// Ankle deflection (m) for the ankle filter: relaxed and strict.
    pub ankle_relaxed_m: f32,
    pub ankle_strict_m: f32,
    /// Position filter (shoulder potentiometer and velocity): the thigh is this far above where
    /// the servo is taking it (rad) ...
    pub position_stall_rad: f32,
    /// ... and moves slower than this (rad/s) (relaxed), or has stopped: slower than
    /// `position_stopped_rad_s` for `position_stopped_frames` frames in a row of the step-down
    /// and stance (a thigh still at the end of its swing is not stopped by the ground), or held back by
    /// more than `position_held_rad` behind a step-down command for as long (strict). In the air
    /// the servo follows a step-down within about 0.05 rad.
    pub position_slow_rad_s: f32,
    pub position_stopped_rad_s: f32,
    pub position_stopped_frames: u32,
    pub position_held_rad: f32,
    /// A thigh held back by the ground moves slower than this (rad/s; a compliant probe lets a
    /// planted foot creep on): one that swings down at full speed after a command that outruns
    /// it lags as far, in the air.
    pub position_held_max_rad_s: f32,
    /// The thigh is within this angle of its deepest probe position: the foot found nothing (rad).
    pub hole_depth_margin_rad: f32,
    /// The step-down command has taken the foot down for this many frames before a slow thigh
    /// counts as stopped by the ground (the leg needs a frame or two to follow a new command).
    pub position_follow_frames: u32,
}

impl Default for ContactParams {
    fn default() -> Self {
        ContactParams {
            force_relaxed_n: 2.0,
            force_strict_n: 4.0,
            ankle_relaxed_m: 0.0008,
            ankle_strict_m: 0.0016,
            position_stall_rad: 0.04,
            position_slow_rad_s: 0.6,
            position_stopped_rad_s: 0.2,
            position_stopped_frames: 6,
            position_held_rad: 0.1,
            position_held_max_rad_s: 2.0,
            hole_depth_margin_rad: 0.05,
            position_follow_frames: 3,
        }
    }
}

/// The high-level fault tolerance of main-proc (DESIGN §7, paper §7.5.3 and §7.5.4): each
/// critical potentiometer's leg-pain level and leg-injury agent, and the lesion behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LesionParams {
    /// The leg-pain level rises by this for each 0.1 s injury message that declares its
    /// potentiometer broken (and for each 0.1 s that its leg-proc is silent).
    pub excite: u8,
    /// The leg-pain level never exceeds this.
    pub max_pain: u8,
    /// Above this the leg is lesioned: 5 messages, half a second of a potentiometer declared
    /// broken. A low-level verdict that flickers for a frame or two does not lesion a leg.
    pub lesion_above: u8,
    /// A lesioned leg is tried again (retry) once every leg-pain level has decayed to this.
    pub retry_at: u8,
    /// Every leg-pain level decays by `decay_step` each `decay_period_s` of simulation time. The
    /// paper decays every 3 s, on a robot with a slower step cycle; here a step cycle is about
    /// 1 s, and a leg that works on its retry is reintegrated one decay later, so 1.5 s keeps
    /// that within 2 step cycles. A lesion lasts (lesion_above + 1 − retry_at) decays before its
    /// retry: 7.5 s.
    pub decay_period_s: f64,
    pub decay_step: u8,
    /// A leg-proc whose injury message is this late (s after the last one) is silent: every
    /// injury period counts as all its potentiometers broken until it is heard again. The
    /// message is due every 0.1 s; half a period more for a scheduling hiccup (a late message
    /// is not a dead processor, and one missed message alone does not lesion a leg).
    pub message_deadline_s: f64,
}

impl Default for LesionParams {
    fn default() -> Self {
        LesionParams {
            excite: 1,
            max_pain: 15,
            lesion_above: 4,
            retry_at: 1,
            decay_period_s: 1.5,
            decay_step: 1,
            message_deadline_s: 0.15,
        }
    }
}

impl LesionParams {
    fn check(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if self.excite == 0 {
            return bad("lesion.excite must be at least 1".into());
        }
        if self.max_pain == 0 || self.max_pain > 15 {
            return bad(format!("lesion.max_pain must be 1 to 15 (it is {})", self.max_pain));
        }
        if self.lesion_above >= self.max_pain {
            return bad(format!(
                "lesion.lesion_above ({}) must be below lesion.max_pain ({})",
                self.lesion_above, self.max_pain
            ));
        }
        if self.retry_at == 0 || self.retry_at > self.lesion_above {
            return bad(format!(
                "lesion.retry_at ({}) must be 1 to lesion.lesion_above ({})",
                self.retry_at, self.lesion_above
            ));
        }
        if self.decay_period_s <= 0.0 {
            return bad(format!(
                "lesion.decay_period_s must be > 0 (it is {})",
                self.decay_period_s
            ));
        }
        if self.decay_step == 0 {
            return bad("lesion.decay_step must be at least 1".into());
        }
        if self.message_deadline_s <= 0.0 {
            return bad(format!(
                "lesion.message_deadline_s must be > 0 (it is {})",
                self.message_deadline_s
            ));
        }
        Ok(())
    }
}

/// What the launcher does when a process of the set dies: the default for every process, and a
/// process's own where `processes` names it (`[restart.processes.leg-L2]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RestartParams {
    /// Start a process that died again (`hannibal run --respawn` sets it for every process).
    pub respawn: bool,
    /// Wall-clock seconds from the death to the new start, so that a process that dies at once
    /// does not keep the machine busy restarting it.
    pub restart_delay_s: f64,
    /// Restarts after which a process that keeps dying stays down.
    pub max_restarts: u32,
    /// Wall-clock seconds without output (ground truth from body-sim, a gait command from
    /// main-proc) after which the launcher takes body-sim or main-proc as hung: main-proc is then
    /// killed and restarted if its policy restarts it, and otherwise the set stops. In lockstep
    /// body-sim's clock may also stand for `timing.lockstep_answer_timeout_ms` while it waits for
    /// a silent process: it is hung once its clock has stood this much longer.
    /// A hung leg-proc is the robot's own business: it lesions the leg.
    pub hung_after_s: f64,
    /// Per process (`leg-L1` ... `leg-R3`, `main`, `body`): what differs from the default.
    pub processes: BTreeMap<String, ProcessRestart>,
}

/// One process's restart policy, where it differs from the default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ProcessRestart {
    pub respawn: Option<bool>,
    pub restart_delay_s: Option<f64>,
    pub max_restarts: Option<u32>,
}

/// The restart policy of one process.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartPolicy {
    pub respawn: bool,
    pub restart_delay_s: f64,
    pub max_restarts: u32,
}

impl Default for RestartParams {
    fn default() -> Self {
        RestartParams {
            respawn: false,
            restart_delay_s: 0.2,
            max_restarts: 5,
            hung_after_s: 10.0,
            processes: BTreeMap::new(),
        }
    }
}

impl RestartParams {
    /// The policy of `process` (body-sim is never restarted: [`crate::schedule::restartable`]).
    pub fn of(&self, process: &str) -> RestartPolicy {
        let own = self.processes.get(process).cloned().unwrap_or_default();
        RestartPolicy {
            respawn: own.respawn.unwrap_or(self.respawn) && crate::schedule::restartable(process).is_ok(),
            restart_delay_s: own.restart_delay_s.unwrap_or(self.restart_delay_s),
            max_restarts: own.max_restarts.unwrap_or(self.max_restarts),
        }
    }

    fn check(&self) -> Result<(), ConfigError> {
        let names = crate::schedule::process_names();
        for (name, own) in &self.processes {
            if !names.contains(name) {
                return Err(ConfigError::Invalid(format!(
                    "restart.processes: unknown process `{name}` (expected one of: {})",
                    names.join(" ")
                )));
            }
            if own.respawn == Some(true)
                && let Err(e) = crate::schedule::restartable(name)
            {
                return Err(ConfigError::Invalid(format!("restart.processes.{name}.respawn: {e}")));
            }
            if own.restart_delay_s.is_some_and(|d| d < 0.0) {
                return Err(ConfigError::Invalid(format!(
                    "restart.processes.{name}.restart_delay_s must be at least 0"
                )));
            }
        }
        if self.hung_after_s <= 0.0 {
            return Err(ConfigError::Invalid(format!(
                "restart.hung_after_s must be greater than 0 (it is {})",
                self.hung_after_s
            )));
        }
        if self.restart_delay_s < 0.0 {
            return Err(ConfigError::Invalid(
                "restart.restart_delay_s must be at least 0".into(),
            ));
        }
        Ok(())
    }
}

/// The low-level fault-tolerance network of each leg-proc (DESIGN §6, paper §7.2): every
/// sensor's pain and its injury agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkParams {
    /// The highest pain level (the paper's pain runs from 0 to 15).
    pub pain_max: u8,
    /// Pain added by each discrepancy a sensor monitor or consensus monitor finds. With about a
    /// dozen checks a step cycle, a sensor that fails every check is broken after four.
    pub pain_excite: u8,
    /// Pain taken off by each check the sensor passes: two thirds of an excitation, so that an
    /// occasional error (a glitch, a transient) is averaged out, as the paper's "retry", and a
    /// repaired load sensor, checked eight times a step cycle, is working again within one.
    pub pain_inhibit: u8,
    /// Pain taken off by a window of samples that holds (off the rails): less than a phase's
    /// check, for there are about 22 windows a step cycle, and erratic readings pass some of
    /// theirs. It keeps the pain of a leg that stands still (no phases, so no phase checks) from
    /// climbing on rare failed windows.
    pub window_inhibit: u8,
    /// The injury agent declares its sensor broken once the pain rises above this level ...
    pub broken_above: u8,
    /// ... and working again (reintegrated) once it has fallen to this level: below the broken
    /// level, so that a sensor near the threshold does not flap between the two.
    pub working_at: u8,

    /// Sensor monitors check each sensor's samples a window of this many frames at a time:
    /// 10 frames (0.05 s) give about 22 checks a step cycle, so a broken wire is found in four
    /// windows and a repaired one is back within a step cycle.
    pub window_frames: u32,
    /// The plausible band of each channel's counts, in frame order: a working sensor on a
    /// walking leg stays inside it, a broken wire (`sensors.disconnected_counts`) does not. Set
    /// from fault-free walks: the potentiometers and velocities stay within 8..247. The load
    /// sensors read zero load well above the 0 rail (the vertical force at 82.7, the ankle at 75:
    /// `sensors.range`), and fault-free walks (default world, seeds 1-8) read no lower than 17 and
    /// 6 counts below that (a foot pulled up as it lets go; the ankle's spring only presses),
    /// but for a glitch; so with their offsets shifted by −20 % of the
    /// range (51 counts) they still read 14 or more, and a wire pulled to 0 lies below 10. The
    /// hip and knee strain gauges are used by no virtual sensor and are not monitored.
    pub band_low_counts: [u8; 10],
    pub band_high_counts: [u8; 10],
    /// A window fails when this many of its samples lie outside the band (a glitch is one).
    pub band_violations: u32,
    /// A load sensor reading outside its band this many frames in a row (a glitch is one
    /// frame; a broken wire reads its rail from the frame it broke) is left out of the
    /// ground-contact decision until it reads in band again, before its injury agent has
    /// declared it broken. At least 1.
    pub implausible_frames: u32,
    /// A sample farther than this from both its neighbours, on the same side, is a spike
    /// (counts): noise is a count or two, and a fast joint moves a few counts a frame.
    pub spike_counts: f32,
    /// A window with more spikes than this fails: a rare glitch is one spike; `noise 0.02` gives
    /// two in a window about once in a hundred windows, `noise 0.5` several in every window.
    pub spikes_allowed: u32,
    /// A load sensor's contact load chatters while its foot is on the ground: there a spike is
    /// farther than this from both neighbours (counts, per channel in frame order; only the
    /// vertical force and the ankle use it), and a window fails with more than
    /// `loaded_spikes_allowed` of them. In fault-free stances (5755 windows) the vertical force
    /// had two 48-count spikes in a window 8 times and never three; the ankle, whose spring
    /// chatters from zero load to the top rail, had three 80-count spikes 3 times. `noise 0.5`
    /// gives several in most windows. (Measured on the earlier scales, whose zero load read 42.5
    /// and 0 counts: on today's, the same chatter spans 0.81 and 0.71 times as many counts, so
    /// the thresholds keep a wider margin; `noise 0.5` is still found in 0.12 step cycles.)
    pub loaded_spike_counts: [f32; 10],
    pub loaded_spikes_allowed: u32,
    /// Sensor model, every phase of a load sensor: at most this many spikes a frame over the
    /// phase (and at least `phase_spikes_min` allowed). Fault-free, the vertical force has about
    /// one spike in 80 frames and the ankle one in 120; `noise 0.5` gives one in five.
    pub phase_spike_rate: f32,
    pub phase_spikes_min: f32,
    /// A window fails when the same count has been read this many times in a row, off the rails
    /// (0 turns the check off): through a count of noise, a live signal repeats a count twenty
    /// times about once in 10^8 samples; a frozen reading always does. With much less noise than
    /// the default, a still joint can read steady: raise it then.
    pub frozen_frames: u32,
    /// The sensor-state process of a load sensor believes a change of its loaded state after
    /// this many frames in a row (one glitch changes nothing).
    pub load_debounce_frames: u32,
    /// ... and reads a loaded foot as unloaded below this fraction of the contact filter's
    /// relaxed threshold (hysteresis).
    pub unloaded_fraction: f32,
    /// A phase is recorded from this many frames after it began (the leg has just changed what it
    /// does) ...
    pub phase_settle_frames: u32,
    /// ... to this many frames into the next phase (a foot that lands as the walker moves on
    /// still belongs to the step-down). At least 1.
    pub phase_grace_frames: u32,
    /// A phase recorded for fewer frames than this is not judged.
    pub phase_min_frames: u32,
    /// Sensor model, lift: the foot is unloaded within this many frames of the lift's start
    /// (fault-free walks: within 5).
    pub lift_unload_frames: u32,
    /// Sensor model, swing: a load for at most this many frames in a row (nothing in the worlds
    /// is hit in a swing; a swing that starts off a lightly loaded foot reads a few).
    pub swing_exception_frames: u32,
    /// Sensor model, stance: the foot carries load for at least this many frames in a row
    /// (fault-free walks: 9 or more in every stance).
    pub stance_loaded_frames: u32,
    /// A stance is judged in this many equal parts of its commanded progress, so that a load
    /// sensor lost early in a stance is found before the stance ends; each part must hold
    /// `3 * stance_loaded_frames` frames to be judged. Halves: each holds part of the single
    /// support, when every stance foot carries load. Thirds find a load sensor lost with another
    /// in a third of a cycle, but a foot that slips (and is then re-placed) carries no load for a
    /// third of its stance: fault-free walks then declare healthy gauges broken.
    pub stance_parts: u32,
    /// The position sensor votes "where the servo holds it" while its thigh is within this of
    /// the commanded angle (rad) outside the step-down.
    pub position_track_rad: f32,
    /// Sensor model of a driven joint (paper §7.5.1): through a lift and swing, where nothing
    /// holds the leg, its joints follow their commands. Every window compares how far behind its
    /// command the potentiometer sees the joint with the closest it has been since the lift
    /// began: a joint more than `follow_lag_rad` further behind has lost its actuator, or its potentiometer lies, and the potentiometer fails;
    /// once the command has moved `follow_min_path_rad`, one within it passes. Until the joint
    /// is found following again, nothing else its potentiometer passes counts (its agreement
    /// with its velocity sensor is the derivative of its own signal). Working servos fall
    /// behind by up to 0.12 rad in a lift (fault-free walks); a shoulder without its motor by
    /// the whole lift, about 0.4 rad.
    pub follow_min_path_rad: f32,
    pub follow_lag_rad: f32,
    /// ... behind the command as a working servo follows it: at most at the motor's no-load
    /// speed, and with this time constant (s), so that a command that jumps (a leg lifted out
    /// of the way while backing off from a cliff) is not held against the joint.
    pub follow_time_constant_s: f32,
    /// A joint held still in the air (a leg held up out of the way) is within this of its
    /// command (rad), as its potentiometer sees it: a servo holding an
    /// unloaded leg is within a few hundredths; a joint without its actuator hangs where gravity
    /// takes it. This is how a held-up leg whose actuator works again is found following.
    pub follow_hold_rad: f32,
    /// ... once its command has been still this long (s), and no joint is judged for this long
    /// after a gap in the frames (the leg-proc was stopped, or started in the middle of a run,
    /// and its leg was limp meanwhile): time for the servo to bring a joint to a command that
    /// jumped (a leg lifted out of the way, a knee folded) or back from where it hung.
    pub follow_settle_s: f32,
    /// In stance, a joint more than this off its command (rad) does not hold its load: its
    /// potentiometer fails as one that does not follow. Fault-free walks of the default world
    /// (seeds 1-6, 60 s) stay within 0.13 (hip), 0.23 (shoulder) and 0.37 rad (knee, on a foot
    /// slipping off an edge); a shoulder without its actuator folds by a radian under the body.
    pub follow_stance_rad: f32,
    /// ... and only while the foot stands more than this far from where it is servoed (m): near
    /// the edge of a leg's reach a few millimetres of the foot take a large angle of the knee, so
    /// a loaded leg at the back of its stroke on five legs stood 0.5 rad off at the knee with its
    /// foot 12 mm from its target, and its potentiometer was declared broken. A shoulder without
    /// its actuator takes its foot 56 mm off in 0.2 s, and is lesioned as soon as without this
    /// bound (at 40 mm, 0.4 step cycles later).
    pub follow_stance_m: f32,
    /// In a step's swing, from its second window on, the shoulder (which lifts the leg) is
    /// within this of its command (rad): a working servo has caught up with the lift by then.
    /// Fault-free walks of the default world (seeds 1-8, 120 s, at 1 and 2 counts) leave it in
    /// all but 7 of 6300 such windows, never two in a row (the hip and the knee, whose feet
    /// catch on things in a swing, leave it in 36 and 82, up to four in a row, so they are not
    /// judged so); a shoulder whose motor is off or whose shaft is sheared stays some 0.3 rad
    /// below the lift in every window. A leg held up out of the way (a swing that no lift began)
    /// is judged by `follow_hold_rad` instead.
    pub follow_swing_rad: f32,
    /// Joint-rate election: a potentiometer and a velocity sensor agree within this (rad/s) over
    /// a window. A potentiometer count is 0.01 rad, so over 0.05 s its rate is good to about
    /// 0.3 rad/s (one s.d.).
    pub rate_tolerance_rad_s: f32,
    /// ... and the command sides with a sensor within this (rad/s): the servo lags its command.
    pub rate_command_tolerance_rad_s: f32,
    /// Two windows in a row whose velocity residuals agree within this (counts), both beyond the
    /// tolerance, are a DC step of the velocity sensor's offset: it is recalibrated, not punished.
    pub rate_step_agree_counts: f32,
    /// Recalibration of a load sensor takes the median of a swing's last eight in-band samples
    /// once it has this many (a median of three already ignores a glitch).
    pub recalibration_min_samples: u32,
    /// ... and only while those samples lie within this of each other (counts): a steady
    /// reading, not erratic ones (noise of a count spreads eight samples over about four).
    pub recalibration_spread_counts: f32,
    /// An offset beyond this (counts; 25 % of the range) is not a decalibration but a fault.
    pub recalibration_max_counts: f32,
    /// The drift rate a load sensor's recalibration follows at most (counts/s), ...
    pub recalibration_max_drift_counts_s: f32,
    /// ... how much of a new swing's drift measurement it takes (0..1), ...
    pub recalibration_drift_gain: f32,
    /// ... and for how long past its last swing it extrapolates the drift (s).
    pub recalibration_extrapolate_s: f32,
    /// A velocity sensor's offset is measured once a step cycle, from at least this many frames
    /// of it, ...
    pub recalibration_min_cycle_frames: u32,
    /// ... and this much of a new cycle's measurement is taken (its drift with
    /// `recalibration_drift_gain`): a cycle's mean is good to a fraction of a count.
    pub rate_recalibration_gain: f32,
}

impl Default for NetworkParams {
    fn default() -> Self {
        NetworkParams {
            pain_max: 15,
            pain_excite: 3,
            pain_inhibit: 2,
            window_inhibit: 1,
            broken_above: 9,
            working_at: 3,
            window_frames: 10,
            band_low_counts: [3, 3, 3, 3, 3, 3, 0, 10, 0, 10],
            band_high_counts: [252, 252, 252, 252, 252, 252, 255, 255, 255, 255],
            band_violations: 2,
            implausible_frames: 2,
            spike_counts: 24.0,
            spikes_allowed: 1,
            loaded_spike_counts: [64.0, 64.0, 64.0, 64.0, 64.0, 64.0, 64.0, 48.0, 64.0, 64.0],
            loaded_spikes_allowed: 2,
            phase_spike_rate: 0.1,
            phase_spikes_min: 3.0,
            frozen_frames: 20,
            load_debounce_frames: 2,
            unloaded_fraction: 0.5,
            phase_settle_frames: 3,
            phase_grace_frames: 6,
            phase_min_frames: 4,
            lift_unload_frames: 15,
            swing_exception_frames: 6,
            stance_loaded_frames: 5,
            stance_parts: 2,
            position_track_rad: 0.15,
            follow_min_path_rad: 0.2,
            follow_lag_rad: 0.3,
            follow_time_constant_s: 0.05,
            follow_hold_rad: 0.2,
            follow_settle_s: 0.5,
            follow_stance_rad: 0.5,
            follow_stance_m: 0.025,
            follow_swing_rad: 0.2,
            rate_tolerance_rad_s: 1.2,
            rate_command_tolerance_rad_s: 2.0,
            rate_step_agree_counts: 6.0,
            recalibration_min_samples: 3,
            recalibration_spread_counts: 10.0,
            recalibration_max_counts: 64.0,
            recalibration_max_drift_counts_s: 6.0,
            recalibration_drift_gain: 0.5,
            recalibration_extrapolate_s: 3.0,
            recalibration_min_cycle_frames: 100,
            rate_recalibration_gain: 0.7,
        }
    }
}

impl NetworkParams {
    fn check(&self) -> Result<(), ConfigError> {
        let n = self;
        if !(n.working_at < n.broken_above && n.broken_above < n.pain_max) {
            return Err(ConfigError::Invalid(format!(
                "network.working_at ({}) < network.broken_above ({}) < network.pain_max ({}) must hold",
                n.working_at, n.broken_above, n.pain_max
            )));
        }
        if n.pain_excite == 0 || n.pain_inhibit == 0 {
            return Err(ConfigError::Invalid(
                "network.pain_excite and network.pain_inhibit must be at least 1".into(),
            ));
        }
        if !(4..=32).contains(&n.window_frames) {
            return Err(ConfigError::Invalid(format!(
                "network.window_frames must be 4 to 32 (it is {})",
                n.window_frames
            )));
        }
        if let Some(i) = (0..10).find(|&i| n.band_low_counts[i] > n.band_high_counts[i]) {
            return Err(ConfigError::Invalid(format!(
                "network.band_low_counts[{i}] ({}) is above network.band_high_counts[{i}] ({})",
                n.band_low_counts[i], n.band_high_counts[i]
            )));
        }
        let at_least_one = [
            ("network.band_violations", n.band_violations),
            ("network.implausible_frames", n.implausible_frames),
            ("network.load_debounce_frames", n.load_debounce_frames),
            ("network.phase_grace_frames", n.phase_grace_frames),
            ("network.phase_min_frames", n.phase_min_frames),
            ("network.stance_parts", n.stance_parts),
            ("network.recalibration_min_samples", n.recalibration_min_samples),
            (
                "network.recalibration_min_cycle_frames",
                n.recalibration_min_cycle_frames,
            ),
        ];
        if let Some((key, v)) = at_least_one.into_iter().find(|(_, v)| *v == 0) {
            return Err(ConfigError::Invalid(format!("{key} must be at least 1 (it is {v})")));
        }
        let positive = [
            ("network.spike_counts", n.spike_counts),
            ("network.phase_spike_rate", n.phase_spike_rate),
            ("network.phase_spikes_min", n.phase_spikes_min),
            ("network.position_track_rad", n.position_track_rad),
            ("network.follow_hold_rad", n.follow_hold_rad),
            ("network.follow_settle_s", n.follow_settle_s),
            ("network.follow_lag_rad", n.follow_lag_rad),
            ("network.follow_time_constant_s", n.follow_time_constant_s),
            ("network.follow_stance_rad", n.follow_stance_rad),
            ("network.follow_stance_m", n.follow_stance_m),
            ("network.rate_tolerance_rad_s", n.rate_tolerance_rad_s),
            ("network.rate_command_tolerance_rad_s", n.rate_command_tolerance_rad_s),
            ("network.rate_step_agree_counts", n.rate_step_agree_counts),
            ("network.recalibration_spread_counts", n.recalibration_spread_counts),
            ("network.recalibration_max_counts", n.recalibration_max_counts),
            (
                "network.recalibration_max_drift_counts_s",
                n.recalibration_max_drift_counts_s,
            ),
            ("network.recalibration_extrapolate_s", n.recalibration_extrapolate_s),
        ];
        if let Some((key, v)) = positive.into_iter().find(|(_, v)| *v <= 0.0) {
            return Err(ConfigError::Invalid(format!(
                "{key} must be greater than 0 (it is {v})"
            )));
        }
        if let Some(v) = n.loaded_spike_counts.iter().find(|v| **v <= 0.0) {
            return Err(ConfigError::Invalid(format!(
                "network.loaded_spike_counts must be greater than 0 (one is {v})"
            )));
        }
        let fractions = [
            ("network.unloaded_fraction", n.unloaded_fraction),
            ("network.recalibration_drift_gain", n.recalibration_drift_gain),
            ("network.rate_recalibration_gain", n.rate_recalibration_gain),
        ];
        if let Some((key, v)) = fractions.into_iter().find(|(_, v)| !(0.0..=1.0).contains(v)) {
            return Err(ConfigError::Invalid(format!("{key} must be 0 to 1 (it is {v})")));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Channel;

    /// Guards the panics and divisions by zero a bad file caused in body-sim: every such value is
    /// an error that names its key.
    #[test]
    fn a_nan_or_out_of_range_value_is_named_by_its_key() {
        for (text, key) in [
            (
                "[sensors]\nnoise_counts = nan\n",
                "sensors.noise_counts is not a finite number",
            ),
            ("[gait]\nstride_m = inf\n", "gait.stride_m is not a finite number"),
            ("[servo]\nkp = [1.0, nan, 2.0]\n", "servo.kp is not a finite number"),
            (
                "[sensors]\nnoise_counts = -1.0\n",
                "sensors.noise_counts must be at least 0",
            ),
            ("[sensors]\nglitch_probability = 2.0\n", "sensors.glitch_probability"),
            (
                "[sensors]\nvelocity_filter_s = 0.0\n",
                "sensors.velocity_filter_s must be greater than 0",
            ),
            ("[body]\nshin_m = 0.0\n", "body.shin_m"),
            ("[body]\nsolver_iterations = 0\n", "body.solver_iterations"),
            ("[body]\nsolver_pgs_iterations = 0\n", "body.solver_pgs_iterations"),
            ("[gait]\nreplace_offsets_m = []\n", "gait.replace_offsets_m"),
            ("[timing]\nidle_wake_ms = 0\n", "timing.idle_wake_ms"),
            ("[timing]\nmain_silent_after_s = 0.0\n", "timing.main_silent_after_s"),
            ("[restart]\nhung_after_s = 0.0\n", "restart.hung_after_s"),
            (
                "[restart.processes.body]\nrespawn = true\n",
                "restart.processes.body.respawn",
            ),
            ("[gait]\nfoot_reach_m = 3.0\n", "neutral foot place"),
            ("[network]\nworking_at = 12\n", "network.working_at (12)"),
            (
                "[restart.processes.leg-L9]\nrespawn = true\n",
                "unknown process `leg-L9`",
            ),
            (
                "[restart.processes.main]\nrestart_delay_s = nan\n",
                "restart.processes.main.restart_delay_s",
            ),
        ] {
            let c: StackConfig = toml::from_str(text).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(key), "`{key}` not in: {e}");
        }
        let mut c = StackConfig::default();
        c.sensors.range[Channel::Ankle.index()] = [0.01, 0.01];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("sensors.range for ankle"), "{e}");
        let mut c = StackConfig::default();
        c.motor.limits_rad[1] = [1.0, -1.0];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("motor.limits_rad for the shoulder"), "{e}");
    }

    #[test]
    fn a_process_of_its_own_overrides_the_default_restart_policy_where_it_says() {
        let c: StackConfig = toml::from_str(
            "[restart]\nrespawn = true\nmax_restarts = 2\n[restart.processes.leg-L2]\nrespawn = false\n",
        )
        .unwrap();
        c.validate().unwrap();
        let l2 = c.restart.of("leg-L2");
        let main = c.restart.of("main");
        assert!(!l2.respawn && main.respawn);
        assert_eq!((l2.max_restarts, main.max_restarts), (2, 2));
        assert_eq!(l2.restart_delay_s, RestartParams::default().restart_delay_s);
    }

    #[test]
    fn defaults_are_valid_and_a_file_overrides_only_what_it_names() {
        let d = StackConfig::default();
        d.validate().unwrap();
        assert_eq!(d.rates.steps_per_frame(), 5);
        let c: StackConfig = toml::from_str("[gait]\nstride_m = 0.04\n").unwrap();
        assert_eq!(c.gait.stride_m, 0.04);
        assert_eq!(c.gait.cycle_s, d.gait.cycle_s);
    }

    #[test]
    fn an_unknown_key_is_an_error_that_names_it() {
        let err = toml::from_str::<StackConfig>("[gait]\nstrid = 0.04\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("strid"), "{err}");
    }

    #[test]
    fn rates_that_do_not_divide_are_rejected() {
        let mut c = StackConfig::default();
        c.rates.sensor_hz = 300;
        assert!(c.validate().unwrap_err().to_string().contains("sensor_hz"));
    }

    #[test]
    fn a_slip_window_or_keep_out_that_is_not_a_time_or_distance_is_rejected() {
        let mut c = StackConfig::default();
        c.gait.slip_window_s = 0.0;
        assert!(c.validate().unwrap_err().to_string().contains("gait.slip_window_s"));
        let mut c = StackConfig::default();
        c.gait.known_hole_keep_out_m = f32::NAN;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("gait.known_hole_keep_out_m")
        );
    }

    #[test]
    fn a_physics_margin_that_is_not_within_a_frame_is_rejected() {
        for bad in [f64::NAN, -1.0, 5.0, 7.5] {
            let mut c = StackConfig::default();
            c.timing.paced_physics_margin_ms = bad;
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains("timing.paced_physics_margin_ms"), "{bad}: {e}");
        }
        let mut c = StackConfig::default();
        c.timing.paced_physics_margin_ms = 4.9;
        c.validate().unwrap();
        c.timing.wake_ahead_us = 5000;
        assert!(c.validate().unwrap_err().to_string().contains("timing.wake_ahead_us"));
        (c.timing.wake_ahead_us, c.timing.wake_window_us) = (3000, 2500);
        assert!(c.validate().unwrap_err().to_string().contains("together"));
        (c.timing.wake_ahead_us, c.timing.wake_window_us) = (150, 300);
        c.validate().unwrap();
    }
}
