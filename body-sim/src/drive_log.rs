//! The drives of a run, frame by frame, and the physics bound they give.
//!
//! body-sim can record what every joint was driven with in each frame (the duty cycles of the
//! leg-procs' servo commands, or no drive for a silent leg) and the body's place after the last
//! frame (`--record-drives FILE`). Replaying such a log ([`replay`], `body-sim --replay-drives
//! FILE`) steps the same world with the same drives and no other process: the physics is
//! deterministic, so a replay of a lockstep run steps exactly that run's physics (and ends at its
//! place), and its wall time is the bound on how fast body-sim could run the walk if talking to
//! the other processes cost nothing.
//!
//! The file is text: a header line naming the format and the world, one line per frame (the frame
//! number, then the leg-major hip, shoulder and knee drive of every leg: a duty cycle, `off` for no
//! drive, `sheared` for a sheared shaft), and an `end` line with the body's final place.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ipc_types::{LEG_COUNT, Leg};
use robot_model::{StackConfig, World};
use serde::Serialize;

use crate::hexapod::Hexapod;
use crate::motor::JointDrive;
use crate::sensors::SensorPipeline;
use crate::truth::TruthTracker;

/// Every joint's drive in one frame, leg-major.
pub type FrameDrives = [[JointDrive; 3]; LEG_COUNT];

const HEADER: &str = "# hannibal drive log v1, world";

/// What is wrong with a drive log.
#[derive(Debug, thiserror::Error)]
pub enum DriveLogError {
    #[error("cannot read drive log {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("cannot write drive log {path}: {source}")]
    Write { path: String, source: std::io::Error },
    #[error("drive log {path}, line {line}: {detail}")]
    Malformed { path: String, line: usize, detail: String },
    #[error("drive log {path} was recorded on world `{recorded}`, not on `{given}`")]
    OtherWorld {
        path: String,
        recorded: String,
        given: String,
    },
}

/// The drives of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DriveLog {
    /// The world the run walked (by name).
    pub world: String,
    pub frames: Vec<FrameDrives>,
    /// The body's place after the last frame's physics, if the run ended cleanly.
    pub final_position: Option<[f32; 3]>,
}

impl DriveLog {
    pub fn new(world: &str) -> Self {
        DriveLog {
            world: world.to_string(),
            ..Default::default()
        }
    }

    pub fn to_text(&self) -> String {
        let mut out = format!("{HEADER} {}\n", self.world);
        for (n, frame) in self.frames.iter().enumerate() {
            let _ = write!(out, "{}", n + 1);
            for drive in frame.iter().flatten() {
                match drive {
                    JointDrive::Duty(d) => {
                        let _ = write!(out, ",{d}");
                    }
                    JointDrive::Unpowered => out.push_str(",off"),
                    JointDrive::Sheared => out.push_str(",sheared"),
                }
            }
            out.push('\n');
        }
        if let Some([x, y, z]) = self.final_position {
            let _ = writeln!(out, "end,{x},{y},{z}");
        }
        out
    }

    pub fn write(&self, path: &Path) -> Result<(), DriveLogError> {
        std::fs::write(path, self.to_text()).map_err(|source| DriveLogError::Write {
            path: path.display().to_string(),
            source,
        })
    }

    pub fn read(path: &Path) -> Result<Self, DriveLogError> {
        let text = std::fs::read_to_string(path).map_err(|source| DriveLogError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text).map_err(|(line, detail)| DriveLogError::Malformed {
            path: path.display().to_string(),
            line,
            detail,
        })
    }

    /// Parses a log's text; an error names the line (from 1) and what is wrong with it.
    pub fn parse(text: &str) -> Result<Self, (usize, String)> {
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
        let world = match lines.next() {
            Some((_, l)) if l.starts_with(HEADER) => l[HEADER.len()..].trim().to_string(),
            _ => {
                return Err((
                    1,
                    format!("not a drive log (the first line must start with `{HEADER}`)"),
                ));
            }
        };
        let mut log = DriveLog::new(&world);
        for (n, line) in lines {
            if line.is_empty() {
                continue;
            }
            if log.final_position.is_some() {
                return Err((n, "a line after the `end` line".into()));
            }
            let cells: Vec<&str> = line.split(',').collect();
            if cells[0] == "end" {
                let place: Vec<f32> = cells[1..].iter().filter_map(|c| c.parse().ok()).collect();
                match place[..] {
                    [x, y, z] if cells.len() == 4 && place.iter().all(|v| v.is_finite()) => {
                        log.final_position = Some([x, y, z]);
                    }
                    _ => return Err((n, format!("`end` takes the body's x, y, z, not `{line}`"))),
                }
                continue;
            }
            let frame: usize = cells[0]
                .parse()
                .map_err(|_| (n, format!("`{}` is not a frame number", cells[0])))?;
            if frame != log.frames.len() + 1 {
                return Err((n, format!("frame {frame} where frame {} was due", log.frames.len() + 1)));
            }
            if cells.len() != 1 + 3 * LEG_COUNT {
                return Err((
                    n,
                    format!("{} drives where a frame has {}", cells.len() - 1, 3 * LEG_COUNT),
                ));
            }
            let mut drives = [[JointDrive::Unpowered; 3]; LEG_COUNT];
            for (k, cell) in cells[1..].iter().enumerate() {
                drives[k / 3][k % 3] = match *cell {
                    "off" => JointDrive::Unpowered,
                    "sheared" => JointDrive::Sheared,
                    d => match d.parse::<f32>() {
                        Ok(v) if (-1.0..=1.0).contains(&v) => JointDrive::Duty(v),
                        _ => {
                            return Err((
                                n,
                                format!(
                                    "{} {}: `{d}` is not a duty cycle in [-1, 1], `off` or `sheared`",
                                    Leg::ALL[k / 3],
                                    ["hip", "shoulder", "knee"][k % 3]
                                ),
                            ));
                        }
                    },
                };
            }
            log.frames.push(drives);
        }
        Ok(log)
    }
}

/// Records a run's drives and writes them where asked when the run ends.
#[derive(Debug)]
pub struct DriveRecorder {
    path: PathBuf,
    log: DriveLog,
}

impl DriveRecorder {
    pub fn new(path: PathBuf, world: &World) -> Self {
        DriveRecorder {
            path,
            log: DriveLog::new(&world.name),
        }
    }

    pub fn record(&mut self, drives: &FrameDrives) {
        self.log.frames.push(*drives);
    }

    /// Writes the log, ending at the body's place `final_position`.
    pub fn finish(mut self, final_position: [f32; 3]) -> Result<(), DriveLogError> {
        self.log.final_position = Some(final_position);
        self.log.write(&self.path)
    }
}

/// What a replay measured.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayFigures {
    pub frames: usize,
    pub physics_steps: u64,
    pub solver_iterations: usize,
    pub sim_seconds: f64,
    /// All of body-sim's work but talking: the physics steps, the sensor pipeline and ground
    /// truth (s of wall time).
    pub wall_seconds: f64,
    /// The physics steps alone (s of wall time).
    pub physics_seconds: f64,
    /// Simulated over wall seconds, all of body-sim's work.
    pub real_time_factor: f64,
    /// Simulated over wall seconds, the physics alone.
    pub physics_real_time_factor: f64,
    /// Mean wall time of one physics step (µs).
    pub physics_step_us: f64,
    /// Mean number of collider pairs in contact per step.
    pub contact_pairs: f64,
    /// The body's place after the last frame, and the recorded run's.
    pub final_position: [f32; 3],
    pub recorded_final_position: Option<[f32; 3]>,
    /// How far the replay ended from the recorded run (m); 0 when the physics is the run's.
    pub distance_from_recorded_m: Option<f32>,
}

/// Steps `world` with the drives of `log`, as body-sim does but with no other process, and times
/// it. `seed` drives the sensor pipeline (its cost, not the physics).
pub fn replay(world: &World, config: &StackConfig, seed: u64, log: &DriveLog) -> ReplayFigures {
    let mut hexapod = Hexapod::new(world, config);
    let mut sensors = SensorPipeline::new(&config.sensors, &config.rates, seed);
    let mut truth = TruthTracker::default();
    let steps_per_frame = config.rates.steps_per_frame();
    let stiffness = config.sensors.ankle_stiffness_n_m;
    let (mut physics, mut contact_pairs, mut steps) = (Duration::ZERO, 0u64, 0u64);
    let started = Instant::now();
    for drives in &log.frames {
        for _ in 0..steps_per_frame {
            let t0 = Instant::now();
            hexapod.step(drives);
            physics += t0.elapsed();
            contact_pairs += hexapod.contact_pairs() as u64;
            sensors.sense_analog(&hexapod);
            steps += 1;
        }
        // The frame body-sim would send: every leg's counts, the inclinometer, ground truth.
        std::hint::black_box(sensors.read_frame(&hexapod, stiffness));
        let [roll, pitch, _] = hexapod.body_roll_pitch_yaw().map(f32::to_degrees);
        let feet = std::array::from_fn(|i| hexapod.foot_world(Leg::ALL[i]));
        let t = steps as f64 * config.rates.physics_dt();
        let x = hexapod.body_pose().0[0];
        truth.observe(world, t, x, roll, pitch, hexapod.body_touches_ground(), &feet);
    }
    let wall = started.elapsed().as_secs_f64().max(1e-9);
    let physics = physics.as_secs_f64().max(1e-9);
    let sim = steps as f64 * config.rates.physics_dt();
    let final_position = hexapod.body_pose().0;
    let distance = log.final_position.map(|r| {
        let d: f32 = (0..3).map(|k| (final_position[k] - r[k]).powi(2)).sum();
        d.sqrt()
    });
    ReplayFigures {
        frames: log.frames.len(),
        physics_steps: steps,
        solver_iterations: config.body.solver_iterations,
        sim_seconds: sim,
        wall_seconds: wall,
        physics_seconds: physics,
        real_time_factor: sim / wall,
        physics_real_time_factor: sim / physics,
        physics_step_us: physics / steps.max(1) as f64 * 1e6,
        contact_pairs: contact_pairs as f64 / steps.max(1) as f64,
        final_position,
        recorded_final_position: log.final_position,
        distance_from_recorded_m: distance,
    }
}

/// Checks that `log` was recorded on `world`.
pub fn check_world(log: &DriveLog, world: &World, path: &Path) -> Result<(), DriveLogError> {
    if log.world == world.name {
        Ok(())
    } else {
        Err(DriveLogError::OtherWorld {
            path: path.display().to_string(),
            recorded: log.world.clone(),
            given: world.name.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A made-up walk: every joint swings, one leg goes limp for a while.
    fn drives_of(frame: usize) -> FrameDrives {
        std::array::from_fn(|leg| {
            std::array::from_fn(|joint| {
                if leg == 2 && (40..60).contains(&frame) {
                    JointDrive::Unpowered
                } else {
                    let phase = frame as f32 * 0.05 + leg as f32 + joint as f32 * 0.3;
                    JointDrive::Duty(0.4 * phase.sin())
                }
            })
        })
    }

    #[test]
    fn a_log_survives_its_text_form_exactly() {
        let mut log = DriveLog::new("default");
        log.frames = (0..50).map(drives_of).collect();
        log.frames[3][1][2] = JointDrive::Sheared;
        log.final_position = Some([0.123_456_7, -1e-7, 0.1]);
        assert_eq!(DriveLog::parse(&log.to_text()).unwrap(), log);
    }

    /// `text` with cell `cell` of line `line` (from 1) set to `value`.
    fn with_cell(text: &str, line: usize, cell: usize, value: &str) -> String {
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let mut cells: Vec<&str> = lines[line - 1].split(',').collect();
        cells[cell] = value;
        lines[line - 1] = cells.join(",");
        lines.join("\n")
    }

    #[test]
    fn a_malformed_log_names_the_line_and_what_is_wrong() {
        let mut log = DriveLog::new("default");
        log.frames = (0..3).map(drives_of).collect();
        let good = log.to_text();
        let cases = [
            (
                good.replacen("# hannibal", "# other", 1),
                1,
                "not a drive log".to_string(),
            ),
            (with_cell(&good, 3, 0, "7"), 3, "frame 7 where frame 2 was due".into()),
            (
                with_cell(&good, 3, 0, "2,0.5"),
                3,
                "19 drives where a frame has 18".into(),
            ),
            (
                with_cell(&good, 2, 1, "NaN"),
                2,
                "L1 hip: `NaN` is not a duty cycle".into(),
            ),
            (
                with_cell(&good, 4, 18, "1.5"),
                4,
                "R3 knee: `1.5` is not a duty cycle".into(),
            ),
            (format!("{good}end,1,2\n"), 5, "`end` takes".into()),
            (format!("{good}end,1,2,3\n4,x\n"), 6, "after the `end` line".into()),
        ];
        for (text, line, what) in cases {
            let (l, detail) = DriveLog::parse(&text).unwrap_err();
            assert_eq!(l, line, "{detail}");
            assert!(detail.contains(&what), "{detail}");
        }
    }

    #[test]
    fn a_replay_steps_the_same_physics_as_the_run_it_recorded() {
        let world = World::builtin_default();
        let config = StackConfig::default();
        let mut hexapod = Hexapod::new(&world, &config);
        let mut log = DriveLog::new(&world.name);
        for frame in 0..150 {
            let drives = drives_of(frame);
            for _ in 0..config.rates.steps_per_frame() {
                hexapod.step(&drives);
            }
            log.frames.push(drives);
        }
        let moved = hexapod.body_pose().0;
        log.final_position = Some(moved);
        let replayed = replay(&world, &config, 7, &log);
        assert_eq!(replayed.final_position, moved);
        assert_eq!(replayed.distance_from_recorded_m, Some(0.0));
        assert_eq!(replayed.physics_steps, 150 * config.rates.steps_per_frame() as u64);
        assert!(replayed.contact_pairs > 0.0, "the feet touch the ground");
        // The same drives one frame late end elsewhere: the comparison can fail.
        let mut late = log.clone();
        late.frames.insert(0, [[JointDrive::Unpowered; 3]; LEG_COUNT]);
        late.frames.pop();
        assert!(replay(&world, &config, 7, &late).distance_from_recorded_m.unwrap() > 0.0);
    }
}
