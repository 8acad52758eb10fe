//! The launcher's command line: bad input is named, exits with status 2, and starts nothing.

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
