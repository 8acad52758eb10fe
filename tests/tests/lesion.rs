//! The high-level fault tolerance (DESIGN §7, paper §7.5), closed loop in one process
//! (`system_tests::walk_with`, and `walk_schedule` for a timeline's leg-proc kills and stops):
//! a potentiometer fault is injected as body-sim injects it; the
//! leg's network declares it broken, main-proc's lesion mechanism lesions the leg, the gait goes
//! on without it, retries it, and reintegrates it once the fault is cleared. Scored against truth
//! in simulation time; each test prints what it measured.

use ipc_types::msg::FaultTarget;
use ipc_types::{Channel, FaultMode, Joint, LEG_COUNT, Leg, WalkState};
use main_proc::lesion::LesionEvent;
use robot_model::{StackConfig, World};
use system_tests::{fault_at, in_parallel, sensor_fault_at, walk_with};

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
/// side, each on its own sensor seed: the leg is lesioned within 2 step cycles, the walk goes on
/// without it at more than half the six-legged speed with roll and pitch within ±15° and no fall;
/// after the clear the leg is retried, the six-legged gait resumes, and the leg is reintegrated
/// within 2 step cycles of the retry.
#[test]
fn a_broken_potentiometer_lesions_its_leg_and_a_repaired_one_is_retried_and_reintegrated() {
    let mut runs = Vec::new();
    for (leg, seed) in [(Leg::L1, 3), (Leg::L2, 4), (Leg::R3, 5), (Leg::R1, 6)] {
        for channel in [Channel::ShoulderPos, Channel::HipPos] {
            runs.push((leg, FaultTarget::Channel(channel), FaultMode::Disconnect, seed));
        }
    }
    lesioned_and_reintegrated(runs);
}

/// An actuator lost (paper §7.5.1): a shoulder's motor cut (`motor-off`, only the gearbox drags)
/// or its output shaft sheared (`shaft-shear`, the joint swings free), on a front leg and on a
/// middle leg of either side. The failure is inferred from the potentiometer's: the joint does
/// not follow its command, and the leg is lesioned as for a broken potentiometer, with the same
/// bounds. A retry while the actuator is still lost leaves the leg in the air (held up, its
/// shoulder does not follow, and its potentiometer stays declared broken), and it is lesioned
/// again; after the repair the retried leg follows its command and is reintegrated.
#[test]
fn a_lost_shoulder_actuator_lesions_its_leg_and_a_repaired_one_is_reintegrated() {
    let mut runs = Vec::new();
    for (leg, seed) in [(Leg::L1, 5), (Leg::R2, 3), (Leg::L2, 6)] {
        for mode in [FaultMode::MotorOff, FaultMode::ShaftShear] {
            runs.push((leg, FaultTarget::Joint(Joint::Shoulder), mode, seed));
        }
    }
    lesioned_and_reintegrated(runs);
}

/// A rear leg's shoulder actuator lost just before its swing (R3 at 6 s): its foot does not lift,
/// so it steps again while every other foot stands, and its network finds the shoulder left below
/// the lift in the swings before the body is put on the leg; the leg is lesioned without a fall
/// and reintegrated after the repair. On five legs without a rear leg (a gait of four slots) the
/// walk keeps 57 % of its six-legged speed here (motor off or shaft sheared); the test
/// holds it to the floor of half. (As the shoulder failed, the body tipped and a middle foot's
/// touch-down was taken for a perch, a known hole on flat ground; L3, the one rear foot left,
/// stepped 45 mm long past it, the body tipped over the lost corner when the middle legs lifted,
/// more false perches followed, and the walk kept 46 % and 50 %. A touch-down while a leg leaves
/// the walk is no longer judged, and a step clear of a known hole keeps the gait's margin.) (Lost
/// while the leg carries the body: the next test.)
#[test]
fn a_rear_shoulder_actuator_lost_before_its_swing_steps_again_and_is_lesioned_without_a_fall() {
    let runs = [FaultMode::MotorOff, FaultMode::ShaftShear]
        .map(|mode| (Leg::R3, FaultTarget::Joint(Joint::Shoulder), mode, 4))
        .to_vec();
    lesioned_and_reintegrated(runs);
}

/// A rear leg's shoulder actuator lost while its tripod alone carries the body (L3 at 6 s): the
/// shoulder folds under the load and the body's corner drops, some 0.1 s from the ground. The
/// foot rising towards the body is seen as the leg giving way: every foot in the air comes down
/// at once and catches the body, the walk holds for the lesion, and the leg is lesioned without
/// a fall. (Not on every seed: README, "A leg that gives way". The speed on five legs is held to
/// half, as above: 53 and 54 % here.)
#[test]
fn a_rear_shoulder_actuator_lost_while_its_leg_carries_the_body_gives_way_and_is_lesioned_without_a_fall() {
    let runs = [FaultMode::MotorOff, FaultMode::ShaftShear]
        .map(|mode| (Leg::L3, FaultTarget::Joint(Joint::Shoulder), mode, 5))
        .to_vec();
    lesioned_and_reintegrated(runs);
}

/// Runs each (leg, target, mode, seed): the fault at 6 s, its clear at 16 s, 30 s on flat ground;
/// checks the bounds of the tests above (the speed on five legs at least half the speed
/// on six) and prints what it measured.
fn lesioned_and_reintegrated(runs: Vec<(Leg, FaultTarget, FaultMode, u64)>) {
    let (inject_s, clear_s, seconds) = (6.0, 16.0, 30.0);
    let results = in_parallel(runs, |(leg, target, mode, seed)| {
        let faults = [
            fault_at(inject_s, leg, target, Some((mode, None))),
            fault_at(clear_s, leg, target, None),
        ];
        let (o, timeline) = walk_timeline(seed, seconds, &faults, &mut |_| {});
        (leg, format!("{leg} {target} {mode} (seed {seed})"), o, timeline)
    });
    let all = [true; LEG_COUNT];
    for (leg, name, o, t) in &results {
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
            .gait_is(all, retried)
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

/// A walk with `faults` on flat ground, and its L1-frame timeline; `watch` sees every frame.
fn walk_timeline(
    seed: u64,
    seconds: f64,
    faults: &[robot_model::schedule::ScheduledFault],
    watch: &mut dyn FnMut(&system_tests::LegFrame),
) -> (system_tests::Outcome, Timeline) {
    let mut timeline = Timeline { frames: Vec::new() };
    let o = walk_with(&flat(), &StackConfig::default(), seconds, seed, faults, &mut |f| {
        watch(f);
        if f.leg == Leg::L1 {
            timeline
                .frames
                .push((f.sim_s, f.cycle_clock, f.body_x_m, f.usable, f.walk_state));
        }
    });
    (o, timeline)
}

/// Paper Fig 16, concurrent failures: a local failure on one leg (its ankle sensor disconnected,
/// masked by its own leg-proc) and a global one on another (a shoulder potentiometer, which
/// lesions the leg) at the same moment. The ankle is declared broken and its leg walks on; the
/// other leg is lesioned within 2 step cycles and the walk goes on on five legs at more than half
/// its speed, without a fall; after the clear, both are working again and the walk is on six
/// legs. Two pairings, each on its own seed.
#[test]
fn a_local_failure_on_one_leg_and_a_global_one_on_another_at_once_are_masked_and_lesioned() {
    let (inject_s, clear_s, seconds) = (6.0, 16.0, 28.0);
    let runs = [(Leg::L1, Leg::R2, 3u64), (Leg::R3, Leg::L2, 7)];
    let results = in_parallel(runs.to_vec(), |(local, global, seed)| {
        let faults = [
            sensor_fault_at(inject_s, local, Channel::Ankle, Some((FaultMode::Disconnect, None))),
            sensor_fault_at(
                inject_s,
                global,
                Channel::ShoulderPos,
                Some((FaultMode::Disconnect, None)),
            ),
            sensor_fault_at(clear_s, local, Channel::Ankle, None),
            sensor_fault_at(clear_s, global, Channel::ShoulderPos, None),
        ];
        // When the local leg's ankle was first declared broken, and when last working again.
        let (mut ankle_broken, mut ankle_working) = (None, None);
        let ankle = 1u16 << Channel::Ankle.index();
        let (o, t) = walk_timeline(seed, seconds, &faults, &mut |f| {
            if f.leg == local && f.sim_s >= inject_s {
                if f.out.broken_channels & ankle != 0 {
                    ankle_broken.get_or_insert(f.sim_s);
                } else if ankle_broken.is_some() {
                    ankle_working.get_or_insert(f.sim_s);
                }
            }
        });
        (local, global, o, t, ankle_broken, ankle_working)
    });
    let all = [true; LEG_COUNT];
    for (local, global, o, t, ankle_broken, ankle_working) in &results {
        let name = format!("{local} ankle with {global} shoulder potentiometer");
        let period = (inject_s - 2.0) / (t.at(inject_s).1 - t.at(2.0).1);
        let event = |kind: LesionEvent, from_s: f64| {
            o.lesion_events
                .iter()
                .find(|(s, l, e)| *s >= from_s && l == global && *e == kind)
                .map(|e| e.0)
        };
        let broken = ankle_broken.unwrap_or_else(|| panic!("{name}: the ankle was never declared broken"));
        let lesioned = event(LesionEvent::Lesioned, inject_s).unwrap_or_else(|| panic!("{name}: never lesioned"));
        let mut five = all;
        five[global.index()] = false;
        let on_five = t
            .gait_is(five, inject_s)
            .unwrap_or_else(|| panic!("{name}: never on five legs"));
        let (six_speed, five_speed) = (t.speed(2.0, inject_s), t.speed(on_five + 1.0, clear_s));
        let reintegrated =
            event(LesionEvent::Reintegrated, clear_s).unwrap_or_else(|| panic!("{name}: never reintegrated"));
        // The ankle's checks need the phases of a step: counted on the walk's clock, which holds
        // while the gait changes to five legs.
        let walked = t.at(broken).1 - t.at(inject_s).1;
        eprintln!(
            "{name}: ankle declared broken {:.2} step cycles after the faults ({walked:.2} cycles walked); \
             {global} lesioned after {:.2} cycles; speed on five legs {:.0} % of six; ankle working {:.2} s and {global} reintegrated {:.2} s \
             after the clear; roll {:.1}°, pitch {:.1}°, {} false findings",
            (broken - inject_s) / period,
            (lesioned - inject_s) / period,
            100.0 * five_speed / six_speed,
            ankle_working.map_or(f64::NAN, |w| w - clear_s),
            reintegrated - clear_s,
            o.truth.max_abs_roll_deg,
            o.truth.max_abs_pitch_deg,
            o.false_findings().count()
        );
        assert!(walked <= 1.0, "{name}: the ankle late");
        assert!((lesioned - inject_s) / period <= 2.0, "{name}: lesioned late");
        assert!(five_speed >= 0.5 * six_speed, "{name}: five legs too slow");
        assert!(
            o.lesion_events.iter().all(|(_, l, _)| l == global),
            "{name}: the locally failed leg was lesioned: {:?}",
            o.lesion_events
        );
        assert!(
            ankle_working.is_some_and(|w| w > clear_s),
            "{name}: the ankle never worked again"
        );
        assert!(!o.truth.fell, "{name}: fell");
        assert!(
            o.truth.max_abs_roll_deg <= 15.0 && o.truth.max_abs_pitch_deg <= 15.0,
            "{name}: tilted"
        );
        assert_eq!(t.at(seconds).3, all, "{name}: six legs at the end");
    }
}

/// Two non-adjacent legs lost one after the other (paper §7.5: Hannibal walks on five): on the
/// first the walk goes on on five legs; on the second it stands (`safe-stand`), as no gait on
/// four legs keeps `gait.min_stability_margin_m` with the body held at one place over its feet
/// (README); it does not fall, and once both legs are repaired they are reintegrated and it walks
/// on six again. (Regression: R1 then L3, seed 6, with the heading held by the gyro: L2, straining
/// in the four-legged stand, was held for giving way there, its step never came, and the robot
/// stood on after both legs were reintegrated.)
#[test]
fn two_non_adjacent_legs_lost_one_after_the_other_leave_the_robot_standing_safely_until_repaired() {
    let (first_s, second_s, clear_s, seconds) = (5.0, 11.0, 18.0, 32.0);
    let runs = [(Leg::L2, Leg::R3, 4u64), (Leg::R1, Leg::L3, 6)];
    let results = in_parallel(runs.to_vec(), |(first, second, seed)| {
        let faults = [
            sensor_fault_at(
                first_s,
                first,
                Channel::ShoulderPos,
                Some((FaultMode::Disconnect, None)),
            ),
            sensor_fault_at(second_s, second, Channel::HipPos, Some((FaultMode::Disconnect, None))),
            sensor_fault_at(clear_s, first, Channel::ShoulderPos, None),
            sensor_fault_at(clear_s, second, Channel::HipPos, None),
        ];
        let (o, t) = walk_timeline(seed, seconds, &faults, &mut |_| {});
        (first, second, o, t)
    });
    let all = [true; LEG_COUNT];
    for (first, second, o, t) in &results {
        let name = format!("{first} then {second}");
        let lesioned = |leg: &Leg, from_s: f64| {
            o.lesion_events
                .iter()
                .find(|(s, l, e)| *s >= from_s && l == leg && *e == LesionEvent::Lesioned)
                .map(|e| e.0)
                .unwrap_or_else(|| panic!("{name}: {leg} never lesioned"))
        };
        let (l1, l2) = (lesioned(first, first_s), lesioned(second, second_s));
        let mut five = all;
        five[first.index()] = false;
        let on_five = t
            .gait_is(five, first_s)
            .unwrap_or_else(|| panic!("{name}: never on five legs"));
        let standing = t
            .frames
            .iter()
            .find(|f| f.0 >= l2 && f.4 == WalkState::SafeStand)
            .map(|f| f.0)
            .unwrap_or_else(|| panic!("{name}: no safe stand"));
        let stood_m = t.at(clear_s).2 - t.at(standing + 0.5).2;
        let reintegrated = |leg: &Leg| {
            o.lesion_events
                .iter()
                .any(|(s, l, e)| *s >= clear_s && l == leg && *e == LesionEvent::Reintegrated)
        };
        let end_speed = t.speed(seconds - 4.0, seconds);
        eprintln!(
            "{name}: five legs {:.2} s after the first fault; the second lesioned {:.2} s after its fault, \
             standing {:.2} s after that, moving {:.1} mm while it stood; walking at {:.1} mm/s at the end; \
             roll {:.1}°, pitch {:.1}°",
            on_five - first_s,
            l2 - second_s,
            standing - l2,
            stood_m * 1e3,
            end_speed * 1e3,
            o.truth.max_abs_roll_deg,
            o.truth.max_abs_pitch_deg,
        );
        assert!(
            l1 < second_s && on_five < second_s,
            "{name}: not on five legs before the second fault"
        );
        assert!(
            stood_m.abs() < 0.02,
            "{name}: walked on in the safe stand ({stood_m} m)"
        );
        assert!(!o.truth.fell, "{name}: fell");
        assert!(
            o.truth.max_abs_roll_deg <= 15.0 && o.truth.max_abs_pitch_deg <= 15.0,
            "{name}: tilted"
        );
        assert!(
            reintegrated(first) && reintegrated(second),
            "{name}: {:?}",
            o.lesion_events
        );
        assert_eq!(t.at(seconds).3, all, "{name}: six legs at the end");
        assert!(end_speed > 0.02, "{name}: not walking at the end");
    }
}

/// A closed-loop walk on `world` for `seconds`, L3's leg-proc killed at 5 s.
fn walk_with_l3_killed(world: &World, config: &StackConfig, seconds: f64, seed: u64) -> system_tests::Outcome {
    walk_with_killed(world, config, seconds, seed, Leg::L3, 5.0, &mut |_| {})
}

/// A closed-loop walk on `world` for `seconds`, `leg`'s leg-proc killed at `at_s` and not
/// restarted, every leg's frame shown to `watch`.
fn walk_with_killed(
    world: &World,
    config: &StackConfig,
    seconds: f64,
    seed: u64,
    leg: Leg,
    at_s: f64,
    watch: &mut dyn FnMut(&system_tests::LegFrame),
) -> system_tests::Outcome {
    use robot_model::schedule::{FaultSchedule, ProcessAction};
    let schedule = FaultSchedule {
        events: Vec::new(),
        process_events: vec![system_tests::leg_proc_event_at(at_s, leg, ProcessAction::Kill)],
    };
    system_tests::walk_schedule(world, config, seconds, seed, &schedule, watch)
}

/// On five legs, a middle leg lost, the legs beside it carry more of the body, and a rear one
/// at the back of its stroke stood with its knee 0.5 rad off its command, its foot 12 mm from
/// where it was servoed (near the edge of the reach a few millimetres of the foot take a large
/// angle of the knee): its knee potentiometer was declared broken as a joint giving way, and
/// the leg lesioned, leaving four legs (L2 killed at 8.1 s, seeds 1 and 8: L3 at 13.1 s; R2 at
/// 5 s, seed 8: R1 at 11 s). A joint gives way only with its foot off its place
/// (`network.follow_stance_m`).
#[test]
fn a_loaded_leg_beside_a_lost_middle_leg_is_not_declared_broken_at_the_edge_of_its_reach() {
    let world = World::builtin_default();
    let config = StackConfig::default();
    let runs = vec![(Leg::L2, 8.1, 1u64), (Leg::L2, 8.1, 8), (Leg::R2, 5.0, 8)];
    let results = in_parallel(runs, |(lost, at_s, seed)| {
        // The first sensor of another leg declared broken: its leg, channels and time.
        let mut declared = None;
        let o = walk_with_killed(&world, &config, 20.0, seed, lost, at_s, &mut |f| {
            if f.leg != lost && f.out.broken_channels != 0 {
                declared.get_or_insert_with(|| format!("{} {:#x} at {:.2} s", f.leg, f.out.broken_channels, f.sim_s));
            }
        });
        (lost, seed, o, declared)
    });
    for (lost, seed, o, declared) in results {
        let others: Vec<_> = o
            .lesion_events
            .iter()
            .filter(|(_, l, e)| *l != lost && *e == LesionEvent::Lesioned)
            .collect();
        eprintln!(
            "{lost} killed, seed {seed}: {} m walked, sensors declared broken on the other legs: {declared:?}",
            o.body_position[0]
        );
        assert!(declared.is_none(), "{lost} killed, seed {seed}: {declared:?}");
        assert!(others.is_empty(), "{lost} killed, seed {seed}: {others:?}");
        assert!(!o.truth.fell, "{lost} killed, seed {seed}: fell");
    }
}

/// A killed leg-proc's leg is limp, and the walk drags its foot along the ground: on the default
/// world with hole 1 narrowed and moved in under the track of L3's dragged foot (where no walking
/// foot steps, so the walk does not know it), with L3 killed, its foot goes into that hole, which
/// the closed loop reports from ground truth (`Outcome::limp_feet_in_drops`), while the feet of
/// the walking legs are not counted there.
#[test]
fn a_limp_legs_foot_dragged_into_a_hole_is_reported_from_truth() {
    use system_tests::fall_witness::DropSite;
    let mut world = World::builtin_default();
    world.holes[0].y = 0.145;
    world.holes[0].width = 0.04;
    world.holes[0].length = 0.05;
    let o = walk_with_l3_killed(&world, &StackConfig::default(), 24.0, 9);
    let caught = &o.limp_feet_in_drops;
    assert!(!caught.is_empty(), "L3's limp foot never went into a drop");
    assert!(caught.iter().all(|e| e.leg == Leg::L3), "{caught:?}");
    assert!(
        caught.iter().any(|e| e.drop == DropSite::Hole(0) && e.sim_s > 15.0),
        "{caught:?}"
    );
}

/// The walk side-steps a limp leg's dragged foot clear of a hole the front feet found: L3 killed
/// at 5 s, seed 9, the default world. Without the side step (`gait.max_side_stride_m = 0`) its
/// foot goes into hole 1 some 21 s in, catches on the far wall, and the tipped body backs off
/// from a false cliff; with it, the foot passes the hole and the walk goes on.
#[test]
fn a_limp_legs_foot_is_side_stepped_clear_of_a_hole_the_front_feet_found() {
    let world = World::builtin_default();
    let mut no_side_step = StackConfig::default();
    no_side_step.gait.max_side_stride_m = 0.0;
    let runs = in_parallel(vec![StackConfig::default(), no_side_step], |config| {
        walk_with_l3_killed(&world, &config, 28.0, 9)
    });
    let (with, without) = (&runs[0], &runs[1]);
    for (name, o) in [("side-stepping", with), ("not side-stepping", without)] {
        println!(
            "{name}: limp foot in a drop {:?}, walk {}, body at x {:.2} y {:.3}",
            o.limp_feet_in_drops.iter().map(|e| e.sim_s).collect::<Vec<_>>(),
            o.walker.state().name(),
            o.body_position[0],
            o.body_position[1],
        );
    }
    assert!(
        !without.limp_feet_in_drops.is_empty(),
        "without the side step the foot went in"
    );
    assert!(with.limp_feet_in_drops.is_empty(), "{:?}", with.limp_feet_in_drops);
    assert!(!with.truth.fell && with.walker.state() == WalkState::Walking);
    assert!(
        with.body_position[0] > 1.0,
        "walked on past hole 1: x {}",
        with.body_position[0]
    );
}

/// A local-processor failure in the closed loop (`system_tests::walk_schedule` playing a
/// timeline's process events): a leg-proc killed, or stopped, falls silent, and main-proc's lesion
/// mechanism lesions its leg within 2 step cycles as all its potentiometers broken; the walk goes
/// on on five legs without a fall. A restarted one (fresh state) or a continued one (the state it
/// had) is brought back through retry and reintegration, and the walk is on six legs again.
#[test]
fn a_killed_or_stopped_leg_proc_in_the_closed_loop_is_lesioned_and_once_back_reintegrated() {
    use robot_model::schedule::{FaultSchedule, ProcessAction};
    let (fail_s, back_s, seconds) = (6.0, 14.0, 26.0);
    let runs = [
        (Leg::L2, ProcessAction::Kill, ProcessAction::Restart, 3u64),
        (Leg::R1, ProcessAction::Stop, ProcessAction::Cont, 4),
    ];
    let results = in_parallel(runs.to_vec(), |(leg, fail, back, seed)| {
        let schedule = FaultSchedule {
            events: Vec::new(),
            process_events: vec![
                system_tests::leg_proc_event_at(fail_s, leg, fail),
                system_tests::leg_proc_event_at(back_s, leg, back),
            ],
        };
        let mut usable_at = Vec::new();
        let o = system_tests::walk_schedule(&flat(), &StackConfig::default(), seconds, seed, &schedule, &mut |f| {
            if f.leg == Leg::L1 {
                usable_at.push((f.sim_s, f.cycle_clock, f.usable));
            }
        });
        (leg, fail, back, o, usable_at)
    });
    for (leg, fail, back, o, usable_at) in &results {
        let name = format!("leg-{leg} {fail:?} then {back:?}");
        let cycle_at = |s: f64| usable_at.iter().find(|u| u.0 >= s).map_or(f64::NAN, |u| u.1);
        let event = |kind: LesionEvent, from_s: f64| {
            o.lesion_events
                .iter()
                .find(|(s, l, e)| *s >= from_s && l == leg && *e == kind)
                .map(|e| e.0)
        };
        let lesioned = event(LesionEvent::Lesioned, fail_s).unwrap_or_else(|| panic!("{name}: never lesioned"));
        let reintegrated =
            event(LesionEvent::Reintegrated, back_s).unwrap_or_else(|| panic!("{name}: never reintegrated"));
        let five = usable_at
            .iter()
            .any(|u| u.0 > lesioned && u.0 < back_s && !u.2[leg.index()]);
        let six_at_end = usable_at.last().is_some_and(|u| u.2 == [true; LEG_COUNT]);
        eprintln!(
            "{name}: lesioned {:.2} step cycles ({:.3} s) after, reintegrated {:.3} s after it was back; \
             {:.2} m walked, roll {:.1}°, pitch {:.1}°, {} false findings",
            cycle_at(lesioned) - cycle_at(fail_s),
            lesioned - fail_s,
            reintegrated - back_s,
            o.truth.distance_m,
            o.truth.max_abs_roll_deg,
            o.truth.max_abs_pitch_deg,
            o.false_findings().count()
        );
        assert!(lesioned - fail_s <= 2.0 * 1.07, "{name}: lesioned late");
        assert!(five, "{name}: never on five legs");
        assert!(six_at_end, "{name}: not on six legs at the end");
        assert!(!o.truth.fell, "{name}: fell");
        assert!(
            o.lesion_events.iter().all(|(_, l, _)| l == leg),
            "{name}: another leg lesioned: {:?}",
            o.lesion_events
        );
    }
}
