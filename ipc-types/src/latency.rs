//! Latency samples measured inside the stack, and their percentiles.
//!
//! A sample is the CLOCK_MONOTONIC time at which a process took an answer in, minus the
//! `mono_ns` of the sensor frame the answer was computed from (every process on one host shares
//! that clock): body-sim records the servo loop (sensor frame → servo command), main-proc the
//! upward path (sensor frame → leg status). Each keeps its samples in memory (16 bytes each) and
//! writes them at exit as CSV (`sim_time_ns,leg,latency_ns`), so that a reader can skip the
//! start-up by simulation time.

use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::monotonic_ns;

/// The CSV header of a latency log.
pub const LATENCY_LOG_HEADER: &str = "sim_time_ns,leg,latency_ns";

/// One latency sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencySample {
    /// Simulation time of the sensor frame the answer belongs to.
    pub sim_time_ns: u64,
    /// The leg that answered.
    pub leg: u8,
    pub latency_ns: u64,
}

/// Why a latency log could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LatencyLogError {
    #[error("cannot read latency log {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("cannot write latency log {path}: {source}")]
    Write { path: String, source: std::io::Error },
    #[error("latency log {path}, line {line}: expected `{LATENCY_LOG_HEADER}` numbers, got `{text}`")]
    Malformed { path: String, line: usize, text: String },
}

/// The samples of one path, kept in memory until the process exits.
#[derive(Debug, Default)]
pub struct LatencyLog {
    /// Where to write them; `None`: not recording.
    path: Option<PathBuf>,
    samples: Vec<LatencySample>,
}

/// Simulated seconds of samples a log reserves room for when the run has no duration.
pub const RESERVE_S: f64 = 60.0;

impl LatencyLog {
    /// How many samples a run of `duration_s` (or [`RESERVE_S`]) at `frame_hz` frames a second
    /// with `legs` leg-procs records: one per leg and frame.
    pub fn expected_samples(duration_s: Option<f64>, frame_hz: u32, legs: usize) -> usize {
        (duration_s.unwrap_or(RESERVE_S) * frame_hz as f64) as usize * legs
    }

    /// A log written to `path` at exit, with room for `expected` samples reserved up front (so
    /// recording does not reallocate during a run of the expected length); nothing if `None`.
    pub fn new(path: Option<PathBuf>, expected: usize) -> Self {
        let samples = if path.is_some() {
            Vec::with_capacity(expected)
        } else {
            Vec::new()
        };
        LatencyLog { path, samples }
    }

    /// True if samples are kept.
    pub fn is_recording(&self) -> bool {
        self.path.is_some()
    }

    /// Records an answer taken in now to the frame published at `frame_mono_ns`.
    pub fn record_now(&mut self, sim_time_ns: u64, leg: u8, frame_mono_ns: u64) {
        if self.is_recording() {
            self.record(sim_time_ns, leg, frame_mono_ns, monotonic_ns());
        }
    }

    /// Records an answer taken in at `received_mono_ns` to the frame published at
    /// `frame_mono_ns` (a frame stamp of 0, or one later than the receipt, is no measurement).
    pub fn record(&mut self, sim_time_ns: u64, leg: u8, frame_mono_ns: u64, received_mono_ns: u64) {
        if !self.is_recording() || frame_mono_ns == 0 || received_mono_ns < frame_mono_ns {
            return;
        }
        self.samples.push(LatencySample {
            sim_time_ns,
            leg,
            latency_ns: received_mono_ns - frame_mono_ns,
        });
    }

    pub fn samples(&self) -> &[LatencySample] {
        &self.samples
    }

    /// Writes the samples to the log's file (nothing if not recording).
    pub fn write(&self) -> Result<(), LatencyLogError> {
        let Some(path) = &self.path else { return Ok(()) };
        let err = |source| LatencyLogError::Write {
            path: path.display().to_string(),
            source,
        };
        let file = std::fs::File::create(path).map_err(err)?;
        let mut w = BufWriter::new(file);
        writeln!(w, "{LATENCY_LOG_HEADER}").map_err(err)?;
        for s in &self.samples {
            writeln!(w, "{},{},{}", s.sim_time_ns, s.leg, s.latency_ns).map_err(err)?;
        }
        w.flush().map_err(err)
    }

    /// Reads a log written by [`Self::write`].
    pub fn read(path: &Path) -> Result<Vec<LatencySample>, LatencyLogError> {
        let shown = || path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| LatencyLogError::Read { path: shown(), source })?;
        let mut samples = Vec::new();
        for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
            let line = line.map_err(|source| LatencyLogError::Read { path: shown(), source })?;
            if i == 0 && line == LATENCY_LOG_HEADER {
                continue;
            }
            let mut fields = line.split(',').map(|f| f.trim().parse::<u64>());
            match (fields.next(), fields.next(), fields.next(), fields.next()) {
                (Some(Ok(sim_time_ns)), Some(Ok(leg)), Some(Ok(latency_ns)), None) if leg < 256 => {
                    samples.push(LatencySample {
                        sim_time_ns,
                        leg: leg as u8,
                        latency_ns,
                    })
                }
                _ => {
                    return Err(LatencyLogError::Malformed {
                        path: shown(),
                        line: i + 1,
                        text: line,
                    });
                }
            }
        }
        Ok(samples)
    }
}

/// Percentiles of a set of latencies (nearest rank: the smallest value with at least that share
/// of the samples at or below it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Percentiles {
    pub samples: usize,
    pub p50_ns: u64,
    pub p90_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
}

impl Percentiles {
    /// The percentiles of `values` (sorted in place); `None` for no values.
    pub fn of(values: &mut [u64]) -> Option<Percentiles> {
        if values.is_empty() {
            return None;
        }
        values.sort_unstable();
        let n = values.len();
        // Rank ceil(n * per_mille / 1000), 1-based, in integers.
        let at = |per_mille: usize| values[(n * per_mille).div_ceil(1000).clamp(1, n) - 1];
        Some(Percentiles {
            samples: n,
            p50_ns: at(500),
            p90_ns: at(900),
            p99_ns: at(990),
            p999_ns: at(999),
            max_ns: values[n - 1],
        })
    }

    /// The five figures in order p50, p90, p99, p99.9, max (ns).
    pub fn figures(&self) -> [u64; 5] {
        [self.p50_ns, self.p90_ns, self.p99_ns, self.p999_ns, self.max_ns]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_take_the_nearest_rank() {
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        let p = Percentiles::of(&mut v).unwrap();
        assert_eq!(p.figures(), [500, 900, 990, 999, 1000]);
        assert_eq!(p.samples, 1000);

        let mut v = vec![7];
        assert_eq!(Percentiles::of(&mut v).unwrap().figures(), [7; 5]);

        // 10 values: p50 is the 5th, p90 the 9th, p99 and p99.9 the 10th.
        let mut v: Vec<u64> = (10..=100).step_by(10).collect();
        assert_eq!(Percentiles::of(&mut v).unwrap().figures(), [50, 90, 100, 100, 100]);

        // One outlier among 2000 shows in max and, at rank 1999, not in p99.9.
        let mut v = vec![5u64; 2000];
        v[17] = 1_000_000;
        let p = Percentiles::of(&mut v).unwrap();
        assert_eq!(p.figures(), [5, 5, 5, 5, 1_000_000]);

        assert_eq!(Percentiles::of(&mut []), None);
    }

    #[test]
    fn a_log_round_trips_through_its_file_and_bad_lines_are_named() {
        let path = std::env::temp_dir().join(format!("hannibal-latency-{}.csv", std::process::id()));
        let mut log = LatencyLog::new(Some(path.clone()), 4);
        log.record(5_000_000, 2, 1_000, 4_500);
        log.record(5_000_000, 3, 0, 4_500); // no frame stamp: not a measurement
        log.record(5_000_000, 3, 9_000, 4_500); // receipt before the frame: not a measurement
        log.record(10_000_000, 5, 2_000, 2_100);
        log.write().unwrap();
        let back = LatencyLog::read(&path).unwrap();
        assert_eq!(back, log.samples());
        assert_eq!(back.iter().map(|s| s.latency_ns).collect::<Vec<_>>(), vec![3_500, 100]);

        std::fs::write(&path, format!("{LATENCY_LOG_HEADER}\n1,2,3\n4,five,6\n")).unwrap();
        let err = LatencyLog::read(&path).unwrap_err().to_string();
        assert!(err.contains("line 3") && err.contains("4,five,6"), "{err}");
        let _ = std::fs::remove_file(&path);

        let mut off = LatencyLog::new(None, 10);
        off.record(1, 1, 1, 2);
        assert!(off.samples().is_empty());
        off.write().unwrap();
    }
}
