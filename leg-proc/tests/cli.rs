//! leg-proc's command line: a leg that does not exist is named and exits with status 2.

use std::process::Command;

#[test]
fn an_unknown_leg_is_named_and_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_leg-proc"))
        .args(["--leg", "L7"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("L7") && err.contains("L1 L2 L3 R1 R2 R3"), "{err}");
}

#[test]
fn a_bad_namespace_is_named_and_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_leg-proc"))
        .args(["--leg", "L1", "--ns", "a/b"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("namespace"));
}
