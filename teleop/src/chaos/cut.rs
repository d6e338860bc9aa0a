//! `partition` and `loss`: one arm cut from the relay, both directions, for a drawn time, or a
//! drawn share of their segments dropped, by the kernel's packet filter: DROP rules (with the
//! random match, for a share) on the TCP connections between the two processes (found in
//! `/proc`), taken away when the time is up. What `tc netem loss` would do; this VM's kernel
//! has no queueing disciplines (docs/guide/chaos.md). Needs root.

use super::procs;
use anyhow::{bail, Context, Result};
use std::collections::HashSet;
use std::process::Command;

/// One TCP connection's two ports, and its family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Link {
    v6: bool,
    /// The first process's port.
    a_port: u16,
    /// The other's.
    b_port: u16,
}

/// `pid`'s established TCP connections: (v6, local port, remote port).
fn connections(pid: i32) -> HashSet<(bool, u16, u16)> {
    let tcp = procs::tcp_sockets(pid);
    procs::fd_targets(pid)
        .unwrap_or_default()
        .iter()
        .filter_map(|t| tcp.get(&procs::socket_inode(t)?))
        .filter(|s| s.state == procs::TCP_ESTABLISHED)
        .map(|s| (s.v6, s.local_port, s.remote_port))
        .collect()
}

/// The TCP connections between processes `a` and `b` (every one on this host: loopback).
fn links(a: i32, b: i32) -> Vec<Link> {
    let theirs = connections(b);
    let mut v: Vec<Link> = connections(a)
        .into_iter()
        .filter(|(v6, l, r)| theirs.contains(&(*v6, *r, *l)))
        .map(|(v6, a_port, b_port)| Link { v6, a_port, b_port })
        .collect();
    v.sort_by_key(|l| (l.v6, l.a_port, l.b_port));
    v
}

/// The comment every rule of a run carries, so that none outlives it unnoticed.
fn tag(session: &str) -> String {
    format!("teleop-chaos-{session}")
}

fn filter(v6: bool, op: &str, rule: &[String]) -> Result<()> {
    let bin = if v6 { "ip6tables" } else { "iptables" };
    let out = Command::new(bin)
        .args(["-w", op, "OUTPUT"])
        .args(rule)
        .output()
        .with_context(|| format!("running {bin}"))?;
    if !out.status.success() {
        bail!(
            "{bin} {op} OUTPUT {}: {}",
            rule.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// The packet filter answers (root, and the tools are there).
pub fn may_filter() -> Result<(), String> {
    for bin in ["iptables", "ip6tables"] {
        match Command::new(bin).args(["-w", "-S", "OUTPUT"]).output() {
            Ok(o) if o.status.success() => {}
            Ok(o) => {
                return Err(format!(
                    "{bin}: {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                ))
            }
            Err(e) => return Err(format!("{bin}: {e}")),
        }
    }
    Ok(())
}

/// A partition in force: the rules that make it.
#[derive(Debug)]
pub struct Cut {
    rules: Vec<(bool, Vec<String>)>,
    /// This cut's own comment (the run's tag and its number in the run).
    tag: String,
}

impl Cut {
    /// Cut every TCP connection between `a` and `b`, both ways, or drop `share` of their
    /// segments. `Err` if there is none (the fault would cut nothing) or a rule could not be
    /// put.
    pub fn between(a: i32, b: i32, session: &str, n: usize, share: Option<f64>) -> Result<Cut> {
        let links = links(a, b);
        if links.is_empty() {
            bail!("no TCP connection between the two processes to cut");
        }
        let mut cut = Cut {
            rules: Vec::new(),
            tag: format!("{}-{n}", tag(session)),
        };
        for l in links {
            for (from, to) in [(l.a_port, l.b_port), (l.b_port, l.a_port)] {
                let mut rule: Vec<String> = [
                    "-p",
                    "tcp",
                    "--sport",
                    &from.to_string(),
                    "--dport",
                    &to.to_string(),
                    "-m",
                    "comment",
                    "--comment",
                    &cut.tag,
                ]
                .map(String::from)
                .to_vec();
                if let Some(p) = share {
                    rule.extend(
                        ["-m", "statistic", "--mode", "random", "--probability"].map(String::from),
                    );
                    rule.push(format!("{p:.2}"));
                }
                rule.extend(["-j", "DROP"].map(String::from));
                filter(l.v6, "-I", &rule)?;
                cut.rules.push((l.v6, rule));
            }
        }
        Ok(cut)
    }

    /// Mend it: take its rules away. Returns the segments they dropped (the filter's own
    /// counts).
    pub fn mend(mut self) -> Result<u64> {
        let dropped = self.dropped();
        for (v6, rule) in std::mem::take(&mut self.rules) {
            filter(v6, "-D", &rule)?;
        }
        Ok(dropped)
    }

    /// The packets this cut's rules have dropped so far (`iptables -L -v -x`: the first
    /// column of each rule's line).
    fn dropped(&self) -> u64 {
        let tagged = format!("/* {} */", self.tag);
        ["iptables", "ip6tables"]
            .iter()
            .filter_map(|bin| {
                Command::new(bin)
                    .args(["-w", "-L", "OUTPUT", "-v", "-x", "-n"])
                    .output()
                    .ok()
            })
            .flat_map(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .filter(|l| l.contains(&tagged))
                    .filter_map(|l| l.split_whitespace().next()?.parse::<u64>().ok())
                    .collect::<Vec<_>>()
            })
            .sum()
    }
}

impl Drop for Cut {
    fn drop(&mut self) {
        for (v6, rule) in std::mem::take(&mut self.rules) {
            let _ = filter(v6, "-D", &rule);
        }
    }
}

/// Rules of `session` still in the filter: what a run must not leave behind.
pub fn rules_left(session: &str) -> Vec<String> {
    let tag = tag(session);
    ["iptables", "ip6tables"]
        .iter()
        .filter_map(|bin| Command::new(bin).args(["-w", "-S", "OUTPUT"]).output().ok())
        .flat_map(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .filter(|l| l.contains(&tag))
                .map(String::from)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_connection_is_found_from_both_ends() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let client = std::net::TcpStream::connect(listener.local_addr().unwrap()).unwrap();
        let (server, _) = listener.accept().unwrap();
        let (c, s) = (
            client.local_addr().unwrap().port(),
            server.local_addr().unwrap().port(),
        );
        let me = std::process::id() as i32;
        let mine = super::connections(me);
        assert!(
            mine.contains(&(false, c, s)) && mine.contains(&(false, s, c)),
            "{mine:?}"
        );
        // Both ends are this process: the link is found once from each end.
        let links = super::links(me, me);
        assert!(
            links.iter().any(|l| (l.a_port, l.b_port) == (c, s)),
            "{links:?}"
        );
        assert!(
            links.iter().any(|l| (l.a_port, l.b_port) == (s, c)),
            "{links:?}"
        );
        drop((client, server));
    }
}
