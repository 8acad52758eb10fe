//! body-sim's command line: bad input is named and exits with status 2.

use std::process::Command;

#[test]
fn a_missing_world_file_is_named_and_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_body-sim"))
        .args(["--ns", "cli-body-missing-world", "--world", "/no/such/world.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/no/such/world.toml"), "{err}");
}

#[test]
fn an_unknown_flag_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_body-sim"))
        .arg("--warp-speed")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--warp-speed"));
}
