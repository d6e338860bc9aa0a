//! `docker compose`: build the image FROM scratch, run the paper scenario as three containers
//! on a private network under a unique project name, and judge the files they wrote by the
//! same criteria as the local distributed run. Containers, networks and the image are removed
//! by project name afterwards, also on failure.
//!
//! Runs whenever a Docker engine answers; with `CI=true` it must run and fails loudly if none
//! answers.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::{assert_paper_run_criteria, json, scratch, teleop_bin, workspace};

fn docker_answers() -> bool {
    Command::new("docker")
        .args(["info", "--format", "{{.ServerVersion}}"])
        .output()
        .is_ok_and(|o| o.status.success())
}

/// `docker compose` (the v2 plugin) if present, else `docker-compose`.
fn compose_program() -> Vec<String> {
    let v2 = Command::new("docker").args(["compose", "version"]).output();
    if v2.is_ok_and(|o| o.status.success()) {
        vec!["docker".into(), "compose".into()]
    } else {
        vec!["docker-compose".into()]
    }
}

struct Project {
    name: String,
    image: String,
    runs: PathBuf,
}

impl Project {
    fn compose(&self, args: &[&str]) -> Output {
        let prog = compose_program();
        Command::new(&prog[0])
            .args(&prog[1..])
            .current_dir(workspace())
            .env("TELEOP_IMAGE", &self.image)
            .env("RUNS_DIR", &self.runs)
            .env("SCENARIO", "paper")
            .args(["-p", &self.name, "-f", "docker-compose.yml"])
            .args(args)
            .output()
            .expect("running compose")
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        let out = self.compose(&["down", "--volumes", "--remove-orphans", "--rmi", "all"]);
        if !out.status.success() {
            eprintln!("compose down: {}", String::from_utf8_lossy(&out.stderr));
        }
        let _ = Command::new("docker")
            .args(["rmi", "-f", &self.image])
            .output();
    }
}

fn show(out: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn paper_scenario_in_compose_matches_the_offline_run() {
    if !docker_answers() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true but no Docker engine answers `docker info`: the compose test must run in CI"
        );
        eprintln!("skipping the compose test: no Docker engine answers");
        return;
    }
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    let name = format!("teleoptest{}x{stamp}", std::process::id());
    let project = Project {
        image: format!("{name}:local"),
        runs: scratch("compose"),
        name,
    };
    let build = Command::new(workspace().join("docker").join("build.sh"))
        .current_dir(workspace())
        .arg(&project.image)
        .arg(teleop_bin())
        .output()
        .expect("running docker/build.sh");
    assert!(build.status.success(), "docker/build.sh: {}", show(&build));

    let out = project.compose(&["run", "--rm", "report"]);
    assert!(out.status.success(), "compose run: {}", show(&out));

    let dir: &Path = &project.runs.join("paper");
    let s = json(&dir.join("summary.json"));
    assert_paper_run_criteria(&s);
    for f in [
        "trajectory.csv",
        "channel.csv",
        "master.csv",
        "slave.csv",
        "plots/positions.png",
    ] {
        assert!(dir.join(f).exists(), "compose run did not write {f}");
    }
}
