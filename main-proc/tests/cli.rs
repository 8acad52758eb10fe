//! main-proc's command line: bad input exits with status 2.

use std::process::Command;

#[test]
fn an_unknown_flag_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_main-proc"))
        .arg("--gait=gallop")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--gait"));
}

#[test]
fn a_malformed_config_file_is_named_and_exits_2() {
    let path = std::env::temp_dir().join(format!("main-proc-bad-config-{}.toml", std::process::id()));
    std::fs::write(&path, "[gait]\nstride_m = 'long'\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_main-proc"))
        .args(["--ns", "cli-main-bad-config", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("stride_m"), "{err}");
}
