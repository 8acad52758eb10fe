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

/// body-sim's output and exit status for `args`.
fn body_sim(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_body-sim"))
        .args(args)
        .output()
        .unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_drive_log_that_is_missing_malformed_or_of_another_world_is_named_and_exits_2() {
    let dir = std::env::temp_dir().join(format!("hannibal-cli-drives-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (code, err) = body_sim(&["--replay-drives", "/no/such/drives.csv"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("/no/such/drives.csv"), "{err}");

    let malformed = dir.join("malformed.csv");
    std::fs::write(&malformed, "# hannibal drive log v1, world default\n1,0.1,0.2\n").unwrap();
    let (code, err) = body_sim(&["--replay-drives", malformed.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(err.contains("line 2: 2 drives where a frame has 18"), "{err}");

    let other = dir.join("other.csv");
    std::fs::write(&other, "# hannibal drive log v1, world flat\n").unwrap();
    let (code, err) = body_sim(&["--replay-drives", other.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(err.contains("recorded on world `flat`, not on `default`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
