//! The low-level fault-tolerance network of every leg (DESIGN §6, paper §7.1 to §7.4), closed loop
//! in one process (`system_tests::walk_with`): faults are injected into the sensor pipeline as
//! body-sim injects them, and every verdict is scored against the faults in truth, in simulation
//! time. Each test prints its measured latencies.

use ipc_types::msg::FaultTarget;
use ipc_types::{CHANNELS_PER_LEG, Channel, FaultMode, LEG_COUNT, Leg};
use robot_model::schedule::ScheduledFault;
use robot_model::{StackConfig, World};
use system_tests::{CONTACT_TRUTH_M, LegFrame, Outcome, in_parallel, sensor_fault_at, walk_with};

fn flat() -> World {
    World::parse(include_str!("../../worlds/flat.toml"), "flat.toml").unwrap()
}

fn default_world() -> World {
    World::parse(include_str!("../../worlds/default.toml"), "default.toml").unwrap()
}

fn inject(at_s: f64, leg: Leg, channel: Channel, mode: FaultMode, value: Option<f32>) -> ScheduledFault {
    sensor_fault_at(at_s, leg, channel, Some((mode, value)))
}

fn clear(at_s: f64, leg: Leg, channel: Channel) -> ScheduledFault {
    sensor_fault_at(at_s, leg, channel, None)
}

/// A change of a sensor's injury state, at the frame it was decided on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Verdict {
    sim_s: f64,
    /// The walker's step-cycle clock then.
    cycle: f64,
    leg: Leg,
    channel: Channel,
    broken: bool,
    /// Truth had a fault on the channel then.
    faulty: bool,
}

/// What a walk's networks said, scored against truth.
#[derive(Default)]
struct Scored {
    verdicts: Vec<Verdict>,
    /// The walker's step-cycle clock at each 5 ms of simulation time (to turn times into cycles).
    clock: Vec<(f64, f64)>,
    /// Touch-downs decided (a foot's ground contact going on), and how many with the true foot,
    /// on open ground, more than `CONTACT_TRUTH_M` above it.
    touch_downs: [u32; LEG_COUNT],
    early_touch_downs: [u32; LEG_COUNT],
    /// Frames the step-in-hole virtual sensor said "in a hole" with the true foot on open ground
    /// within `CONTACT_TRUTH_M` of it.
    false_hole_frames: [u32; LEG_COUNT],
    /// Worst |recalibrated offset − true offset| (counts) per leg and channel, from `judge_from_s`.
    worst_offset_error: [[f32; CHANNELS_PER_LEG]; LEG_COUNT],
}

impl Scored {
    fn false_alarms(&self) -> impl Iterator<Item = &Verdict> {
        self.verdicts.iter().filter(|v| v.broken && !v.faulty)
    }

    /// The first verdict of `channel` of `leg` (broken, or working again) at or after `from_s`.
    fn first(&self, leg: Leg, channel: Channel, broken: bool, from_s: f64) -> Option<Verdict> {
        self.verdicts
            .iter()
            .find(|v| v.leg == leg && v.channel == channel && v.broken == broken && v.sim_s >= from_s)
            .copied()
    }

    /// The step-cycle clock at `sim_s`.
    fn cycle_at(&self, sim_s: f64) -> f64 {
        self.clock
            .iter()
            .find(|(t, _)| *t >= sim_s - 1e-9)
            .map_or(0.0, |(_, c)| *c)
    }
}

/// Walks `world` with `faults`, scoring every leg's verdicts and virtual sensors; offsets are
/// judged from `judge_offsets_from_s`.
fn walk_scored(
    world: &World,
    config: &StackConfig,
    seconds: f64,
    seed: u64,
    faults: &[ScheduledFault],
    judge_offsets_from_s: f64,
) -> (Outcome, Scored) {
    let mut s = Scored::default();
    let mut broken = [0u16; LEG_COUNT];
    let mut contact = [false; LEG_COUNT];
    let outcome = walk_with(world, config, seconds, seed, faults, &mut |f: &LegFrame| {
        let i = f.leg.index();
        if i == 0 {
            s.clock.push((f.sim_s, f.cycle_clock));
        }
        let changed = f.out.broken_channels ^ broken[i];
        for c in (0..CHANNELS_PER_LEG).filter(|c| changed >> c & 1 == 1) {
            s.verdicts.push(Verdict {
                sim_s: f.sim_s,
                cycle: f.cycle_clock,
                leg: f.leg,
                channel: Channel::ALL[c],
                broken: f.out.broken_channels >> c & 1 == 1,
                faulty: f.faulty[c],
            });
        }
        broken[i] = f.out.broken_channels;
        if f.out.ground_contact && !contact[i] {
            s.touch_downs[i] += 1;
            if f.true_clearance_m.is_some_and(|h| h > CONTACT_TRUTH_M) {
                s.early_touch_downs[i] += 1;
            }
        }
        contact[i] = f.out.ground_contact;
        if f.out.step_in_hole && f.true_clearance_m.is_some_and(|h| h < CONTACT_TRUTH_M) {
            s.false_hole_frames[i] += 1;
        }
        if f.sim_s >= judge_offsets_from_s {
            for c in 0..CHANNELS_PER_LEG {
                let e = (f.out.offset_counts[c] - f.true_offset_counts[c]).abs();
                s.worst_offset_error[i][c] = s.worst_offset_error[i][c].max(e);
            }
        }
    });
    (outcome, s)
}

/// A latency as "N.NN step cycles (S.SSS s)".
fn latency(l: Option<(f64, f64)>) -> String {
    l.map_or("never".into(), |(c, s)| format!("{c:.2} step cycles ({s:.3} s)"))
}

/// No false alarm: fault-free walking with the default sensor model on every leg, holes and the
/// cliff included, over 300 step cycles and several seeds. No sensor is declared broken, no
/// touch-down is decided with the foot in the air, and the step-in-hole sensor never calls open
/// ground a hole. The default world's seed 10 guards a false lesion: a foot that could not lift
/// (a neighbour slipped and the body leaned on it) was caught, and the swing it went on with
/// from the ground was judged as the end of the lift that had failed.
#[test]
fn no_sensor_is_declared_broken_in_fault_free_walking() {
    let runs = vec![
        (flat(), 160.0, 11u64),
        (flat(), 160.0, 12),
        (default_world(), 60.0, 1),
        (default_world(), 60.0, 2),
        (default_world(), 60.0, 10),
    ];
    let results = in_parallel(runs, |(world, seconds, seed)| {
        let (o, s) = walk_scored(&world, &StackConfig::default(), seconds, seed, &[], 10.0);
        (seed, o, s)
    });
    let mut cycles = 0;
    for (seed, o, s) in &results {
        let worst = s.worst_offset_error.iter().flatten().fold(0.0f32, |a, b| a.max(*b));
        eprintln!(
            "seed {seed}: {} step cycles, {} touch-downs, {} early, {} false hole frames, {} verdicts, worst offset error {worst:.1} counts",
            o.walker.step_cycles,
            s.touch_downs.iter().sum::<u32>(),
            s.early_touch_downs.iter().sum::<u32>(),
            s.false_hole_frames.iter().sum::<u32>(),
            s.verdicts.len()
        );
        assert!(!o.truth.fell, "seed {seed} fell");
        assert_eq!(s.false_alarms().count(), 0, "seed {seed}: {:?}", s.verdicts);
        assert!(
            o.lesion_events.is_empty(),
            "seed {seed}: a false lesion: {:?}",
            o.lesion_events
        );
        assert_eq!(s.early_touch_downs.iter().sum::<u32>(), 0, "seed {seed}");
        assert_eq!(s.false_hole_frames.iter().sum::<u32>(), 0, "seed {seed}");
        cycles += o.walker.step_cycles;
    }
    assert!(cycles >= 300, "{cycles} step cycles");
}

/// One local failure (or two) on one leg: every failed sensor declared broken within a step
/// cycle of its injection, no healthy sensor declared broken, the ground contact right
/// throughout (masking), and each declared working again within a step cycle of its clear
/// (reintegration). On L1, a rear leg and a right leg: the network runs the same on every leg.
#[test]
fn local_failures_are_detected_masked_and_reintegrated_on_every_kind_of_leg() {
    use Channel::*;
    use FaultMode::*;
    let (inject_s, clear_s, seconds) = (6.0, 14.0, 18.0);
    // (name, faults as (channel, mode, value, delay after inject_s in step cycles)).
    type Case = (&'static str, Vec<(Channel, FaultMode, Option<f32>, f64)>);
    let cases: Vec<Case> = vec![
        ("force disconnected", vec![(ShoulderForce, Disconnect, None, 0.0)]),
        ("ankle disconnected", vec![(Ankle, Disconnect, None, 0.0)]),
        ("velocity disconnected", vec![(ShoulderVel, Disconnect, None, 0.0)]),
        ("force stuck", vec![(ShoulderForce, Stuck, None, 0.0)]),
        ("velocity stuck", vec![(KneeVel, Stuck, None, 0.0)]),
        (
            "force and ankle together",
            vec![(ShoulderForce, Disconnect, None, 0.0), (Ankle, Disconnect, None, 0.0)],
        ),
        (
            "force, then ankle two step cycles later",
            vec![(ShoulderForce, Disconnect, None, 0.0), (Ankle, Disconnect, None, 2.0)],
        ),
    ];
    let nominal_cycle_s = 1.07;
    let mut runs = Vec::new();
    for leg in [Leg::L1, Leg::R3, Leg::R1] {
        for (name, faults) in &cases {
            runs.push((leg, *name, faults.clone()));
        }
    }
    let results = in_parallel(runs, |(leg, name, faults)| {
        let schedule: Vec<ScheduledFault> = faults
            .iter()
            .map(|&(c, m, v, delay)| inject(inject_s + delay * nominal_cycle_s, leg, c, m, v))
            .chain(faults.iter().map(|&(c, ..)| clear(clear_s, leg, c)))
            .collect();
        let mut schedule = schedule;
        schedule.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let (o, s) = walk_scored(&flat(), &StackConfig::default(), seconds, 3, &schedule, 0.0);
        (leg, name, faults, schedule, o, s)
    });
    for (leg, name, faults, schedule, o, s) in &results {
        for &(channel, ..) in faults.iter() {
            let at = schedule
                .iter()
                .find(|e| e.request.target == FaultTarget::Channel(channel) && e.at_s < clear_s)
                .unwrap()
                .at_s;
            let broken = s.first(*leg, channel, true, at);
            let working = s.first(*leg, channel, false, clear_s);
            // Latencies in step cycles of the walk (a pause lengthens a cycle), and seconds.
            let cycles = |v: Option<Verdict>, from: f64| v.map(|v| (v.cycle - s.cycle_at(from), v.sim_s - from));
            let (detected, repaired) = (cycles(broken, at), cycles(working, clear_s));
            eprintln!(
                "{leg} {name}: {channel} broken after {} and working again {} after its clear",
                latency(detected),
                latency(repaired)
            );
            let (d, _) = detected.unwrap_or_else(|| panic!("{leg} {name}: {channel} never declared broken"));
            assert!(d <= 1.0, "{leg} {name}: {channel} broken {d:.2} step cycles after");
            let (r, _) = repaired.unwrap_or_else(|| panic!("{leg} {name}: {channel} never working again"));
            assert!(r <= 1.0, "{leg} {name}: {channel} working {r:.2} step cycles after");
        }
        assert!(o.walker.step_cycles > 10, "{leg} {name}: the walk went on");
        assert_eq!(s.false_alarms().count(), 0, "{leg} {name}: {:?}", s.verdicts);
        assert_eq!(
            s.early_touch_downs.iter().sum::<u32>(),
            0,
            "{leg} {name}: early touch-downs"
        );
        // The step-in-hole sensor is right throughout, and the walk takes no landing for a
        // perched foot, also where two of the three ground-contact sensors are lost (at once, or
        // one after the other) and the position sensor decides alone.
        let holes = s.false_hole_frames.iter().sum::<u32>();
        eprintln!(
            "{leg} {name}: {holes} frames of a false hole, {} false findings",
            o.false_findings().count()
        );
        assert_eq!(holes, 0, "{leg} {name}: false holes");
        assert_eq!(o.false_findings().count(), 0, "{leg} {name}: false findings");
        assert!(!o.truth.fell, "{leg} {name}: fell");
    }
}

/// Transient errors (paper §7.3.1, retry): a sensor giving one erroneous reading in fifty is
/// never declared broken and the virtual sensors stay right; one giving every other reading
/// wrong is declared broken within a step cycle.
#[test]
fn rare_erroneous_readings_are_retried_and_frequent_ones_are_a_broken_sensor() {
    use Channel::*;
    let (inject_s, seconds) = (4.0, 24.0);
    let mut runs = Vec::new();
    for (leg, channel) in [(Leg::L2, ShoulderForce), (Leg::R3, Ankle), (Leg::L1, HipVel)] {
        for p in [0.02f32, 0.5] {
            runs.push((leg, channel, p));
        }
    }
    let results = in_parallel(runs, |(leg, channel, p)| {
        let faults = [inject(inject_s, leg, channel, FaultMode::Noise, Some(p))];
        let (o, s) = walk_scored(&flat(), &StackConfig::default(), seconds, 5, &faults, 0.0);
        (leg, channel, p, o, s)
    });
    for (leg, channel, p, o, s) in &results {
        let broken = s.first(*leg, *channel, true, inject_s);
        let detected = broken.map(|v| (v.cycle - s.cycle_at(inject_s), v.sim_s - inject_s));
        eprintln!(
            "{leg} {channel} noise {p}: broken after {}, {} verdicts, {} early touch-downs, {} false hole frames",
            latency(detected),
            s.verdicts.len(),
            s.early_touch_downs.iter().sum::<u32>(),
            s.false_hole_frames.iter().sum::<u32>()
        );
        if *p < 0.1 {
            assert!(s.verdicts.is_empty(), "{leg} {channel} noise {p}: {:?}", s.verdicts);
        } else {
            let (d, _) = detected.unwrap_or_else(|| panic!("{leg} {channel} noise {p}: never declared broken"));
            assert!(d <= 1.0, "{leg} {channel} noise {p}: broken after {d:.2} step cycles");
            assert_eq!(
                s.false_alarms().count(),
                0,
                "{leg} {channel} noise {p}: {:?}",
                s.verdicts
            );
        }
        assert_eq!(s.early_touch_downs.iter().sum::<u32>(), 0, "{leg} {channel} noise {p}");
        assert_eq!(s.false_hole_frames.iter().sum::<u32>(), 0, "{leg} {channel} noise {p}");
        assert!(!o.truth.fell && o.walker.step_cycles > 15, "{leg} {channel} noise {p}");
    }
}

/// Decalibration (paper §7.3.2, dynamic recalibration): a DC offset step of a fifth of a
/// channel's range and a drift of 1 % of its range a second for 20 s are recalibrated (the offset
/// estimate within 2 counts of the truth once the recalibration has had a step cycle or two), no
/// sensor is declared broken, and the virtual sensors stay right.
#[test]
fn offsets_and_drifts_are_recalibrated_without_a_false_alarm() {
    use Channel::*;
    use FaultMode::*;
    let (inject_s, end_s) = (4.0, 24.0);
    let range = 255.0f32;
    let runs = vec![
        (Leg::L1, ShoulderForce, Offset, 0.2 * range),
        (Leg::R3, ShoulderForce, Offset, -0.2 * range),
        (Leg::R2, Ankle, Offset, 0.2 * range),
        (Leg::L2, Ankle, Offset, -0.2 * range),
        (Leg::L3, ShoulderVel, Offset, 0.2 * range),
        (Leg::R1, KneeVel, Offset, -0.2 * range),
        (Leg::L2, ShoulderForce, Drift, 0.01 * range),
        (Leg::R1, Ankle, Drift, -0.01 * range),
        (Leg::R3, HipVel, Drift, -0.01 * range),
    ];
    let results = in_parallel(runs, |(leg, channel, mode, value)| {
        let faults = [inject(inject_s, leg, channel, mode, Some(value))];
        let mut errors = Vec::new();
        let mut s = Scored::default();
        let o = walk_with(
            &flat(),
            &StackConfig::default(),
            end_s,
            7,
            &faults,
            &mut |f: &LegFrame| {
                if f.leg == leg && f.sim_s >= inject_s + 2.5 {
                    let c = channel.index();
                    errors.push(f.out.offset_counts[c] - f.true_offset_counts[c]);
                }
                if f.out.broken_channels != 0 {
                    s.verdicts.push(Verdict {
                        sim_s: f.sim_s,
                        cycle: f.cycle_clock,
                        leg: f.leg,
                        channel,
                        broken: true,
                        faulty: false,
                    });
                }
            },
        );
        (leg, channel, mode, value, o, errors, s)
    });
    for (leg, channel, mode, value, o, errors, s) in &results {
        let mean = errors.iter().map(|e| e.abs()).sum::<f32>() / errors.len().max(1) as f32;
        let last = errors.last().copied().unwrap_or(f32::NAN);
        let worst = errors.iter().fold(0.0f32, |a, e| a.max(e.abs()));
        eprintln!(
            "{leg} {channel} {mode} {value}: offset error mean {mean:.2}, at the end {last:.2}, worst {worst:.2} counts; {} frames with a sensor broken, {} touch-downs early, {} false findings",
            s.verdicts.len(),
            o.early_touch_downs,
            o.false_findings().count()
        );
        assert!(
            s.verdicts.is_empty(),
            "{leg} {channel} {mode} {value}: a sensor was declared broken"
        );
        assert!(mean <= 2.0 && last.abs() <= 2.0, "{leg} {channel} {mode} {value}");
        assert_eq!(
            o.early_touch_downs, 0,
            "{leg} {channel} {mode} {value}: early touch-downs"
        );
        assert_eq!(
            o.false_findings().count(),
            0,
            "{leg} {channel} {mode} {value}: false findings"
        );
        assert!(
            !o.truth.fell && o.walker.step_cycles > 15,
            "{leg} {channel} {mode} {value}"
        );
    }
}

/// The paper's Fig 8 on L1, short: for each of the four sensor sets (the rest disconnected and
/// declared broken), every touch-down right against truth, and no more pauses than the paper's
/// (scaled to the touch-downs counted). The README has the full table
/// (`--example figure8`, 200 touch-downs a row). With the position sensor alone the walk may
/// make a false finding.
#[test]
fn figure_8_every_touch_down_is_right_with_each_sensor_set() {
    use system_tests::{Fig8Sensors, fig8_row};
    let n = 20;
    let rows = in_parallel(Fig8Sensors::ROWS.to_vec(), |r| {
        fig8_row(&StackConfig::default(), r, n, 3)
    });
    for r in &rows {
        eprintln!(
            "{}: {} touch-downs, {} right, {} pauses (paper: {} in 200), decided with {} sensors, {} false findings",
            r.sensors.name(),
            r.touch_downs,
            r.successes,
            r.pauses,
            r.sensors.paper_pauses(),
            r.sensors_used,
            r.false_findings
        );
        assert_eq!(r.touch_downs, n, "{}", r.sensors.name());
        assert_eq!(r.successes, n, "{}", r.sensors.name());
        let used = 3 - r.sensors.disconnected().len() as u8;
        assert_eq!(
            r.sensors_used,
            used,
            "{}: the broken sensors are masked",
            r.sensors.name()
        );
        if r.sensors != Fig8Sensors::PositionOnly {
            assert_eq!(r.false_findings, 0, "{}", r.sensors.name());
        }
        let allowed = (r.sensors.paper_pauses() as f64 * n as f64 / 200.0).ceil() as u64;
        assert!(r.pauses <= allowed, "{}: {} pauses", r.sensors.name(), r.pauses);
    }
    assert!(
        rows[3].pauses >= rows[0].pauses,
        "the position sensor alone is the slowest"
    );
}
