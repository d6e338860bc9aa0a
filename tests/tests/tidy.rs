//! Rules a reader can check by reading the tree, checked here so they cannot drift
//! (rust-analyzer's `tidy`): one build for both README commands, the pure core free of I/O, one
//! wire module, the built-in scenario equal to its file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use tests::workspace;

/// `package version` -> resolved features, from `cargo tree`.
fn graph(args: &[&str]) -> BTreeMap<String, String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(workspace())
        .args(["tree", "--offline", "--prefix", "none", "-f", "{p}|{f}"])
        .args(args)
        .output()
        .expect("running cargo tree");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_once('|'))
        .map(|(p, f)| {
            let p = p.replace(" (*)", "");
            // Workspace members print their path; keep the name and version.
            let p = p.split(" (").next().unwrap_or_default().trim().to_string();
            (p, f.replace(" (*)", "").trim().to_string())
        })
        .collect()
}

/// `cargo test --release --workspace` and then `cargo run --release -p teleop` compile every
/// dependency once: each package of the binary's graph has the same features in the test
/// graph. When this fails, add the package with the test graph's features to
/// `workspace-hack/Cargo.toml`.
#[test]
fn the_binary_and_the_tests_resolve_every_dependency_alike() {
    let bin = graph(&["-p", "teleop", "-e", "normal,build"]);
    let all = graph(&["--workspace", "-e", "normal,build,dev"]);
    let drift: Vec<String> = bin
        .iter()
        .filter(|(p, f)| all.get(*p) != Some(f))
        .map(|(p, f)| {
            format!(
                "{p}: teleop [{f}], tests [{}]",
                all.get(p).map_or("-", |s| s)
            )
        })
        .collect();
    assert!(
        bin.len() > 100,
        "cargo tree listed only {} packages",
        bin.len()
    );
    assert!(
        drift.is_empty(),
        "features drift between the two README commands:\n{}",
        drift.join("\n")
    );
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// Lines of code, without `//` comments (so docs may name what the code must not use).
fn code_lines(path: &Path) -> Vec<(usize, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split("//").next().unwrap_or_default().to_string()))
        .collect()
}

#[test]
fn the_pure_core_does_no_io_and_keeps_no_time() {
    let forbidden = [
        "zenoh",
        "tokio",
        "std::fs",
        "std::thread",
        "std::net",
        "SystemTime",
        "Instant",
        "std::io",
        "println!",
        "eprintln!",
    ];
    let mut found = Vec::new();
    for f in rust_files(&workspace().join("common").join("src")) {
        for (n, line) in code_lines(&f) {
            for word in forbidden {
                if line.contains(word) {
                    found.push(format!("{}:{n}: {word}", f.display()));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "common must stay pure:\n{}",
        found.join("\n")
    );
}

#[test]
fn only_the_wire_module_names_the_codec() {
    let mut found = Vec::new();
    for krate in [
        "common",
        "net",
        "master",
        "slave",
        "channel-emulator",
        "teleop",
        "tests",
    ] {
        for f in rust_files(&workspace().join(krate)) {
            if f.ends_with("net/src/wire.rs") || f.ends_with("tests/tests/tidy.rs") {
                continue;
            }
            for (n, line) in code_lines(&f) {
                if line.contains("bincode") {
                    found.push(format!("{}:{n}", f.display()));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "bincode outside net/src/wire.rs:\n{}",
        found.join("\n")
    );
}

/// The scenario built into the binary (inside the `common` crate, so it packages on its own)
/// is the one in `scenarios/`, which compose mounts.
#[test]
fn the_built_in_paper_scenario_is_the_file() {
    let built_in = std::fs::read(workspace().join("common/src/scenario/paper.toml")).unwrap();
    let file = std::fs::read(workspace().join("scenarios/paper.toml")).unwrap();
    assert!(
        built_in == file,
        "common/src/scenario/paper.toml and scenarios/paper.toml differ: copy one onto the other"
    );
}
