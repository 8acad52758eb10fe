//! System tests: the real binaries over real iceoryx2 (and over the socket transports), in
//! lockstep, each test in its own namespace. The stacks run one at a time (a lock), so a loaded
//! 2-core machine runs one set of eight processes per test, never several.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ipc_types::bus::{Bus, Inbox, Signals, list_nodes, remove_namespace_leftovers};
use ipc_types::msg::{AppliedFault, FaultCommand, FaultTarget, GroundTruth, Stamp};
use ipc_types::{Channel, FaultMode, Leg, Namespace, Topic};
use serde_json::Value;

/// One stack at a time.
static STACK: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    STACK.lock().unwrap_or_else(|e| e.into_inner())
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A binary of the workspace, built by `cargo test` beside this test's executable.
fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let path = exe.parent().unwrap().parent().unwrap().join(name);
    assert!(
        path.exists(),
        "{} is not built: run the tests with `cargo test --workspace`",
        path.display()
    );
    path
}

fn namespace(tag: &str) -> Namespace {
    Namespace::new(&format!("t{}-{tag}", std::process::id())).unwrap()
}

/// A test's run folder (its logs and `summary.json`), emptied before the run. It is removed
/// when the test ends, and kept when the test fails, for its logs.
struct RunDir(PathBuf);

impl std::ops::Deref for RunDir {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for RunDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for RunDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("the run folder is kept: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn run_dir(ns: &Namespace) -> RunDir {
    let dir = std::env::temp_dir().join(format!("hannibal-test-{ns}"));
    let _ = std::fs::remove_dir_all(&dir);
    RunDir(dir)
}

fn hannibal(args: &[&str]) -> Command {
    let mut c = Command::new(bin("hannibal"));
    c.args(args).current_dir(repo()).stdin(Stdio::null());
    c
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json is written");
    serde_json::from_str(&text).unwrap()
}

/// Files of the namespace left in /dev/shm, the iceoryx2 root folder, or the temp dir (the
/// socket folder of the socket transports).
fn leftovers(ns: &Namespace) -> Vec<String> {
    let prefix = ns.file_prefix();
    let mut found = Vec::new();
    if let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                found.push(e.path().display().to_string());
            }
        }
    }
    let mut visit = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = visit.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.contains(&prefix) {
                found.push(e.path().display().to_string());
            }
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                visit.push(e.path());
            }
        }
    }
    found
}

fn assert_clean(ns: &Namespace) {
    assert!(list_nodes(ns).is_empty(), "nodes left: {:?}", list_nodes(ns));
    assert_eq!(
        leftovers(ns),
        Vec::<String>::new(),
        "files of namespace {ns} left behind"
    );
}

fn processes(s: &Value) -> Vec<(String, Option<i64>, bool)> {
    s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["exit_status"].as_i64(),
                p["exit"]["died_during_run"].as_bool().unwrap_or(false),
            )
        })
        .collect()
}

fn run_lockstep(ns: &Namespace, dir: &Path, world: Option<&str>, seconds: f64) -> Output {
    run_lockstep_with(ns, dir, world, seconds, &[])
}

fn run_lockstep_with(ns: &Namespace, dir: &Path, world: Option<&str>, seconds: f64, extra: &[&str]) -> Output {
    let duration = seconds.to_string();
    let mut args = vec![
        "run",
        "--lockstep",
        "--headless",
        "--duration",
        &duration,
        "--ns",
        ns.as_str(),
    ];
    let dir_s = dir.display().to_string();
    args.extend(["--run-dir", &dir_s]);
    if let Some(w) = world {
        args.extend(["--world", w]);
    }
    args.extend(extra);
    hannibal(&args).output().unwrap()
}

/// body-sim alone replays the drives a run recorded in `dir` (on `world`): it must end where the
/// run ended (`end`, the summary's `final_body_position`). Returns the replay's figures.
fn replay_drives(dir: &Path, world: Option<&str>, end: &Value) -> Value {
    let mut command = Command::new(bin("body-sim"));
    if let Some(w) = world {
        command.args(["--world", w]);
    }
    let replay = command
        .arg("--replay-drives")
        .arg(dir.join("drives.csv"))
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
    let r: Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(r["distance_from_recorded_m"].as_f64(), Some(0.0), "{r}");
    for k in 0..3 {
        let (replayed, ran) = (r["final_position"][k].as_f64().unwrap(), end[k].as_f64().unwrap());
        assert!((replayed - ran).abs() < 1e-6, "replay {r} vs run {end}");
    }
    r
}

/// Data lines of a latency log in the run folder.
fn latency_samples(dir: &Path, name: &str) -> usize {
    let text = std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name} is written: {e}"));
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("sim_time_ns,leg,latency_ns"), "{name}");
    lines
        .map(|l| {
            let fields: Vec<u64> = l.split(',').map(|f| f.parse().unwrap()).collect();
            assert_eq!(fields.len(), 3, "{name}: {l}");
            assert!(fields[1] < 6, "{name}: a leg index: {l}");
        })
        .count()
}

#[test]
fn it_walks_over_semaphore_wake_ups_and_unix_and_udp_sockets_and_leaves_nothing_behind() {
    let _one = serial();
    for transport in ["iceoryx2-sem", "unix", "udp"] {
        let ns = namespace(&format!("sock-{transport}"));
        let dir = run_dir(&ns);
        let out = run_lockstep_with(
            &ns,
            &dir,
            Some("worlds/flat.toml"),
            10.0,
            &["--transport", transport, "--latency-logs"],
        );
        assert!(
            out.status.success(),
            "{transport}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = summary(&dir);
        assert_eq!(s["transport"], Value::String(transport.into()));
        assert!(s["sim_seconds"].as_f64().unwrap() >= 9.99, "{s}");
        assert!(
            s["distance_m"].as_f64().unwrap() >= 0.4,
            "{transport}: walked {} m",
            s["distance_m"]
        );
        assert!(
            s["step_cycles"].as_u64().unwrap() >= 5,
            "{transport}: {}",
            s["step_cycles"]
        );
        assert_eq!(s["fell"], Value::Bool(false));
        for (name, status, _) in processes(&s) {
            assert_eq!(status, Some(0), "{transport}: {name}");
        }
        // One sample per servo command and per leg status: 200 frames/s for 6 legs.
        for log in ["servo-latency.csv", "upward-latency.csv"] {
            let n = latency_samples(&dir, log);
            assert!(n >= 10 * 200 * 6, "{transport}: {log} has {n} samples");
        }
        assert_clean(&ns);
    }
}

/// 60 s paced to real time on flat ground, as a person runs it: it walks on, and no sensor is
/// declared broken and no leg lesioned (DESIGN §7: no false lesion in a paced run of 60 s).
#[test]
fn it_walks_60_s_paced_on_flat_ground_without_a_false_lesion() {
    let _one = serial();
    let ns = namespace("walks");
    let dir = run_dir(&ns);
    let dir_s = dir.display().to_string();
    let out = hannibal(&[
        "run",
        "--headless",
        "--duration",
        "60",
        "--world",
        "worlds/flat.toml",
        "--ns",
        ns.as_str(),
        "--run-dir",
        &dir_s,
    ])
    .output()
    .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    assert!(s["sim_seconds"].as_f64().unwrap() >= 59.99, "{s}");
    assert!(s["distance_m"].as_f64().unwrap() >= 1.5, "walked {} m", s["distance_m"]);
    assert!(s["max_abs_roll_deg"].as_f64().unwrap() <= 15.0);
    assert!(s["max_abs_pitch_deg"].as_f64().unwrap() <= 15.0);
    assert_eq!(s["fell"], Value::Bool(false));
    assert!(s["step_cycles"].as_u64().unwrap() >= 40, "{}", s["step_cycles"]);
    let verdicts: Vec<_> = logged(&s)
        .into_iter()
        .filter(|e| e.kind == "sensor-broken" || e.kind == "leg-lesioned")
        .collect();
    eprintln!(
        "paced 60 s: {} m, {} step cycles, {} pauses, real-time factor {:.3}, verdicts {verdicts:?}",
        s["distance_m"], s["step_cycles"], s["pauses"], s["real_time_factor"]
    );
    assert!(verdicts.is_empty(), "{verdicts:?}");
    assert_eq!(s["false_alarms"], 0);
    for (name, status, _) in processes(&s) {
        assert_eq!(status, Some(0), "{name}");
    }
    assert_clean(&ns);
}

/// The sweep tool's closed loop in one process (`system_tests::walk`) stands for the stack only if
/// a seed walks the same in both: the same frame order, the same clock, the same noise stream.
#[test]
fn the_stack_and_the_closed_loop_in_one_process_walk_the_same() {
    let _one = serial();
    let ns = namespace("same");
    let dir = run_dir(&ns);
    let seconds = 8.0;
    let out = run_lockstep_with(
        &ns,
        &dir,
        Some("worlds/default.toml"),
        seconds,
        &["--seed", "3", "--record-drives"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let world = robot_model::World::load_or_default(Some(&repo().join("worlds/default.toml"))).unwrap();
    let o = system_tests::walk(&world, &robot_model::StackConfig::default(), seconds, 3);
    let stack: Vec<f64> = s["final_body_position"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    eprintln!("stack {stack:?}, one process {:?}", o.body_position);
    assert!(o.body_position[0] > 0.2, "it walked: {:?}", o.body_position);
    for k in 0..3 {
        assert!(
            (stack[k] - o.body_position[k] as f64).abs() < 1e-6,
            "stack {stack:?} vs one process {:?}",
            o.body_position
        );
    }
    assert_eq!(s["step_cycles"].as_u64(), Some(o.walker.step_cycles), "{s}");
    assert_eq!(s["pauses"].as_u64(), Some(o.walker.pauses), "{s}");
    // The summary's heading error is the true yaw at the end.
    let heading = s["heading_error_deg"].as_f64().expect("heading_error_deg");
    assert!(
        (heading - o.yaw_deg as f64).abs() < 1e-3,
        "summary {heading}°, one process {}°",
        o.yaw_deg
    );
    // body-sim alone, replaying the run's drives (the benchmark's physics bound), steps the
    // same physics: it ends where the stack ended.
    let r = replay_drives(&dir, Some("worlds/default.toml"), &s["final_body_position"]);
    assert_eq!(r["sim_seconds"].as_f64(), Some(seconds), "{r}");
    assert_clean(&ns);
}

#[test]
fn a_stack_placed_on_cpus_walks_as_one_left_to_the_scheduler() {
    let _one = serial();
    let ns = namespace("placed");
    let seconds = 3.0;
    let mut ends = Vec::new();
    for cpus in ["", "all=1,body=0"] {
        let dir = run_dir(&ns);
        let out = run_lockstep_with(&ns, &dir, None, seconds, &["--cpus", cpus]);
        assert!(out.status.success(), "{cpus}: {}", String::from_utf8_lossy(&out.stderr));
        ends.push(summary(&dir)["final_body_position"].clone());
    }
    assert!(ends[0].is_array(), "{ends:?}");
    assert_eq!(
        ends[0], ends[1],
        "lockstep is the same physics wherever the processes run"
    );
    assert_clean(&ns);
}

#[test]
fn a_paced_stack_woken_ahead_of_its_frames_walks_and_its_drives_replay_to_where_it_ended() {
    let _one = serial();
    let ns = namespace("ahead");
    let dir = run_dir(&ns);
    let config = std::env::temp_dir().join(format!("hannibal-test-{ns}.toml"));
    std::fs::write(&config, "[timing]\nwake_ahead_us = 150\n").unwrap();
    let dir_s = dir.display().to_string();
    let config_s = config.display().to_string();
    let out = hannibal(&[
        "run",
        "--headless",
        "--duration",
        "3",
        "--ns",
        ns.as_str(),
        "--run-dir",
        &dir_s,
        "--config",
        &config_s,
        "--record-drives",
    ])
    .output()
    .unwrap();
    let _ = std::fs::remove_file(&config);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    assert!(s["distance_m"].as_f64().unwrap() > 0.1, "{s}");
    assert_eq!(s["fell"].as_bool(), Some(false), "{s}");
    // Paced, whenever each answer came, the log holds the drives each frame was stepped with:
    // body-sim alone replays the run to where it ended.
    replay_drives(&dir, None, &s["final_body_position"]);
    assert_clean(&ns);
}

#[test]
fn the_default_world_holes_are_left_and_the_cliff_stops_the_walk() {
    let _one = serial();
    let ns = namespace("world");
    let dir = run_dir(&ns);
    let out = run_lockstep(&ns, &dir, None, 120.0);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let cliff = s["cliff_x"].as_f64().expect("the default world has a cliff");
    let x = s["final_body_position"][0].as_f64().unwrap();
    assert_eq!(s["stopped_at_cliff"], Value::Bool(true), "{s}");
    assert!(x < cliff - 0.1, "body centre at {x}, cliff edge at {cliff}");
    assert!(x > cliff - 0.6, "stopped at {x}, far from the cliff at {cliff}");
    assert_eq!(s["fell"], Value::Bool(false));
    assert!(
        s["hole_replacements"].as_u64().unwrap() >= 1,
        "the feet met the holes: {s}"
    );
    assert!(
        s["max_foot_in_hole_s"].as_f64().unwrap() <= 0.5,
        "a foot stayed in a hole: {s}"
    );
    // The walk's findings are events, each judged against ground truth; at most one a run is a
    // false alarm (the README's sweeps give the mean over many seeds).
    let events = s["events"].as_array().unwrap();
    let findings: Vec<&Value> = events
        .iter()
        .filter(|e| e["kind"].as_str().is_some_and(|k| k.ends_with("-found")))
        .collect();
    let found = |kind: &str| findings.iter().any(|e| e["kind"] == kind);
    assert!(
        found("hole-found") || found("perch-found"),
        "the feet found the holes: {events:?}"
    );
    assert!(found("cliff-found"), "a front foot found the cliff: {events:?}");
    for e in &findings {
        assert!(e["false_alarm"].is_boolean(), "judged against truth: {e}");
        let leg = e["leg"]
            .as_str()
            .unwrap_or_else(|| panic!("a finding names its leg: {e}"));
        assert!(leg.parse::<Leg>().is_ok(), "{e}");
        assert!(e["sim_time_s"].as_f64().is_some_and(|t| t > 0.0), "{e}");
    }
    let false_findings = findings.iter().filter(|e| e["false_alarm"] == true).count();
    assert_eq!(s["false_findings"].as_u64(), Some(false_findings as u64), "{s}");
    assert!(false_findings <= 1, "false findings: {findings:?}");
    let counted: u64 = s["findings"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(counted, findings.len() as u64, "{s}");
    assert_clean(&ns);
}

fn wait_for_nodes(ns: &Namespace, count: usize, within: Duration) {
    let deadline = Instant::now() + within;
    while list_nodes(ns).iter().filter(|n| n.alive).count() < count {
        assert!(
            Instant::now() < deadline,
            "the stack did not come up: {:?}",
            list_nodes(ns)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn wait_exit(child: &mut Child, within: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + within;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(Instant::now() < deadline, "the process did not exit within {within:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts `hannibal run --headless` in `ns` with its run folder `dir` and `args`, and waits until
/// the launcher and its eight processes are up.
fn start_launcher(ns: &Namespace, dir: &Path, args: &[&str]) -> Child {
    let dir_s = dir.display().to_string();
    let mut all = vec!["run", "--headless", "--ns", ns.as_str(), "--run-dir", &dir_s];
    all.extend(args);
    let launcher = hannibal(&all).stdout(Stdio::null()).spawn().unwrap();
    // launcher + body + 6 legs + main
    wait_for_nodes(ns, 9, Duration::from_secs(60));
    launcher
}

#[test]
fn sigint_to_the_launcher_stops_every_process_cleanly() {
    let _one = serial();
    // Over the semaphore wake-up too: a stop signal must end a blocking semaphore wait.
    for transport in ["iceoryx2", "iceoryx2-sem"] {
        sigint_stops_every_process_cleanly(transport);
    }
}

fn sigint_stops_every_process_cleanly(transport: &str) {
    let ns = namespace(&format!("stop-{transport}"));
    let dir = run_dir(&ns);
    let mut launcher = start_launcher(&ns, &dir, &["--transport", transport]);
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
    let status = wait_exit(&mut launcher, Duration::from_secs(30));
    assert!(status.success(), "launcher exit {status:?}");
    let s = summary(&dir);
    let procs = processes(&s);
    assert_eq!(procs.len(), 8);
    for (name, status, died) in procs {
        // Status 0: it exited by itself after SIGTERM, within the launcher's 2 s grace
        // (past it, the launcher SIGKILLs and the status would be a signal).
        assert_eq!(status, Some(0), "{name} did not exit with status 0 after SIGTERM");
        assert!(!died, "{name}");
    }
    assert_clean(&ns);
}

/// Guards the semaphore wake-up's stop: a stop signal must end a blocking semaphore wait (a futex
/// wait, which the kernel would restart after a handler with `SA_RESTART`), not wait it out.
#[test]
fn sigterm_ends_a_blocking_semaphore_wait_at_once() {
    let ns = namespace("sem-stop");
    let dir = run_dir(&ns);
    std::fs::create_dir_all(&dir).unwrap();
    // Blocked waits that would last ten minutes: only the signal can end this one in time.
    let config = dir.join("long-waits.toml");
    std::fs::write(&config, "[timing]\nidle_wake_ms = 600000\n").unwrap();
    let mut leg = Command::new(bin("leg-proc"))
        .args([
            "--leg",
            "L1",
            "--transport",
            "iceoryx2-sem",
            "--ns",
            ns.as_str(),
            "--config",
        ])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_nodes(&ns, 1, Duration::from_secs(60));
    // Let it reach its wait (a signal before it is seen at the top of the loop just the same).
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(leg.id() as i32, libc::SIGTERM) };
    let status = wait_exit(&mut leg, Duration::from_secs(60));
    assert!(status.success(), "leg-proc exit {status:?}");
    // As the launcher does after its processes.
    assert!(remove_namespace_leftovers(&ns));
    assert_clean(&ns);
}

#[test]
fn a_killed_leg_proc_does_not_take_the_rest_down() {
    let _one = serial();
    // Over the semaphore wake-up too: what iceoryx2 leaves of a killed listener is removed.
    for transport in ["iceoryx2", "iceoryx2-sem"] {
        a_killed_leg_proc_leaves_the_rest_walking(transport);
    }
}

fn a_killed_leg_proc_leaves_the_rest_walking(transport: &str) {
    let ns = namespace(&format!("kill-{transport}"));
    let dir = run_dir(&ns);
    let mut launcher = start_launcher(
        &ns,
        &dir,
        &[
            "--lockstep",
            "--duration",
            "30",
            "--world",
            "worlds/flat.toml",
            "--transport",
            transport,
        ],
    );
    let observer = Bus::open(&ns, "test-observer", Signals::Ignore).unwrap();
    let truth = observer.inbox::<GroundTruth>(Topic::Truth).unwrap();
    let sim_time = |until: f64, what: &str| -> GroundTruth {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(t) = truth.latest().unwrap()
                && t.stamp.sim_seconds() >= until
            {
                return t;
            }
            assert!(Instant::now() < deadline, "lockstep stopped advancing ({what})");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let before = sim_time(5.0, "before the kill");
    let victim = list_nodes(&ns)
        .into_iter()
        .find(|n| n.process == "leg-L2")
        .expect("leg-L2 runs");
    // SAFETY: SIGKILL to a process of the stack under test.
    unsafe { libc::kill(victim.pid, libc::SIGKILL) };
    let killed_at = truth.latest().unwrap().map(|t| t.stamp.sim_seconds()).unwrap_or(5.0);
    let later = sim_time(killed_at + 5.0, "after the kill");
    // The robot walks on without the leg: lesioned, on five legs, at more than half its speed.
    let six_speed = before.distance_m / (before.stamp.sim_seconds() - 0.5) as f32;
    let five_speed =
        (later.distance_m - before.distance_m) / (later.stamp.sim_seconds() - before.stamp.sim_seconds()) as f32;
    eprintln!(
        "{transport}: {:.1} mm/s on six legs, {:.1} mm/s after the kill; roll {:.1}°, pitch {:.1}°",
        six_speed * 1e3,
        five_speed * 1e3,
        later.max_abs_roll_deg,
        later.max_abs_pitch_deg
    );
    assert!(five_speed >= 0.5 * six_speed, "{transport}: walking on after the kill");
    assert_eq!(later.fell, 0, "{transport}: no fall");
    assert!(
        later.max_abs_roll_deg <= 15.0 && later.max_abs_pitch_deg <= 15.0,
        "{transport}: tilt"
    );
    assert_eq!(later.leg_driven[Leg::L2.index()], 0, "the killed leg has no drive");
    for leg in Leg::ALL.iter().filter(|l| **l != Leg::L2) {
        assert_eq!(later.leg_driven[leg.index()], 1, "{leg} keeps its drive");
    }
    let alive: Vec<String> = list_nodes(&ns)
        .into_iter()
        .filter(|n| n.alive)
        .map(|n| n.process)
        .collect();
    for p in ["body", "main", "leg-L1", "leg-L3", "leg-R1", "leg-R2", "leg-R3"] {
        assert!(alive.contains(&p.to_string()), "{p} still runs: {alive:?}");
    }
    drop(truth);
    drop(observer);
    let status = wait_exit(&mut launcher, Duration::from_secs(120));
    assert!(status.success());
    let s = summary(&dir);
    let events = s["events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .any(|e| e["kind"] == "process-died" && e["process"] == "leg-L2"),
        "the launcher reports the death: {events:?}"
    );
    // A local-processor failure is lesioned like a broken leg, within two step cycles.
    let cycle_s = s["step_cycle_s"].as_f64().unwrap();
    let lesion = events
        .iter()
        .find(|e| e["kind"] == "leg-lesioned" && e["leg"] == "L2")
        .unwrap_or_else(|| panic!("{transport}: L2 never lesioned: {events:?}"));
    let after = (lesion["sim_time_s"].as_f64().unwrap() - killed_at) / cycle_s;
    eprintln!("{transport}: L2 lesioned {after:.2} step cycles after its leg-proc was killed");
    assert!(
        (-0.2..=2.0).contains(&after),
        "{transport}: lesioned {after:.2} cycles after the kill"
    );
    assert_eq!(
        lesion["false_alarm"], false,
        "{transport}: a dead leg-proc is a failure"
    );
    assert_eq!(s["false_alarms"], 0, "{transport}");
    for (name, status, died) in processes(&s) {
        if name == "leg-L2" {
            assert!(died && status.is_none(), "leg-L2 was killed by a signal");
        } else {
            assert_eq!(status, Some(0), "{name}");
        }
    }
    assert!(
        s["sim_seconds"].as_f64().unwrap() >= 29.99,
        "lockstep went on to the end"
    );
    assert_clean(&ns);
}

/// One entry of a summary's `events`; a text field it does not have is empty.
#[derive(Debug)]
struct Logged {
    sim_time_s: f64,
    kind: String,
    process: String,
    leg: String,
    target: String,
    detail: String,
}

/// Every entry of a summary's `events`, in order.
fn logged(s: &Value) -> Vec<Logged> {
    let text = |e: &Value, k: &str| e[k].as_str().unwrap_or_default().to_string();
    s["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| Logged {
            sim_time_s: e["sim_time_s"].as_f64().unwrap(),
            kind: text(e, "kind"),
            process: text(e, "process"),
            leg: text(e, "leg"),
            target: text(e, "target"),
            detail: text(e, "detail"),
        })
        .collect()
}

/// The events of `kind` in a summary, as (time, leg, target, detail).
fn events_of(s: &Value, kind: &str) -> Vec<(f64, String, String, String)> {
    logged(s)
        .into_iter()
        .filter(|e| e.kind == kind)
        .map(|e| (e.sim_time_s, e.leg, e.target, e.detail))
        .collect()
}

/// A lockstep stack on flat ground run with `args` and no duration (stopped when dropped), and
/// an observer of its ground truth.
fn observed_stack(ns: &Namespace, dir: &Path, args: &[&str]) -> (StopOnDrop, Bus, Inbox<GroundTruth>) {
    let mut all = vec!["--lockstep", "--world", "worlds/flat.toml"];
    all.extend(args);
    let launcher = StopOnDrop(start_launcher(ns, dir, &all));
    let observer = Bus::open(ns, "test-observer", Signals::Ignore).unwrap();
    let truth = observer.inbox::<GroundTruth>(Topic::Truth).unwrap();
    (launcher, observer, truth)
}

#[test]
fn a_fault_timeline_is_played_at_its_times_and_every_fault_is_in_the_summary() {
    let _one = serial();
    let ns = namespace("timeline");
    let dir = run_dir(&ns);
    std::fs::create_dir_all(&dir).unwrap();
    let timeline = dir.join("faults.toml");
    std::fs::write(
        &timeline,
        r#"
[[events]]
at_s = 1.0
action = "fault"
leg = "L1"
target = "ankle"
mode = "disconnect"

[[events]]
at_s = 1.5
action = "fault"
leg = "R3"
target = "shoulder-force"
mode = "offset"
value = 20.0

[[events]]
at_s = 2.0
action = "fault"
leg = "L2"
target = "knee"
mode = "motor-off"

[[events]]
at_s = 2.5
action = "fault"
leg = "R1"
target = "hip"
mode = "shaft-shear"

[[events]]
at_s = 3.0
action = "clear"
leg = "L1"
target = "ankle"

[[events]]
at_s = 3.5
action = "clear"
leg = "L2"
target = "knee"

[[events]]
at_s = 3.5
action = "clear"
leg = "R1"
target = "hip"
"#,
    )
    .unwrap();
    let timeline_s = timeline.display().to_string();
    let out = run_lockstep_with(
        &ns,
        &dir,
        Some("worlds/flat.toml"),
        4.0,
        &["--faults", &timeline_s, "--record-drives"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let frame = 0.005 + 1e-6;
    let injected = events_of(&s, "fault-injected");
    assert_eq!(injected.len(), 4, "{injected:?}");
    let (t, leg, target, detail) = &injected[0];
    assert!((1.0..1.0 + frame).contains(t), "injected at {t}");
    assert_eq!(
        (leg.as_str(), target.as_str(), detail.as_str()),
        ("L1", "ankle", "disconnect")
    );
    let (t, leg, target, detail) = &injected[1];
    assert!((1.5..1.5 + frame).contains(t), "injected at {t}");
    assert_eq!(
        (leg.as_str(), target.as_str(), detail.as_str()),
        ("R3", "shoulder-force", "offset 20")
    );
    let what = |e: &(f64, String, String, String)| (e.1.clone(), e.2.clone(), e.3.clone());
    assert_eq!(what(&injected[2]), ("L2".into(), "knee".into(), "motor-off".into()));
    assert_eq!(what(&injected[3]), ("R1".into(), "hip".into(), "shaft-shear".into()));
    let cleared = events_of(&s, "fault-cleared");
    assert_eq!(cleared.len(), 3, "{cleared:?}");
    assert!(
        (3.0..3.0 + frame).contains(&cleared[0].0),
        "cleared at {}",
        cleared[0].0
    );
    assert!(cleared.iter().all(|c| c.3 == "repaired"), "{cleared:?}");
    // The physics was driven so: L2's knee without drive and R1's hip free while their faults
    // were in, both driven by their leg-procs before and after.
    use body_sim::motor::JointDrive;
    let log = body_sim::drive_log::DriveLog::read(&dir.join("drives.csv")).unwrap();
    let kind = |d: JointDrive| match d {
        JointDrive::Duty(_) => "driven",
        JointDrive::Unpowered => "off",
        JointDrive::Sheared => "sheared",
    };
    for (from_s, to_s, knee, hip) in [
        (0.5, 1.9, "driven", "driven"),
        (2.1, 2.4, "off", "driven"),
        (2.6, 3.4, "off", "sheared"),
        (3.6, 3.9, "driven", "driven"),
    ] {
        for f in (from_s / 0.005) as usize..(to_s / 0.005) as usize {
            let frame = &log.frames[f];
            assert_eq!(kind(frame[Leg::L2.index()][2]), knee, "L2 knee, frame {f}");
            assert_eq!(kind(frame[Leg::R1.index()][0]), hip, "R1 hip, frame {f}");
        }
    }
    assert_eq!(s["fell"], Value::Bool(false));
    assert_clean(&ns);
}

/// Runs `hannibal ARGS --ns NS`, which must succeed; returns what it printed.
fn command_in(ns: &Namespace, args: &[&str]) -> String {
    let mut args = args.to_vec();
    args.extend(["--ns", ns.as_str()]);
    let out = hannibal(&args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{args:?}: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The simulation time a fault command reports after `what` (`... injected at 2.510 s simulated`).
fn simulated_time_in(report: &str, what: &str) -> f64 {
    report
        .split(what)
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no time after {what:?} in {report:?}"))
}

/// A launcher run without a duration: stopped (SIGINT, then SIGKILL) if the test fails before it
/// waited for it, so that its processes do not outlive the test.
struct StopOnDrop(Child);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
            let deadline = Instant::now() + Duration::from_secs(10);
            while matches!(self.0.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

#[test]
fn fault_commands_reach_a_running_stack_and_are_recorded() {
    let _one = serial();
    let ns = namespace("fault-cmd");
    let dir = run_dir(&ns);
    // The first command goes as early as can be: body-sim may not have subscribed to the fault
    // commands yet.
    let mut launcher = StopOnDrop(start_launcher(
        &ns,
        &dir,
        &["--lockstep", "--world", "worlds/flat.toml"],
    ));
    let command = |args: &[&str]| command_in(&ns, args);
    assert!(command(&["fault", "L2", "knee-vel", "noise", "0.5"]).contains("noise 0.5 on L2 knee-vel: injected at"));
    assert!(command(&["fault", "R1", "hip-pos", "drift", "-2"]).contains("injected at"));
    assert!(command(&["clear", "L2", "knee-vel"]).contains("cleared at"));
    assert!(command(&["clear", "L2", "knee-vel"]).contains("had no fault"));
    // A malformed command sent straight to the fault service: body-sim refuses it and goes on.
    let rogue = Bus::open(&ns, "test-rogue-sender", Signals::Ignore).unwrap();
    let reports = rogue.inbox::<AppliedFault>(Topic::AppliedFault).unwrap();
    let faults = rogue.outbox::<FaultCommand>(Topic::Fault).unwrap();
    let bad = FaultCommand {
        stamp: Stamp {
            seq: 77,
            ..Default::default()
        },
        leg: 9,
        ..Default::default()
    };
    faults.send(bad).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let report = loop {
        faults.connect_late_receivers().unwrap();
        if let Some(r) = reports.receive().unwrap()
            && r.command.stamp.seq == 77
        {
            break r;
        }
        assert!(
            Instant::now() < deadline,
            "body-sim did not answer the malformed command"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(report.applied, 0, "refused");
    drop((reports, faults, rogue));
    let observer = Bus::open(&ns, "test-observer", Signals::Ignore).unwrap();
    let truth = observer.inbox::<GroundTruth>(Topic::Truth).unwrap();
    assert!(
        command(&["fault", "L1", "ankle", "stuck"]).contains("injected at"),
        "body-sim goes on"
    );
    // Ground truth carries it.
    let deadline = Instant::now() + Duration::from_secs(30);
    while truth
        .latest()
        .unwrap()
        .is_none_or(|t| t.fault_on(Leg::L1, FaultTarget::Channel(Channel::Ankle)) != Some(FaultMode::Stuck))
    {
        assert!(Instant::now() < deadline, "ground truth never showed the stuck ankle");
        std::thread::sleep(Duration::from_millis(5));
    }
    drop((truth, observer));
    let s = stop_launcher(&mut launcher, &dir);
    let injected = events_of(&s, "fault-injected");
    let details: Vec<&str> = injected.iter().map(|e| e.3.as_str()).collect();
    assert_eq!(details, ["noise 0.5", "drift -2", "stuck"], "{injected:?}");
    let cleared = events_of(&s, "fault-cleared");
    let details: Vec<&str> = cleared.iter().map(|e| e.3.as_str()).collect();
    assert_eq!(details, ["repaired", "it had no fault"], "{cleared:?}");
    // In simulation time, in the order the commands were given.
    let mut all: Vec<_> = injected.iter().chain(&cleared).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let order: Vec<&str> = all.iter().map(|e| e.3.as_str()).collect();
    assert_eq!(order, ["noise 0.5", "drift -2", "repaired", "it had no fault", "stuck"]);
    assert_clean(&ns);
}

/// Waits until ground truth's simulation time passes `sim_s`.
fn wait_sim(truth: &Inbox<GroundTruth>, sim_s: f64) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while truth.latest().unwrap().is_none_or(|t| t.stamp.sim_seconds() < sim_s) {
        assert!(Instant::now() < deadline, "simulation time never reached {sim_s} s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `hannibal status --json` of a running stack: the state and pain of one sensor, and the
/// sensors of the leg that are broken.
fn sensor_status(ns: &Namespace, leg: Leg, channel: Channel) -> (String, u64, Vec<String>) {
    let text = command_in(ns, &["status", "--json"]);
    let v: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    let legs = v["legs"].as_array().unwrap();
    assert_eq!(legs.len(), 6, "{text}");
    let l = &legs[leg.index()];
    assert_eq!(l["leg"], leg.name());
    assert!(l["process"]["pid"].as_i64().is_some(), "{text}");
    let sensors = l["sensors"].as_array().unwrap();
    assert_eq!(sensors.len(), 10, "{text}");
    let s = &sensors[channel.index()];
    assert_eq!(s["channel"], channel.name());
    assert!(s["offset_counts"].as_f64().is_some(), "{text}");
    let broken = sensors
        .iter()
        .filter(|s| s["state"] == "broken")
        .map(|s| s["channel"].as_str().unwrap().to_string())
        .collect();
    (
        s["state"].as_str().unwrap().to_string(),
        s["pain"].as_u64().unwrap(),
        broken,
    )
}

/// The low-level network over the real processes: a disconnected ankle is declared broken by its
/// leg-proc, `hannibal status` shows it, it is working again after `hannibal clear`, and the
/// summary records both verdicts against the fault in truth, with no false alarm.
#[test]
fn a_disconnected_sensor_is_declared_broken_shown_by_status_and_reintegrated_after_its_clear() {
    let _one = serial();
    let ns = namespace("network");
    let dir = run_dir(&ns);
    let (mut launcher, observer, truth) = observed_stack(&ns, &dir, &[]);
    wait_sim(&truth, 2.0);
    let injected = command_in(&ns, &["fault", "R2", "ankle", "disconnect"]);
    // The simulation time body-sim carried it out at, as the command reports it (truth read after
    // the command returned is later: a lockstep run walks on while the command waits).
    let injected_s = simulated_time_in(&injected, "injected at");
    // Declared broken within a step cycle or two of simulation time.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (state, pain, broken) = sensor_status(&ns, Leg::R2, Channel::Ankle);
        if state == "broken" {
            assert!(pain > 9, "pain {pain}");
            assert_eq!(broken, ["ankle"], "no other sensor of R2 is broken");
            break;
        }
        assert!(Instant::now() < deadline, "R2's ankle never shown broken");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(command_in(&ns, &["clear", "R2", "ankle"]).contains("cleared at"));
    let deadline = Instant::now() + Duration::from_secs(60);
    while sensor_status(&ns, Leg::R2, Channel::Ankle).0 != "working" {
        assert!(Instant::now() < deadline, "R2's ankle never working again");
        std::thread::sleep(Duration::from_millis(50));
    }
    drop((truth, observer));
    let s = stop_launcher(&mut launcher, &dir);
    let verdicts: Vec<Logged> = logged(&s)
        .into_iter()
        .filter(|e| e.kind.starts_with("sensor-"))
        .collect();
    assert_eq!(verdicts.len(), 2, "{verdicts:?}");
    let (broken, working) = (&verdicts[0], &verdicts[1]);
    assert_eq!(
        (
            broken.kind.as_str(),
            broken.leg.as_str(),
            broken.target.as_str(),
            broken.process.as_str()
        ),
        ("sensor-broken", "R2", "ankle", "leg-R2")
    );
    assert!(
        broken.sim_time_s > injected_s && broken.sim_time_s < injected_s + 3.0,
        "{broken:?}"
    );
    assert_eq!(working.kind, "sensor-working");
    let event = s["events"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["kind"] == "sensor-broken")
        .unwrap();
    assert_eq!(event["false_alarm"], Value::Bool(false), "a fault was on it");
    assert_eq!(s["false_alarms"], 0);
    assert!(
        s["step_cycle_s"].as_f64().is_some_and(|c| c > 0.5 && c < 2.0),
        "{}",
        s["step_cycle_s"]
    );
    every_process_exited_cleanly(&s, &ns);
}

/// Waits until ground truth shows `leg` driven (1) or limp (0).
fn wait_driven(truth: &Inbox<GroundTruth>, leg: Leg, driven: u8) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while truth
        .latest()
        .unwrap()
        .is_none_or(|t| t.leg_driven[leg.index()] != driven)
    {
        assert!(Instant::now() < deadline, "leg {leg} never became driven = {driven}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// SIGINT to a launcher started without a duration; its summary once it has exited.
fn stop_launcher(launcher: &mut StopOnDrop, dir: &Path) -> Value {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher.0.id() as i32, libc::SIGINT) };
    assert!(wait_exit(&mut launcher.0, Duration::from_secs(30)).success());
    summary(dir)
}

/// Every process of the summary exited with status 0 at the end, and nothing of the namespace is
/// left.
fn every_process_exited_cleanly(s: &Value, ns: &Namespace) {
    for (name, status, _) in processes(s) {
        assert_eq!(status, Some(0), "{name}");
    }
    assert_clean(ns);
}

/// A hung leg-proc (`hannibal stop`) loses its leg's drive and gets it back when continued; the
/// launcher records both.
#[test]
fn a_stopped_leg_proc_goes_limp_and_walks_on_when_continued() {
    let _one = serial();
    let ns = namespace("stop-cont");
    let dir = run_dir(&ns);
    let (mut launcher, observer, truth) = observed_stack(&ns, &dir, &[]);
    let command = |args: &[&str]| command_in(&ns, args);
    wait_driven(&truth, Leg::L2, 1);
    assert!(command(&["stop", "leg-L2"]).contains("SIGSTOP sent to leg-L2"));
    // body-sim gives up waiting for it (the lockstep timeout) and its leg goes limp.
    wait_driven(&truth, Leg::L2, 0);
    assert!(command(&["cont", "leg-L2"]).contains("SIGCONT sent to leg-L2"));
    wait_driven(&truth, Leg::L2, 1);
    drop((truth, observer));
    let s = stop_launcher(&mut launcher, &dir);
    let of = |kind: &str| -> Vec<String> {
        logged(&s)
            .into_iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.process)
            .collect()
    };
    assert_eq!(of("process-stopped"), ["leg-L2"]);
    assert_eq!(of("process-continued"), ["leg-L2"]);
    for (name, status, died) in processes(&s) {
        assert_eq!(status, Some(0), "{name}");
        assert!(!died, "{name}");
    }
    assert_clean(&ns);
}

/// A timeline's process events: the launcher hangs, continues and kills leg-procs at their times.
#[test]
fn a_timeline_stops_continues_and_kills_leg_procs_at_their_times() {
    let _one = serial();
    let ns = namespace("timeline-procs");
    let dir = run_dir(&ns);
    std::fs::create_dir_all(&dir).unwrap();
    let timeline = dir.join("processes.toml");
    std::fs::write(
        &timeline,
        "[[events]]\nat_s = 1.0\naction = \"stop\"\nprocess = \"leg-R2\"\n\n\
         [[events]]\nat_s = 2.0\naction = \"cont\"\nprocess = \"leg-R2\"\n\n\
         [[events]]\nat_s = 3.0\naction = \"kill\"\nprocess = \"leg-L3\"\n\n\
         [[events]]\nat_s = 4.0\naction = \"restart\"\nprocess = \"leg-L3\"\n",
    )
    .unwrap();
    let timeline_s = timeline.display().to_string();
    let out = run_lockstep_with(&ns, &dir, Some("worlds/flat.toml"), 5.0, &["--faults", &timeline_s]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let at = |kind: &str, process: &str| -> Vec<f64> {
        logged(&s)
            .into_iter()
            .filter(|e| e.kind == kind && e.process == process)
            .map(|e| e.sim_time_s)
            .collect()
    };
    // Played once ground truth shows the time has come: at it, or a launcher's poll after.
    for (kind, process, at_s) in [
        ("process-stopped", "leg-R2", 1.0),
        ("process-continued", "leg-R2", 2.0),
        ("process-died", "leg-L3", 3.0),
        ("process-restarted", "leg-L3", 4.0),
    ] {
        let times = at(kind, process);
        assert_eq!(times.len(), 1, "{kind} {process}: {times:?}");
        assert!(
            (at_s..at_s + 1.5).contains(&times[0]),
            "{kind} {process} at {} s, due at {at_s} s",
            times[0]
        );
    }
    // The restarted leg-L3 ran to the end like the others.
    every_process_exited_cleanly(&s, &ns);
}

/// A local-processor failure is lesioned like a broken leg and reintegrated once the processor is
/// back (paper §7.5, DESIGN §7): a hung leg-proc (SIGSTOP) is lesioned, and after SIGCONT retried
/// and reintegrated; a killed one, started again three seconds later, likewise. Each
/// within two step cycles (of its stop or kill, and of its retry); no fall, no false alarm.
#[test]
fn a_hung_or_killed_leg_proc_is_lesioned_and_reintegrated_once_it_is_back() {
    let _one = serial();
    let ns = namespace("lesion-procs");
    let dir = run_dir(&ns);
    std::fs::create_dir_all(&dir).unwrap();
    let timeline = dir.join("processes.toml");
    std::fs::write(
        &timeline,
        "[[events]]\nat_s = 3.0\naction = \"stop\"\nprocess = \"leg-R2\"\n\n\
         [[events]]\nat_s = 6.0\naction = \"cont\"\nprocess = \"leg-R2\"\n\n\
         [[events]]\nat_s = 13.0\naction = \"kill\"\nprocess = \"leg-L3\"\n\n\
         [[events]]\nat_s = 16.0\naction = \"restart\"\nprocess = \"leg-L3\"\n",
    )
    .unwrap();
    let timeline_s = timeline.display().to_string();
    let out = run_lockstep_with(&ns, &dir, Some("worlds/flat.toml"), 26.0, &["--faults", &timeline_s]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&dir);
    let events = logged(&s);
    let cycle_s = s["step_cycle_s"].as_f64().unwrap();
    let first = |kind: &str, who: &str, from_s: f64| -> f64 {
        events
            .iter()
            .find(|e| e.kind == kind && (e.leg == who || e.process == who) && e.sim_time_s >= from_s)
            .unwrap_or_else(|| panic!("no {kind} of {who} after {from_s} s: {events:?}"))
            .sim_time_s
    };
    for (leg, process, down_kind, up_kind) in [
        ("R2", "leg-R2", "process-stopped", "process-continued"),
        ("L3", "leg-L3", "process-died", "process-restarted"),
    ] {
        let down = first(down_kind, process, 0.0);
        let lesioned = first("leg-lesioned", leg, down);
        let up = first(up_kind, process, down);
        let retried = first("leg-retried", leg, up);
        let reintegrated = first("leg-reintegrated", leg, retried);
        eprintln!(
            "{process}: lesioned {:.2} step cycles after its {down_kind}, retried {:.2} s after its \
             {up_kind}, reintegrated {:.2} cycles after the retry",
            (lesioned - down) / cycle_s,
            retried - up,
            (reintegrated - retried) / cycle_s
        );
        assert!((lesioned - down) / cycle_s <= 2.0, "{process}: lesioned late");
        assert!(
            (reintegrated - retried) / cycle_s <= 2.0,
            "{process}: reintegrated late"
        );
    }
    assert_eq!(s["fell"], false);
    assert_eq!(s["false_alarms"], 0, "{events:?}");
    every_process_exited_cleanly(&s, &ns);
}

/// `hannibal restart`: a killed leg-proc is started again and its leg is driven again; a running
/// one is stopped and started again. Neither needs any clean-up by hand.
#[test]
fn a_killed_leg_proc_restarted_on_request_drives_its_leg_again() {
    let _one = serial();
    let ns = namespace("restart");
    let dir = run_dir(&ns);
    let (mut launcher, observer, truth) = observed_stack(&ns, &dir, &[]);
    wait_driven(&truth, Leg::L2, 1);
    assert!(command_in(&ns, &["kill", "leg-L2"]).contains("SIGKILL sent"));
    wait_driven(&truth, Leg::L2, 0);
    assert!(command_in(&ns, &["restart", "leg-L2"]).contains("leg-L2 started again"));
    wait_driven(&truth, Leg::L2, 1);
    assert!(command_in(&ns, &["restart", "leg-R1"]).contains("leg-R1 restarted (pid"));
    wait_driven(&truth, Leg::R1, 1);
    drop((truth, observer));
    let s = stop_launcher(&mut launcher, &dir);
    let kinds_of = |process: &str| -> Vec<String> {
        logged(&s)
            .into_iter()
            .filter(|e| e.process == process && e.kind.starts_with("process-"))
            .map(|e| e.kind)
            .collect()
    };
    assert_eq!(kinds_of("leg-L2"), ["process-died", "process-restarted"]);
    assert_eq!(kinds_of("leg-R1"), ["process-restarted"]);
    every_process_exited_cleanly(&s, &ns);
}

/// The restart policy: the default respawns a killed leg-proc up to its maximum, a process with a
/// policy of its own stays down.
#[test]
fn the_restart_policy_respawns_up_to_its_maximum_and_per_process() {
    let _one = serial();
    let ns = namespace("policy");
    let dir = run_dir(&ns);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("restart.toml");
    std::fs::write(&config, "[restart.processes.leg-R3]\nrespawn = false\n").unwrap();
    let config_s = config.display().to_string();
    let (mut launcher, observer, truth) = observed_stack(
        &ns,
        &dir,
        &[
            "--config",
            &config_s,
            "--respawn",
            "--max-restarts",
            "1",
            "--restart-delay",
            "0",
        ],
    );
    let pid_of = |process: &str| {
        list_nodes(&ns)
            .into_iter()
            .find(|n| n.process == process && n.alive)
            .map(|n| n.pid)
    };
    wait_driven(&truth, Leg::L2, 1);
    let first = pid_of("leg-L2").unwrap();
    command_in(&ns, &["kill", "leg-L2"]);
    // Respawned: a new leg-L2 is up.
    let deadline = Instant::now() + Duration::from_secs(60);
    while pid_of("leg-L2").is_none_or(|p| p == first) {
        assert!(Instant::now() < deadline, "leg-L2 was not respawned");
        std::thread::sleep(Duration::from_millis(10));
    }
    // At its maximum of one restart: it stays down and its leg goes limp.
    command_in(&ns, &["kill", "leg-L2"]);
    wait_driven(&truth, Leg::L2, 0);
    // Its own policy: no respawn.
    command_in(&ns, &["kill", "leg-R3"]);
    wait_driven(&truth, Leg::R3, 0);
    drop((truth, observer));
    let s = stop_launcher(&mut launcher, &dir);
    let details = |kind: &str, process: &str| -> Vec<String> {
        logged(&s)
            .into_iter()
            .filter(|e| e.kind == kind && e.process == process)
            .map(|e| e.detail)
            .collect()
    };
    let died = details("process-died", "leg-L2");
    assert_eq!(died.len(), 2, "{died:?}");
    assert!(died[0].ends_with("restarted in 0 s"), "{died:?}");
    assert!(
        died[1].contains("not restarted: it was restarted 1 times already"),
        "{died:?}"
    );
    assert_eq!(details("process-restarted", "leg-L2"), ["restart 1"]);
    let r3 = details("process-died", "leg-R3");
    assert!(r3.len() == 1 && r3[0].contains("respawn is off"), "{r3:?}");
    assert!(details("process-restarted", "leg-R3").is_empty());
    assert_clean(&ns);
}

#[test]
fn bad_input_is_named_exits_2_and_starts_nothing() {
    let _one = serial();
    let ns = namespace("bad");
    let bad_world = std::env::temp_dir().join(format!("hannibal-bad-world-{ns}.toml"));
    std::fs::write(&bad_world, "name = 'broken'\n[ground]\nx_min = 'far'\n").unwrap();
    let bad_world_s = bad_world.display().to_string();
    let nan_config = std::env::temp_dir().join(format!("hannibal-nan-config-{ns}.toml"));
    std::fs::write(&nan_config, "[sensors]\nnoise_counts = nan\n").unwrap();
    let nan_config_s = nan_config.display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["run", "--ns", ns.as_str(), "--config", &nan_config_s],
            "sensors.noise_counts is not a finite number",
        ),
        (vec!["run", "--ns", ns.as_str(), "--legs", "L1,L9"], "L9"),
        (vec!["run", "--ns", ns.as_str(), "--speed", "3"], "--speed"),
        (
            vec!["run", "--ns", ns.as_str(), "--world", "/no/such/world.toml"],
            "/no/such/world.toml",
        ),
        (
            vec!["run", "--ns", ns.as_str(), "--world", &bad_world_s],
            "malformed world file",
        ),
        (vec!["run", "--ns", ns.as_str(), "--duration", "0"], "--duration"),
        (vec!["run", "--ns", "not/a/namespace"], "namespace"),
    ];
    for (args, named) in cases {
        let out = hannibal(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?} should name `{named}`: {err}");
    }
    let out = Command::new(bin("leg-proc"))
        .args(["--leg", "R4", "--ns", ns.as_str()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("R4"));
    // A leg that cannot reach its neutral foot place: an error naming it, not a panic.
    let unreachable = std::env::temp_dir().join(format!("hannibal-reach-config-{ns}.toml"));
    std::fs::write(&unreachable, "[gait]\nfoot_reach_m = 3.0\n").unwrap();
    let out = Command::new(bin("body-sim"))
        .args(["--ns", ns.as_str(), "--config"])
        .arg(&unreachable)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("neutral foot place"), "{err}");
    let _ = std::fs::remove_file(&bad_world);
    let _ = std::fs::remove_file(&nan_config);
    let _ = std::fs::remove_file(&unreachable);
    assert_clean(&ns);
}

/// One run of [`a_killed_or_hung_main_proc_or_body_sim_is_restarted_or_ends_the_run_cleanly`]:
/// a timeline of process events, a restart policy, and what the launcher says at the end.
struct LostProcess {
    tag: &'static str,
    /// The timeline's events: (simulation time, action, process).
    events: &'static [(f64, &'static str, &'static str)],
    respawn: bool,
    hung_after_s: f64,
}

/// A killed or hung main-proc or body-sim (DESIGN §2, issue: local- and whole-processor
/// failures above the legs). The leg-procs notice a silent main-proc and hold their feet down;
/// the launcher restarts main-proc if its policy says so (a hung one is killed first), and
/// otherwise, or when body-sim is lost, stops the whole set cleanly, says why in `summary.json`
/// (`ended_early`) and exits 1. A main-proc that is continued, or restarted, walks on from a
/// stand: no fall, no false alarm, and the walk counts go on across the restart. Nothing of any
/// namespace is left behind.
#[test]
fn a_killed_or_hung_main_proc_or_body_sim_is_restarted_or_ends_the_run_cleanly() {
    let _one = serial();
    let runs = [
        LostProcess {
            tag: "main-kill-respawn",
            events: &[(4.0, "kill", "main")],
            respawn: true,
            hung_after_s: 10.0,
        },
        LostProcess {
            tag: "main-stop-cont",
            events: &[(4.0, "stop", "main"), (7.0, "cont", "main")],
            respawn: false,
            hung_after_s: 10.0,
        },
        LostProcess {
            tag: "main-hung-respawn",
            events: &[(4.0, "stop", "main")],
            respawn: true,
            hung_after_s: 2.0,
        },
        LostProcess {
            tag: "main-kill",
            events: &[(4.0, "kill", "main")],
            respawn: false,
            hung_after_s: 10.0,
        },
        LostProcess {
            tag: "main-hung",
            events: &[(4.0, "stop", "main")],
            respawn: false,
            hung_after_s: 2.0,
        },
        LostProcess {
            tag: "body-kill",
            events: &[(4.0, "kill", "body")],
            respawn: true,
            hung_after_s: 10.0,
        },
        LostProcess {
            tag: "body-hung",
            events: &[(4.0, "stop", "body")],
            respawn: true,
            hung_after_s: 2.0,
        },
    ];
    for run in runs {
        let ns = namespace(run.tag);
        let dir = run_dir(&ns);
        std::fs::create_dir_all(&dir).unwrap();
        let timeline = dir.join("timeline.toml");
        let text: String = run
            .events
            .iter()
            .map(|(at, action, process)| {
                format!("[[events]]\nat_s = {at}\naction = \"{action}\"\nprocess = \"{process}\"\n\n")
            })
            .collect();
        std::fs::write(&timeline, text).unwrap();
        let config = dir.join("config.toml");
        std::fs::write(&config, format!("[restart]\nhung_after_s = {}\n", run.hung_after_s)).unwrap();
        let (timeline_s, config_s) = (timeline.display().to_string(), config.display().to_string());
        let respawn = if run.respawn { "--respawn" } else { "--no-respawn" };
        let out = run_lockstep_with(
            &ns,
            &dir,
            Some("worlds/flat.toml"),
            16.0,
            &["--faults", &timeline_s, "--config", &config_s, respawn],
        );
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        let s = summary(&dir);
        let events = logged(&s);
        let kinds = |process: &str| -> Vec<String> {
            events
                .iter()
                .filter(|e| e.process == process && e.kind.starts_with("process-"))
                .map(|e| e.kind.clone())
                .collect()
        };
        let ended = s["ended_early"].as_str().unwrap_or_default().to_string();
        let (distance, cycles) = (s["distance_m"].as_f64().unwrap(), s["step_cycles"].as_u64().unwrap());
        eprintln!(
            "{}: walked {distance:.2} m in {:.1} s, {cycles} step cycles; ended early: {ended:?}; main: {:?}",
            run.tag,
            s["sim_seconds"],
            kinds("main")
        );
        let walks_on = run.tag != "main-kill" && run.tag != "main-hung" && !run.tag.starts_with("body");
        if walks_on {
            assert!(out.status.success(), "{}: {stderr}", run.tag);
            assert!(ended.is_empty(), "{}: {ended}", run.tag);
            // 4 s of walking before, and at least as much after (the whole run walks 1.3 m).
            assert!(distance > 0.6, "{}: walked {distance} m", run.tag);
            assert!(cycles >= 8, "{}: {cycles} step cycles", run.tag);
            assert_eq!(s["fell"], false, "{}", run.tag);
            for axis in ["max_abs_roll_deg", "max_abs_pitch_deg"] {
                assert!(s[axis].as_f64().unwrap() < 15.0, "{}: {axis} {}", run.tag, s[axis]);
            }
            assert_eq!(s["false_alarms"], 0, "{}: {events:?}", run.tag);
            let legs_held = std::fs::read_to_string(dir.join("leg-L1.log"))
                .unwrap()
                .contains("main-proc is silent; the leg holds");
            let started_again = std::fs::read_to_string(dir.join("main.log"))
                .unwrap()
                .contains("the walk starts again from a stand");
            match run.tag {
                "main-kill-respawn" => assert_eq!(kinds("main"), ["process-died", "process-restarted"]),
                "main-stop-cont" => {
                    assert_eq!(kinds("main"), ["process-stopped", "process-continued"]);
                    assert!(
                        legs_held && started_again,
                        "held {legs_held}, started again {started_again}"
                    );
                }
                _ => {
                    assert_eq!(kinds("main"), ["process-stopped", "process-died", "process-restarted"]);
                    let died = events.iter().find(|e| e.kind == "process-died").unwrap();
                    assert!(died.detail.contains("hung"), "{died:?}");
                    assert!(legs_held);
                }
            }
        } else {
            assert_eq!(out.status.code(), Some(1), "{}: {stderr}", run.tag);
            let (who, why) = match run.tag {
                "main-kill" => ("main", "main died"),
                "main-hung" => ("main", "main hung"),
                "body-kill" => ("body", "body died"),
                _ => ("body", "body hung"),
            };
            assert!(ended.starts_with(why), "{}: {ended}", run.tag);
            assert!(stderr.contains(why), "{}: {stderr}", run.tag);
            // It stopped at once, not at the end of its duration; and body-sim is never restarted.
            assert!(s["sim_seconds"].as_f64().unwrap() < 16.0, "{}", run.tag);
            assert!(!kinds(who).contains(&"process-restarted".to_string()), "{}", run.tag);
            // The others were stopped cleanly by the launcher.
            for (name, status, _) in processes(&s).into_iter().filter(|(n, _, _)| n != who) {
                assert_eq!(status, Some(0), "{}: {name}", run.tag);
            }
        }
        assert_clean(&ns);
    }
}
