//! Walks a world in closed loop (no IPC: the same controllers as the processes) once per seed,
//! two seeds at a time, and prints a line per run and the totals: how far, whether it fell, how
//! the walk ended, pauses, findings (and how many truth disagrees with), the holds for a leg that
//! gave way under the body, heading (true, by the
//! walker's odometry, and by the same odometry on the true joints), and every sensor a leg's
//! network declared broken and every lesion (without `--faults`, each is a false alarm), and,
//! for a run that fell, what a foot last did at a hole or the cliff in the 1.5 s before
//! ([`system_tests::fall_witness`]: a landing on a rim, how far past its edge, or a foot going in),
//! with the totals of those at the end. A limp leg's foot (its leg-proc killed or stopped) that
//! the walk drags into a hole or over the cliff is listed too, and the totals say how the runs
//! ended where one went into a hole before any fall. A run that stopped at a cliff is judged by
//! truth: `cliff real` if the cliff its walker found is the world's and it did not fall, `cliff
//! false` if the walker stopped at a cliff that is not there.
//!
//! `--faults FILE` plays a timeline (DESIGN §9.2) in every run: its faults, and its leg-procs'
//! kill, stop, cont and restart events (the closed loop has no main-proc or body-sim process to
//! signal).
//!
//! `--kill LEGS@TIMES` (for example `L2,R3@5.0,8.1`) is the five-legged sweep: every seed is
//! walked once per leg and time, that leg's leg-proc killed at that time and not restarted (a
//! `kill` added to the timeline), and the totals end with a line per killed leg: how many runs
//! stopped at the real cliff without a fall, at a false cliff without a fall, fell (into a hole,
//! over the cliff), or none of these (still walking, or in a safe stand).
//!
//! `cargo run --release -p system-tests --example walk_sweep -- [--world FILE] [--seconds S]
//! [--seeds A-B] [--noise COUNTS] [--config FILE] [--faults FILE] [--kill LEGS@TIMES]`

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use ipc_types::{CHANNELS_PER_LEG, Channel, LEG_COUNT, Leg};
use robot_model::schedule::{FaultSchedule, ProcessAction};
use robot_model::{StackConfig, World};
use system_tests::fall_witness::{AtDrop, CAUSE_WINDOW_S, DropEvent, DropSite, FallWitness};
use system_tests::{Outcome, leg_of_process_event, leg_proc_event_at, walk_schedule};

/// What a foot last did at a drop before a fall, and the rim landing before it.
type Cause = Option<(AtDrop, Option<AtDrop>)>;

/// A leg-proc killed at a time (s), not restarted.
type Kill = (Leg, f64);

/// One run: the leg-proc it killed, its seed, how it went, whether a sensor was declared broken,
/// and the cause of its fall.
struct Run {
    kill: Option<Kill>,
    seed: u64,
    outcome: Outcome,
    declared_broken: bool,
    cause: Cause,
}

/// Reads `--kill LEGS@TIMES`: comma-separated legs and times (s).
fn parse_kills(spec: &str) -> Result<Vec<Kill>, String> {
    let (legs, times) = spec
        .split_once('@')
        .ok_or_else(|| format!("--kill {spec}: expected LEGS@TIMES, for example L2,R3@5.0,8.1"))?;
    let legs = legs
        .split(',')
        .map(|l| {
            l.parse::<Leg>()
                .map_err(|_| format!("--kill {spec}: no leg `{l}` (L1 ... R3)"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let times = times
        .split(',')
        .map(|t| match t.parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
            _ => Err(format!("--kill {spec}: `{t}` is not a time in seconds")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(legs.iter().flat_map(|&l| times.iter().map(move |&t| (l, t))).collect())
}

/// `schedule` with leg-proc `kill` killed (and not restarted), its process events in time order.
fn with_kill(schedule: &FaultSchedule, kill: Option<Kill>) -> FaultSchedule {
    let mut schedule = schedule.clone();
    if let Some((leg, at_s)) = kill {
        schedule
            .process_events
            .push(leg_proc_event_at(at_s, leg, ProcessAction::Kill));
        schedule.process_events.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    }
    schedule
}

/// How a run that stopped at a cliff stopped, by truth: `Some(true)` at the world's cliff without
/// a fall, `Some(false)` at a cliff truth says is not there; `None` if it did not stop at one (or
/// fell there).
fn stopped_at_real_cliff(o: &Outcome) -> Option<bool> {
    if o.walker.state() != ipc_types::WalkState::StoppedAtCliff {
        return None;
    }
    let last = o
        .findings
        .iter()
        .rev()
        .find(|f| f.finding == ipc_types::Finding::Cliff)?;
    match (last.false_alarm, o.truth.fell) {
        (true, _) => Some(false),
        (false, false) => Some(true),
        (false, true) => None,
    }
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |flag: &str| args.iter().position(|a| a == flag).map(|i| args[i + 1].clone());
    let world = World::load_or_default(get("--world").as_deref().map(std::path::Path::new)).expect("world");
    let mut config =
        StackConfig::load_or_default(get("--config").as_deref().map(std::path::Path::new)).expect("config");
    if let Some(n) = get("--noise") {
        config.sensors.noise_counts = n.parse().expect("--noise");
    }
    let schedule = match get("--faults") {
        Some(path) => FaultSchedule::load(std::path::Path::new(&path)).unwrap_or_else(|e| {
            eprintln!("walk_sweep: {e}");
            std::process::exit(2)
        }),
        None => FaultSchedule::default(),
    };
    if let Some(e) = schedule
        .process_events
        .iter()
        .find_map(|e| leg_of_process_event(e).err())
    {
        eprintln!("walk_sweep: {e}");
        std::process::exit(2);
    }
    let seconds: f64 = get("--seconds").map(|s| s.parse().expect("--seconds")).unwrap_or(120.0);
    let (a, b) = get("--seeds")
        .map(|s| {
            let (a, b) = s.split_once('-').unwrap_or((&s, &s));
            (a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap())
        })
        .unwrap_or((1, 8));
    let kills: Vec<Option<Kill>> = match get("--kill") {
        Some(spec) => parse_kills(&spec)
            .unwrap_or_else(|e| {
                eprintln!("walk_sweep: {e}");
                std::process::exit(2)
            })
            .into_iter()
            .map(Some)
            .collect(),
        None => vec![None],
    };
    let jobs: Arc<Vec<(Option<Kill>, u64)>> =
        Arc::new(kills.iter().flat_map(|&k| (a..=b).map(move |seed| (k, seed))).collect());
    let next = Arc::new(AtomicUsize::new(0));
    let results: Arc<Mutex<Vec<Run>>> = Arc::default();
    let threads: Vec<_> = (0..2)
        .map(|_| {
            let (next, jobs, results, world, config, schedule) = (
                next.clone(),
                jobs.clone(),
                results.clone(),
                world.clone(),
                config.clone(),
                schedule.clone(),
            );
            std::thread::spawn(move || {
                while let Some(&(kill, seed)) = jobs.get(next.fetch_add(1, Ordering::SeqCst)) {
                    let schedule = with_kill(&schedule, kill);
                    // Each sensor as it is declared broken (its leg, channel and time, as text).
                    let mut broken = [0u16; LEG_COUNT];
                    let mut verdicts = Vec::new();
                    let mut witness = FallWitness::new(&world, config.body.foot_radius_m);
                    let o = walk_schedule(&world, &config, seconds, seed, &schedule, &mut |f| {
                        witness.observe(f.sim_s, f.leg, f.true_foot_m, f.true_contact);
                        let i = f.leg.index();
                        let newly = f.out.broken_channels & !broken[i];
                        for c in (0..CHANNELS_PER_LEG).filter(|c| newly >> c & 1 == 1) {
                            verdicts.push(format!("{} {} at {:.1} s", f.leg, Channel::ALL[c], f.sim_s));
                        }
                        broken[i] = f.out.broken_channels;
                    });
                    let false_findings = o.false_findings().count();
                    let which = match kill {
                        Some((leg, t)) => format!("{leg} killed at {t:.1} s, seed {seed:3}"),
                        None => format!("seed {seed:3}"),
                    };
                    println!(
                        "{which}: x {:5.2} y {:5.2} yaw {:6.1}° (odometry {:6.1}°, from true joints {:6.1}°) {:>16} fell {:5} cycles {:3} pauses {:3} holes {:2} findings {:2} false {:2} early-contact {}/{} in-hole {:.2} s roll {:.1} pitch {:.1} fell-at {:?} gave-way {} cliff {}",
                        o.body_position[0],
                        o.body_position[1],
                        o.yaw_deg,
                        o.walker.odometry().heading.to_degrees(),
                        o.true_joint_odometry_deg,
                        o.walker.state().name(),
                        o.truth.fell,
                        o.walker.step_cycles,
                        o.walker.pauses,
                        o.walker.hole_replacements,
                        o.findings.len(),
                        false_findings,
                        o.early_touch_downs,
                        o.touch_downs,
                        o.truth.max_foot_in_hole_s,
                        o.truth.max_abs_roll_deg,
                        o.truth.max_abs_pitch_deg,
                        o.truth.fell_at_s,
                        o.walker.legs_given_way,
                        match stopped_at_real_cliff(&o) {
                            Some(true) => "real",
                            Some(false) => "false",
                            None => "-",
                        },
                    );
                    if !verdicts.is_empty() {
                        println!("    sensors declared broken: {}", verdicts.join(", "));
                    }
                    for (t, leg, event) in &o.lesion_events {
                        println!("    {leg} {} at {t:.2} s", event.name());
                    }
                    let verbose = std::env::var_os("VERBOSE").is_some();
                    for f in &o.findings {
                        if verbose || f.false_alarm {
                            let what = if f.false_alarm { "false" } else { "real " };
                            println!("    {what} {} {} at {:.2} s, foot {:?}", f.finding, f.leg, f.sim_s, f.foot_world);
                        }
                    }
                    for limp in &o.limp_feet_in_drops {
                        println!("    limp foot: {limp}");
                    }
                    let cause = o.truth.fell_at_s.and_then(|t| witness.cause(t));
                    if let Some(t) = o.truth.fell_at_s {
                        match &cause {
                            Some((last, Some(landing))) => println!("    fell at {t:.2} s: {last}, after it {landing}"),
                            Some((last, None)) => println!("    fell at {t:.2} s: {last}"),
                            None => println!("    fell at {t:.2} s: no foot at a hole or the cliff in the {CAUSE_WINDOW_S} s before"),
                        }
                    }
                    results.lock().unwrap().push(Run {
                        kill,
                        seed,
                        outcome: o,
                        declared_broken: !verdicts.is_empty(),
                        cause,
                    });
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let mut r = results.lock().unwrap();
    r.sort_by(|x, y| {
        (x.kill.map(|(l, t)| (l.index(), t)), x.seed)
            .partial_cmp(&(y.kill.map(|(l, t)| (l.index(), t)), y.seed))
            .expect("kill times are finite")
    });
    let n = r.len();
    let fell = r.iter().filter(|x| x.outcome.truth.fell).count();
    let cliff = r
        .iter()
        .filter(|x| x.outcome.walker.state() == ipc_types::WalkState::StoppedAtCliff)
        .count();
    let real_cliff = r
        .iter()
        .filter(|x| stopped_at_real_cliff(&x.outcome) == Some(true))
        .count();
    let false_cliff = r
        .iter()
        .filter(|x| stopped_at_real_cliff(&x.outcome) == Some(false))
        .count();
    let false_total: usize = r.iter().map(|x| x.outcome.false_findings().count()).sum();
    // A robot that fell (on its side, its feet in the air) goes on finding holes about it.
    let false_after_fall: usize = r
        .iter()
        .filter_map(|x| {
            let o = &x.outcome;
            o.truth
                .fell_at_s
                .map(|t| o.false_findings().filter(|f| f.sim_s > t).count())
        })
        .sum();
    let pauses: u64 = r.iter().map(|x| x.outcome.walker.pauses).sum();
    let cycles: u64 = r.iter().map(|x| x.outcome.walker.step_cycles).sum();
    let given_way: u32 = r.iter().map(|x| x.outcome.walker.legs_given_way).sum();
    let with_verdicts = r.iter().filter(|x| x.declared_broken).count();
    let lesioned = r.iter().filter(|x| !x.outcome.lesion_events.is_empty()).count();
    println!(
        "{n} runs: {fell} fell, {cliff} stopped at the cliff ({real_cliff} at the real cliff without a fall, {false_cliff} at a false cliff), {false_total} false findings ({:.2} a run, {false_after_fall} of them after a fall), {pauses} pauses in {cycles} step cycles, {given_way} holds for a leg giving way, {with_verdicts} with a sensor declared broken, {lesioned} with a leg lesioned",
        false_total as f64 / n as f64
    );
    // The runs where a limp foot went into a hole before any fall, and how they ended.
    let caught: Vec<&Run> = r
        .iter()
        .filter(|x| {
            let o = &x.outcome;
            o.limp_feet_in_drops
                .iter()
                .find(|e| matches!(e.drop, DropSite::Hole(_)))
                .is_some_and(|e| o.truth.fell_at_s.is_none_or(|t| e.sim_s <= t))
        })
        .collect();
    if !caught.is_empty() {
        println!(
            "limp feet: {} runs with a limp foot in a hole before any fall: {} of them fell, {} stopped at the real cliff, {} at a false cliff",
            caught.len(),
            caught.iter().filter(|x| x.outcome.truth.fell).count(),
            caught
                .iter()
                .filter(|x| stopped_at_real_cliff(&x.outcome) == Some(true))
                .count(),
            caught
                .iter()
                .filter(|x| stopped_at_real_cliff(&x.outcome) == Some(false))
                .count(),
        );
    }
    if fell > 0 {
        let causes: Vec<&Cause> = r.iter().filter(|x| x.outcome.truth.fell).map(|x| &x.cause).collect();
        let count = |f: &dyn Fn(&Cause) -> bool| causes.iter().filter(|c| f(c)).count();
        println!(
            "falls: {} after a foot went into a hole or over the cliff ({} of them after landing on its rim), {} after a landing on a rim, {} with no foot at a drop in the {CAUSE_WINDOW_S} s before",
            count(&|c| matches!(c, Some((l, _)) if l.event == DropEvent::Into)),
            count(&|c| matches!(c, Some((l, Some(_))) if l.event == DropEvent::Into)),
            count(&|c| matches!(c, Some((l, _)) if matches!(l.event, DropEvent::OnRim { .. }))),
            count(&|c| c.is_none()),
        );
    }
    if kills.iter().any(Option::is_some) {
        print_by_killed_leg(&r);
    }
}

/// The five-legged sweep's line per killed leg: how its runs ended by truth (each run in one
/// column: at the real cliff without a fall, at a false cliff without a fall, fallen, or neither:
/// still walking or in a safe stand), and where the falls were (the drop of the last foot event
/// before each, if any).
fn print_by_killed_leg(runs: &[Run]) {
    println!(
        "| leg killed | runs | at the real cliff | at a false cliff | fell (into a hole, over the cliff, elsewhere) | neither |"
    );
    println!("|---|---|---|---|---|---|");
    let mut legs: Vec<Leg> = runs.iter().filter_map(|x| x.kill.map(|(l, _)| l)).collect();
    legs.dedup();
    let row = |name: String, runs: Vec<&Run>| {
        let fell: Vec<&&Run> = runs.iter().filter(|x| x.outcome.truth.fell).collect();
        let at = |site: fn(&DropSite) -> bool| {
            fell.iter()
                .filter(|x| x.cause.as_ref().is_some_and(|(l, _)| site(&l.drop)))
                .count()
        };
        let (hole, cliff) = (at(|d| matches!(d, DropSite::Hole(_))), at(|d| *d == DropSite::Cliff));
        let stopped = |real: bool| {
            runs.iter()
                .filter(|x| !x.outcome.truth.fell && stopped_at_real_cliff(&x.outcome) == Some(real))
                .count()
        };
        let (real, false_cliff) = (stopped(true), stopped(false));
        println!(
            "| {name} | {} | {real} | {false_cliff} | {} ({hole}, {cliff}, {}) | {} |",
            runs.len(),
            fell.len(),
            fell.len() - hole - cliff,
            runs.len() - real - false_cliff - fell.len(),
        );
    };
    for leg in legs {
        row(
            leg.to_string(),
            runs.iter().filter(|x| x.kill.is_some_and(|(l, _)| l == leg)).collect(),
        );
    }
    row("all".to_string(), runs.iter().collect());
}
