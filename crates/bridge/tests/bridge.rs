//! The `labelfuse-bridge` binary's front end: it names what is wrong with
//! its arguments and network file before it opens anything. (Its work
//! between two hosts is tested in `labelfuse-cli`'s `tests/hosts.rs`, which
//! runs it through `labelfuse launch --host` in network namespaces.)
#![allow(clippy::unwrap_used)] // test code: an unwrap is the assertion

use std::process::{Command, Output};

use labelfuse_testkit::assert_refused;

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_labelfuse-bridge"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

#[test]
fn its_help_says_what_it_carries() {
    let o = bridge(&["--help"]);
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(
        help.contains("--config") && help.contains("--host") && help.contains("Zenoh"),
        "{help}"
    );
}

#[test]
fn a_missing_file_or_an_unknown_host_is_named() {
    assert_refused(
        &bridge(&["--config", "no/such/net.toml", "--host", "A"]),
        &["no/such/net.toml"],
    );
    let split = labelfuse_testkit::bundled("config/networks/scenario2-hosts.toml");
    assert_refused(
        &bridge(&["--config", split.to_str().unwrap(), "--host", "nowhere"]),
        &["no host \"nowhere\"", "mast", "cabinet"],
    );
    // A network on one host has nothing to bridge.
    let single = labelfuse_testkit::bundled("config/networks/scenario2.toml");
    assert_refused(
        &bridge(&["--config", single.to_str().unwrap(), "--host", "A"]),
        &["no host \"A\"", "it runs on one host"],
    );
}
