//! The command line documents itself. (This test also makes `cargo test --workspace` build
//! the `teleop` binary that the integration tests in `tests/` run.)

use std::process::Command;

#[test]
fn help_lists_the_public_subcommands_and_hides_the_roles() {
    let out = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let all = String::from_utf8_lossy(&out.stdout);
    // The list of commands (the tour after it names the programs by their own binaries).
    let help = all
        .split("Commands:")
        .nth(1)
        .and_then(|c| c.split("Options:").next())
        .unwrap_or_else(|| panic!("--help has no command list:\n{all}"));
    assert!(all.contains(teleop::TOUR), "--help ends with the tour");
    for cmd in [
        "sim", "run", "report", "paper", "sweep", "bench", "collect", "certs",
    ] {
        assert!(
            help.contains(&format!("  {cmd} ")),
            "--help lacks {cmd}:\n{help}"
        );
    }
    for hidden in ["master", "slave", "channel-emulator"] {
        assert!(
            !help.contains(&format!("  {hidden} ")),
            "--help shows the internal role {hidden}"
        );
    }
    let out = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(["sim", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--scenario",
        "--set",
        "--delay-model",
        "--out",
        "--log-every",
        "--no-plots",
    ] {
        assert!(help.contains(flag), "sim --help lacks {flag}");
    }
}
