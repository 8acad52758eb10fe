//! The launcher's command line: bad input is named, exits with status 2, and starts nothing; the
//! floor measurement writes every figure; a sweep runs the stack once per seed.

use std::process::Command;

fn hannibal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hannibal"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn an_unknown_flag_or_subcommand_exits_2() {
    let out = hannibal(&["run", "--ns", "cli-launch-flag", "--turbo"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--turbo"));
    assert_eq!(hannibal(&["dance"]).status.code(), Some(2));
}

#[test]
fn ps_of_an_empty_namespace_says_so() {
    let out = hannibal(&["ps", "--ns", "cli-launch-empty"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("no processes"));
}

#[test]
fn the_floor_writes_every_figure_of_every_transport_as_json() {
    let json = std::env::temp_dir().join(format!("hannibal-floor-test-{}.json", std::process::id()));
    let json_s = json.display().to_string();
    let out = hannibal(&["floor", "--samples", "20", "--json", &json_s]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json);
    assert!(report["machine"]["cores"].as_u64().unwrap() >= 1);
    let floor = report["floor"].as_array().unwrap();
    let modes: Vec<&str> = floor.iter().map(|f| f["mode"].as_str().unwrap()).collect();
    assert_eq!(
        modes,
        ["iceoryx2-event", "iceoryx2-sem-event", "iceoryx2-poll", "udp", "unix"]
    );
    for f in floor {
        for path in ["one_hop", "round_trip"] {
            let p = &f[path];
            assert_eq!(p["samples"].as_u64(), Some(20), "{f}");
            let figures: Vec<f64> = ["p50_us", "p90_us", "p99_us", "p999_us", "max_us"]
                .iter()
                .map(|k| p[k].as_f64().unwrap_or_else(|| panic!("{path}.{k} in {f}")))
                .collect();
            assert!(figures.windows(2).all(|w| w[0] <= w[1]), "percentiles in order: {f}");
        }
        assert_eq!(f["lost"].as_u64(), Some(0), "{f}");
    }
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("| iceoryx2-event round trip | 2 | 20 |"), "{table}");
    // Nothing of the floor's namespaces is left in /dev/shm, the iceoryx2 root or the temp dir.
    let entries: Vec<String> = [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/services",
        "/tmp/iceoryx2/nodes",
    ]
    .iter()
    .map(std::path::PathBuf::from)
    .chain([std::env::temp_dir()])
    .filter_map(|d| std::fs::read_dir(d).ok())
    .flatten()
    .flatten()
    .map(|e| e.file_name().to_string_lossy().to_string())
    .collect();
    for f in floor {
        let prefix = format!("hannibal_{}_", f["namespace"].as_str().unwrap());
        let left: Vec<&String> = entries.iter().filter(|n| n.contains(&prefix)).collect();
        assert!(left.is_empty(), "{left:?}");
    }
}

#[test]
fn bad_floor_and_bench_input_exits_2() {
    let out = hannibal(&["floor", "--samples", "0"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--samples"));
    let out = hannibal(&["bench", "--fast"]);
    assert_eq!(out.status.code(), Some(2));
    let out = hannibal(&["run", "--transport", "tcp", "--ns", "cli-launch-tcp"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("tcp"));
}

#[test]
fn a_sweep_runs_the_stack_once_per_seed_and_tabulates_each_run() {
    let dir = std::env::temp_dir().join(format!("hannibal-sweep-test-{}", std::process::id()));
    let json = dir.join("sweep.json");
    let (dir_s, json_s) = (dir.display().to_string(), json.display().to_string());
    let world = concat!(env!("CARGO_MANIFEST_DIR"), "/../worlds/flat.toml");
    let out = hannibal(&[
        "sweep",
        "--world",
        world,
        "--duration",
        "2",
        "--seeds",
        "1,2",
        "--ns",
        "cli-sweep",
        "--run-dir",
        &dir_s,
        "--json",
        &json_s,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("| seed | body x (m) |"), "{table}");
    assert!(table.contains("2 of 2 runs did not fall"), "{table}");
    let runs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = runs.as_array().unwrap();
    assert_eq!(
        runs.iter().map(|r| r["seed"].as_u64().unwrap()).collect::<Vec<_>>(),
        [1, 2]
    );
    for r in runs {
        assert!(r["sim_seconds"].as_f64().unwrap() >= 1.99, "{r}");
        assert_eq!(r["lockstep"], serde_json::Value::Bool(true));
        let seed = r["seed"].as_u64().unwrap();
        assert!(dir.join(format!("seed-{seed}/summary.json")).exists());
        let prefix = format!("hannibal_cli-sweep-s{seed}_");
        let left: Vec<String> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|n| n.contains(&prefix))
            .collect();
        assert!(left.is_empty(), "{left:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_sweep_input_is_named_and_exits_2() {
    let out = hannibal(&["sweep", "--seeds", "3-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("backwards"));
    let out = hannibal(&["sweep", "--duration=-1", "--ns", "cli-sweep-bad"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--duration"));
    let out = hannibal(&["sweep", "--world", "/nonexistent/world.toml", "--ns", "cli-sweep-bad"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("world.toml"));
}

#[test]
fn a_bad_cpu_map_or_priority_is_named_exits_2_and_starts_nothing() {
    for (args, what) in [
        (&["--cpus", "body=99"][..], "CPU 99 is not one the stack may run on"),
        (&["--cpus", "arm=0"][..], "no process `arm`"),
        (&["--realtime", "120"][..], "priority is from 1 to 99, not `120`"),
        (&["--realtime", "legs=20,wing=5"][..], "no process `wing`"),
    ] {
        let mut all = vec!["run", "--headless", "--duration", "1", "--ns", "cli-bad-cpus"];
        all.extend(args);
        let out = hannibal(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(what), "{args:?}: {err}");
    }
    // Real-time processes that look for their frames would starve body-sim.
    let config = std::env::temp_dir().join(format!("hannibal-cli-ahead-{}.toml", std::process::id()));
    std::fs::write(&config, "[timing]\nwake_ahead_us = 150\n").unwrap();
    let config_s = config.display().to_string();
    let out = hannibal(&[
        "run",
        "--headless",
        "--ns",
        "cli-bad-cpus",
        "--realtime",
        "10",
        "--config",
        &config_s,
    ]);
    let _ = std::fs::remove_file(&config);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("timing.wake_ahead_us"));
}

#[test]
fn a_bad_fault_command_is_named_and_exits_2() {
    let ns = ["--ns", "cli-launch-fault"];
    for (args, named) in [
        (vec!["fault", "L9", "ankle", "stuck"], "L9"),
        (vec!["fault", "L1", "elbow", "stuck"], "elbow"),
        (vec!["fault", "L1", "ankle", "melt"], "melt"),
        (vec!["fault", "L1", "ankle", "offset"], "offset needs a value"),
        (vec!["fault", "L1", "ankle", "offset", "nan"], "not a finite number"),
        (vec!["fault", "L1", "ankle", "offset", "900"], "outside"),
        (vec!["fault", "L1", "ankle", "noise", "1.5"], "outside 0..=1"),
        (vec!["fault", "L1", "ankle", "stuck", "3"], "takes no value"),
        (vec!["fault", "L1", "hip", "stuck"], "not on the joint hip"),
        (vec!["fault", "L1", "ankle", "motor-off"], "acts on a joint"),
        (vec!["fault", "L1", "knee", "shaft-shear", "2"], "takes no value"),
        (vec!["clear", "R7", "ankle"], "R7"),
    ] {
        let args: Vec<&str> = args.into_iter().chain(ns).collect();
        let out = hannibal(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?} should name `{named}`: {err}");
    }
}

#[test]
fn a_fault_command_without_a_running_stack_says_so_and_fails() {
    let out = hannibal(&["fault", "L1", "ankle", "offset", "-20", "--ns", "cli-launch-nobody"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no body-sim runs"));
}

#[test]
fn a_malformed_fault_timeline_is_named_exits_2_and_starts_nothing() {
    let dir = std::env::temp_dir();
    let file = |name: &str, text: &str| {
        let path = dir.join(format!("hannibal-cli-{}-{name}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    };
    let bad_leg = file(
        "leg",
        "[[events]]\nat_s = 1.0\naction = \"fault\"\nleg = \"L7\"\ntarget = \"ankle\"\nmode = \"stuck\"\n",
    );
    let late = file(
        "late",
        "[[events]]\nat_s = 50.0\naction = \"clear\"\nleg = \"L1\"\ntarget = \"ankle\"\n",
    );
    for (path, extra, named) in [
        (&bad_leg, vec![], "line 1: unknown leg `L7`"),
        (
            &late,
            vec!["--duration", "10"],
            "line 1: the event at 50 s comes after the run's --duration",
        ),
    ] {
        let path_s = path.display().to_string();
        let mut args = vec!["run", "--headless", "--ns", "cli-launch-timeline", "--faults", &path_s];
        args.extend(extra);
        let out = hannibal(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(named), "should name `{named}`: {err}");
    }
    let out = hannibal(&[
        "run",
        "--headless",
        "--ns",
        "cli-launch-timeline",
        "--faults",
        "/no/such/timeline.toml",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/timeline.toml"));
    for p in [bad_leg, late] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn a_signal_to_an_unknown_or_absent_process_is_named() {
    let out = hannibal(&["stop", "leg-L9", "--ns", "cli-launch-signal"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("unknown process `leg-L9`") && err.contains("leg-R3"),
        "{err}"
    );
    let out = hannibal(&["kill", "main", "--ns", "cli-launch-signal"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no main runs"));
    let out = hannibal(&["restart", "leg-L1", "--ns", "cli-launch-signal"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no launcher runs"));
    assert_eq!(
        hannibal(&["restart", "leg-X1", "--ns", "cli-launch-signal"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn a_bad_restart_delay_or_policy_is_named_and_exits_2() {
    let out = hannibal(&[
        "run",
        "--headless",
        "--ns",
        "cli-launch-policy",
        "--restart-delay",
        "nan",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--restart-delay"));
    let config = std::env::temp_dir().join(format!("hannibal-cli-{}-policy.toml", std::process::id()));
    std::fs::write(&config, "[restart.processes.leg-Q1]\nrespawn = true\n").unwrap();
    let config_s = config.display().to_string();
    let out = hannibal(&["run", "--headless", "--ns", "cli-launch-policy", "--config", &config_s]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("unknown process `leg-Q1`"), "{err}");
    let _ = std::fs::remove_file(config);
}
