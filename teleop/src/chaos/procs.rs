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

/// What a process holds: what a restart beside it must not make grow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Holdings {
    /// Open file descriptors (`/proc/<pid>/fd`).
    pub fds: usize,
    /// Of them, the files, pipes and event descriptors: all but the sockets and Zenoh's
    /// shared-memory segments (`/dev/shm/*.zenoh`), which follow the peers a process is
    /// linked to (a restarted relay may open a second link to an arm, and its segment
    /// replaces the dead one's).
    pub plain_fds: usize,
    /// Sockets (TCP ones in `/proc/<pid>/net/tcp{,6}`) in a state other than established or
    /// listening: a connection whose other end has gone (`CLOSE_WAIT`), left open.
    pub stale_sockets: usize,
    /// Threads (`/proc/<pid>/task`).
    pub threads: usize,
    /// Of them, those the program started itself: all but Zenoh's runtime pools' (tokio pools
    /// named `app-<n>`, `acc-<n>`, `tx-<n>`, `rx-<n>`, `net-<n>`, numbered uniquely, whose
    /// blocking threads Zenoh starts on demand, up to 50 a pool, and which end after 10 s
    /// idle: an arm's pool grows by one after a reconnection and shrinks later, not a leak).
    /// A thread that inherited a pool thread's name (an unnamed one it started) is a second
    /// of that name, and counts here.
    pub own_threads: usize,
    /// Resident memory, KiB (`VmRSS:`).
    pub rss_kib: u64,
}

/// What `pid` holds now; `None` if it is gone (or a zombie, which holds nothing).
pub fn holdings(pid: i32) -> Option<Holdings> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<u64> {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    let targets = fd_targets(pid)?;
    let tcp = tcp_sockets(pid);
    let plain_fds = targets
        .iter()
        .filter(|t| {
            socket_inode(t).is_none() && !(t.starts_with("/dev/shm/") && t.ends_with(".zenoh"))
        })
        .count();
    let stale_sockets = targets
        .iter()
        .filter_map(|t| socket_inode(t))
        .filter(|inode| {
            tcp.get(inode)
                .is_some_and(|s| !matches!(s.state, TCP_ESTABLISHED | TCP_LISTEN))
        })
        .count();
    let names: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/task"))
        .ok()?
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim_end().to_string())
        .collect();
    let pools: std::collections::BTreeSet<&String> =
        names.iter().filter(|n| zenoh_pool_thread(n)).collect();
    Some(Holdings {
        fds: targets.len(),
        plain_fds,
        stale_sockets,
        threads: names.len(),
        own_threads: names.len() - pools.len(),
        rss_kib: field("VmRSS:")?,
    })
}

/// What `pid`'s descriptors point at (`/proc/<pid>/fd`): paths, `socket:[<inode>]`, ...
pub fn fd_targets(pid: i32) -> Option<Vec<String>> {
    Some(
        std::fs::read_dir(format!("/proc/{pid}/fd"))
            .ok()?
            .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
            .map(|t| t.to_string_lossy().into_owned())
            .collect(),
    )
}

/// The inode of a descriptor that is a socket.
pub fn socket_inode(target: &str) -> Option<u64> {
    target
        .strip_prefix("socket:[")?
        .strip_suffix(']')?
        .parse()
        .ok()
}

/// A TCP socket as the kernel lists it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TcpSocket {
    pub v6: bool,
    pub local_port: u16,
    pub remote_port: u16,
    /// The kernel's `tcp_states.h`: [`TCP_ESTABLISHED`], [`TCP_LISTEN`], `08` close-wait, ...
    pub state: u8,
}

pub const TCP_ESTABLISHED: u8 = 0x01;
pub const TCP_LISTEN: u8 = 0x0A;

/// The TCP sockets of `pid`'s network namespace (`/proc/<pid>/net/tcp{,6}`), by inode.
pub fn tcp_sockets(pid: i32) -> std::collections::HashMap<u64, TcpSocket> {
    let port = |addr: &str| u16::from_str_radix(addr.rsplit(':').next()?, 16).ok();
    let mut sockets = std::collections::HashMap::new();
    for (table, v6) in [("tcp", false), ("tcp6", true)] {
        let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let w: Vec<&str> = line.split_whitespace().collect();
            let (Some(l), Some(r), Some(st), Some(inode)) =
                (w.get(1), w.get(2), w.get(3), w.get(9))
            else {
                continue;
            };
            if let (Some(local_port), Some(remote_port), Ok(state), Ok(inode)) =
                (port(l), port(r), u8::from_str_radix(st, 16), inode.parse())
            {
                sockets.insert(
                    inode,
                    TcpSocket {
                        v6,
                        local_port,
                        remote_port,
                        state,
                    },
                );
            }
        }
    }
    sockets
}

/// A name Zenoh's runtime pools give their threads (`zenoh-runtime`'s `ZRuntime`).
fn zenoh_pool_thread(name: &str) -> bool {
    name.split_once('-').is_some_and(|(pool, n)| {
        ["app", "acc", "tx", "rx", "net"].contains(&pool)
            && !n.is_empty()
            && n.bytes().all(|b| b.is_ascii_digit())
    })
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
    fn files_opened_show_in_what_a_process_holds() {
        // Two shells, one holding two more files; each waits in `sleep` (exec'd: the shell's
        // descriptors are the sleep's).
        let spawn = |script: &str| {
            std::process::Command::new("sh")
                .args(["-c", script])
                .spawn()
                .unwrap()
        };
        let mut plain = spawn("exec sleep 30");
        let mut more = spawn("exec 3</dev/null 4</dev/null; exec sleep 30");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        let (a, b) = loop {
            let (a, b) = (
                super::holdings(plain.id() as i32).unwrap(),
                super::holdings(more.id() as i32).unwrap(),
            );
            if b.fds == a.fds + 2 || std::time::Instant::now() > deadline {
                break (a, b);
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        for c in [&mut plain, &mut more] {
            c.kill().unwrap();
            c.wait().unwrap();
        }
        assert_eq!(b.fds, a.fds + 2, "{a:?} {b:?}");
        assert_eq!(b.plain_fds, a.plain_fds + 2, "{a:?} {b:?}");
        assert_eq!((a.stale_sockets, b.stale_sockets), (0, 0));
        assert_eq!((a.threads, b.threads, a.own_threads), (1, 1, 1));
        assert!(super::zenoh_pool_thread("rx-12") && super::zenoh_pool_thread("app-0"));
        for n in ["rx-", "rows", "master-send", "tx-1a", "teleop"] {
            assert!(!super::zenoh_pool_thread(n), "{n}");
        }
        assert!(a.rss_kib > 0, "{a:?}");
        assert!(super::holdings(plain.id() as i32).is_none());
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
