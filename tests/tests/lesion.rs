//! The high-level fault tolerance (DESIGN §7, paper §7.5), closed loop in one process
//! (`system_tests::walk_with`): a potentiometer fault is injected as body-sim injects it; the
//! leg's network declares it broken, main-proc's lesion mechanism lesions the leg, the gait goes
//! on without it, retries it, and reintegrates it once the fault is cleared. Scored against truth
//! in simulation time; each test prints what it measured.

use ipc_types::{Channel, FaultMode, LEG_COUNT, Leg, WalkState};
use main_proc::lesion::LesionEvent;
use robot_model::{StackConfig, World};
use system_tests::{in_parallel, sensor_fault_at, walk_with};

fn flat() -> World {
    World::parse(include_str!("../../worlds/flat.toml"), "flat.toml").unwrap()
}

/// What a walk with one potentiometer fault did, frame by frame on L1's frames.
struct Timeline {
    /// (simulation time, step-cycle clock, true body x, usable legs, walk state).
    frames: Vec<(f64, f64, f32, [bool; LEG_COUNT], WalkState)>,
}

impl Timeline {
    fn at(&self, sim_s: f64) -> (f64, f64, f32, [bool; LEG_COUNT], WalkState) {
        *self
            .frames
            .iter()
            .find(|f| f.0 >= sim_s - 1e-9)
            .unwrap_or_else(|| self.frames.last().unwrap())
    }

    /// Forward speed of the body between two times (m/s, truth).
    fn speed(&self, from_s: f64, to_s: f64) -> f32 {
        (self.at(to_s).2 - self.at(from_s).2) / (to_s - from_s) as f32
    }

    /// The first time at or after `from_s` at which the gait uses exactly `usable`.
    fn gait_is(&self, usable: [bool; LEG_COUNT], from_s: f64) -> Option<f64> {
        self.frames.iter().find(|f| f.0 >= from_s && f.3 == usable).map(|f| f.0)
    }
}

/// A potentiometer disconnected (hip or shoulder) on a front, a middle and a rear leg of either
/// side, each on its own sensor seed: the leg is
/// lesioned within 2 step cycles, the walk goes on without it at more than half the six-legged
/// speed with roll and pitch within ±15° and no fall; after the clear the leg is retried, the
/// six-legged gait resumes, and the leg is reintegrated within 2 step cycles of the retry.
#[test]
fn a_broken_potentiometer_lesions_its_leg_and_a_repaired_one_is_retried_and_reintegrated() {
    let (inject_s, clear_s, seconds) = (6.0, 16.0, 30.0);
    let mut runs = Vec::new();
    for (leg, seed) in [(Leg::L1, 3), (Leg::L2, 4), (Leg::R3, 5), (Leg::R1, 6)] {
        for channel in [Channel::ShoulderPos, Channel::HipPos] {
            runs.push((leg, channel, seed));
        }
    }
    let config = StackConfig::default();
    let results = in_parallel(runs, |(leg, channel, seed)| {
        let faults = [
            sensor_fault_at(inject_s, leg, channel, Some((FaultMode::Disconnect, None))),
            sensor_fault_at(clear_s, leg, channel, None),
        ];
        let mut timeline = Timeline { frames: Vec::new() };
        let o = walk_with(&flat(), &config, seconds, seed, &faults, &mut |f| {
            if f.leg == Leg::L1 {
                timeline
                    .frames
                    .push((f.sim_s, f.cycle_clock, f.body_x_m, f.usable, f.walk_state));
            }
        });
        (leg, channel, o, timeline)
    });
    let all = [true; LEG_COUNT];
    for (leg, channel, o, t) in &results {
        let name = format!("{leg} {channel}");
        let event = |kind: LesionEvent, from_s: f64| {
            o.lesion_events
                .iter()
                .find(|(s, l, e)| *s >= from_s && l == leg && *e == kind)
                .map(|e| e.0)
        };
        // Latencies in step cycles of the six-legged walk before the fault (the clock holds while
        // the gait changes, so it would understate them).
        let period = (inject_s - 2.0) / (t.at(inject_s).1 - t.at(2.0).1);
        let cycles = |from_s: f64, to_s: f64| (to_s - from_s) / period;
        let lesioned = event(LesionEvent::Lesioned, inject_s).unwrap_or_else(|| panic!("{name}: never lesioned"));
        let mut five = all;
        five[leg.index()] = false;
        let on_five = t
            .gait_is(five, inject_s)
            .unwrap_or_else(|| panic!("{name}: never walked on five legs"));
        let six_speed = t.speed(2.0, inject_s);
        let five_speed = t.speed(on_five + 1.0, clear_s);
        let retried = event(LesionEvent::Retried, clear_s).unwrap_or_else(|| panic!("{name}: never retried"));
        let reintegrated =
            event(LesionEvent::Reintegrated, retried).unwrap_or_else(|| panic!("{name}: never reintegrated"));
        let on_six = t
            .gait_is(all, clear_s)
            .unwrap_or_else(|| panic!("{name}: six legs never again"));
        eprintln!(
            "{name}: lesioned {:.2} step cycles ({:.3} s) after the fault, five legs {:.2} cycles after it; \
             speed on five legs {:.1} mm/s against {:.1} on six ({:.0} %); retried {:.3} s after the clear, \
             six legs {:.2} cycles and reintegrated {:.2} cycles ({:.3} s) after the retry; \
             roll {:.1}°, pitch {:.1}°, {} false findings",
            cycles(inject_s, lesioned),
            lesioned - inject_s,
            cycles(inject_s, on_five),
            five_speed * 1e3,
            six_speed * 1e3,
            100.0 * five_speed / six_speed,
            retried - clear_s,
            cycles(retried, on_six),
            cycles(retried, reintegrated),
            reintegrated - retried,
            o.truth.max_abs_roll_deg,
            o.truth.max_abs_pitch_deg,
            o.false_findings().count()
        );
        assert!(cycles(inject_s, lesioned) <= 2.0, "{name}: lesioned late");
        assert!(cycles(inject_s, on_five) <= 2.0, "{name}: five-legged gait late");
        assert!(five_speed >= 0.5 * six_speed, "{name}: five legs too slow");
        assert!(cycles(retried, reintegrated) <= 2.0, "{name}: reintegrated late");
        assert!(cycles(retried, on_six) <= 2.0, "{name}: six legs late");
        assert!(
            o.truth.max_abs_roll_deg <= 15.0 && o.truth.max_abs_pitch_deg <= 15.0,
            "{name}: tilted"
        );
        assert!(!o.truth.fell, "{name}: fell");
        // No other leg was lesioned. On five legs the supporting feet change more than on six,
        // and a healthy foot is now and then taken for a perched one (README): a few at most.
        assert!(
            o.lesion_events.iter().all(|(_, l, _)| l == leg),
            "{name}: {:?}",
            o.lesion_events
        );
        let healthy_false = o.false_findings().filter(|f| f.leg != *leg).count();
        assert!(
            healthy_false <= 3,
            "{name}: {healthy_false} false findings of healthy legs"
        );
        assert_eq!(t.at(seconds).3, all, "{name}: six legs at the end");
    }
}
