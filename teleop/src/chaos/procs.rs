//! The processes of a run as the kernel sees them (`/proc`): who is whose child, who is
//! stopped, who is left behind. Linux only, as the campaign's signals are.

use std::path::Path;

/// A process: its pid and its command line's words.
#[derive(Debug, Clone)]
pub struct Proc {
    pub pid: i32,
    pub args: Vec<String>,
}

fn stat(pid: i32) -> Option<String> {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()
}

/// The state letter of `pid` (`R`, `S`, `T` stopped, `Z` zombie, ...), `None` if gone.
pub fn state(pid: i32) -> Option<char> {
    let s = stat(pid)?;
    // The command name is in parentheses and may hold spaces: the state follows the last ')'.
    s[s.rfind(')')? + 1..]
        .split_whitespace()
        .next()?
        .chars()
        .next()
}

fn parent(pid: i32) -> Option<i32> {
    let s = stat(pid)?;
    s[s.rfind(')')? + 1..]
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn args(pid: i32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| {
            b.split(|c| *c == 0)
                .filter(|w| !w.is_empty())
                .map(|w| String::from_utf8_lossy(w).into_owned())
                .collect()
        })
        .unwrap_or_default()
}

fn all() -> Vec<i32> {
    std::fs::read_dir("/proc")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        })
        .unwrap_or_default()
}

/// The live (not zombie) children of `pid`.
pub fn children(pid: i32) -> Vec<Proc> {
    all()
        .into_iter()
        .filter(|p| parent(*p) == Some(pid) && state(*p).is_some_and(|s| s != 'Z'))
        .map(|p| Proc {
            pid: p,
            args: args(p),
        })
        .collect()
}

/// The child of `pid` playing `role` (its first argument after the executable).
pub fn child_in_role(pid: i32, role: &str) -> Option<Proc> {
    children(pid)
        .into_iter()
        .find(|p| p.args.get(1).map(String::as_str) == Some(role))
}

/// Every live process (but this one) whose command line names `dir`: what a run left behind.
pub fn naming(dir: &Path) -> Vec<Proc> {
    let needle = dir.to_string_lossy().into_owned();
    let me = std::process::id() as i32;
    all()
        .into_iter()
        .filter(|p| *p != me && state(*p).is_some_and(|s| s != 'Z'))
        .map(|p| Proc {
            pid: p,
            args: args(p),
        })
        .filter(|p| p.args.iter().any(|a| a.contains(&needle)))
        .collect()
}

/// Send `signal` to `pid`; false if it is gone.
pub fn signal(pid: i32, signal: libc::c_int) -> bool {
    // SAFETY: kill(2) with a pid we found and a valid signal number.
    unsafe { libc::kill(pid, signal) == 0 }
}

#[cfg(test)]
mod tests {
    #[test]
    fn this_process_is_running_and_its_parent_known() {
        let me = std::process::id() as i32;
        assert!(matches!(super::state(me), Some('R' | 'S')));
        assert!(super::parent(me).is_some());
        assert!(super::state(i32::MAX).is_none());
    }

    #[test]
    fn a_stopped_child_reads_as_stopped_and_is_found_by_its_arguments() {
        let dir = std::env::temp_dir().join(format!("chaos-procs-{}", std::process::id()));
        // `$0` of the shell is the folder, as a run's programs name theirs.
        let mut child = std::process::Command::new("sh")
            .args(["-c", "sleep 30; true"])
            .arg(dir.as_os_str())
            .spawn()
            .unwrap();
        let pid = child.id() as i32;
        assert!(super::signal(pid, libc::SIGSTOP));
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while super::state(pid) != Some('T') {
            assert!(std::time::Instant::now() < deadline, "never stopped");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(super::naming(&dir).len(), 1);
        assert!(super::children(std::process::id() as i32)
            .iter()
            .any(|p| p.pid == pid));
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(super::naming(&dir).is_empty());
    }
}
