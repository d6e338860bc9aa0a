//! `disk-full`: a run folder on a small tmpfs of its own (a real mount, so root), filled up at
//! the fault's tick and kept full to the run's end. After the run its files are copied out
//! to a plain folder of the same name, for the checks and for whoever reads the campaign,
//! and the mount is taken away (one left behind is named, as a process left running is).

use anyhow::{bail, Context, Result};
use std::ffi::CString;
use std::io::Write as _;
use std::os::unix::ffi::OsStrExt as _;
use std::path::{Path, PathBuf};

/// The tmpfs's size: a 6 s run of the paper's scenario writes about 4 MiB.
const SIZE: &str = "size=32m,mode=0755";

/// The file that fills it.
const FILLER: &str = ".chaos-disk-full";

/// This process may mount a tmpfs (root, and not a container without the capability): tried
/// on a folder of its own, then taken away. `Err` says why not.
pub fn may_mount() -> Result<(), String> {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("not root".into());
    }
    let probe = std::env::temp_dir().join(format!("teleop-chaos-probe-{}", std::process::id()));
    let tried = Tmpfs::mount(&probe).and_then(|t| {
        let mut t = t;
        t.unmount()
    });
    let _ = std::fs::remove_dir(&probe);
    tried.map_err(|e| format!("{e:#}"))
}

fn c_path(p: &Path) -> Result<CString> {
    CString::new(p.as_os_str().as_bytes()).context("a path with a NUL byte")
}

/// A run folder mounted as a tmpfs of its own.
pub struct Tmpfs {
    dir: PathBuf,
    /// Unmounted (by `finish`); if not, dropping it detaches the mount.
    done: bool,
}

impl Tmpfs {
    /// Mount a small tmpfs at `dir` (created, empty).
    pub fn mount(dir: &Path) -> Result<Tmpfs> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let (src, target, fstype, data) = (
            CString::new("teleop-chaos")?,
            c_path(dir)?,
            CString::new("tmpfs")?,
            CString::new(SIZE)?,
        );
        // SAFETY: mount(2) with NUL-terminated strings that outlive the call.
        let rc = unsafe {
            libc::mount(
                src.as_ptr(),
                target.as_ptr(),
                fstype.as_ptr(),
                0,
                data.as_ptr().cast(),
            )
        };
        if rc != 0 {
            bail!(
                "mounting a tmpfs at {}: {}",
                dir.display(),
                std::io::Error::last_os_error()
            );
        }
        Ok(Tmpfs {
            dir: dir.to_path_buf(),
            done: false,
        })
    }

    /// Fill it: write until the kernel says there is no space left. Returns the bytes written.
    pub fn fill(&self) -> u64 {
        let Ok(mut f) = std::fs::File::create(self.dir.join(FILLER)) else {
            return 0;
        };
        let chunk = vec![0u8; 1 << 20];
        let mut written = 0u64;
        loop {
            match f.write(&chunk) {
                Ok(0) | Err(_) => return written,
                Ok(n) => written += n as u64,
            }
        }
    }

    /// Take the filler away, copy the folder out, unmount it and put the copy in its place.
    pub fn finish(mut self) -> Result<()> {
        let _ = std::fs::remove_file(self.dir.join(FILLER));
        let mut copy = self.dir.as_os_str().to_owned();
        copy.push(".copy");
        let copy = PathBuf::from(copy);
        copy_tree(&self.dir, &copy)?;
        self.unmount()?;
        std::fs::remove_dir(&self.dir)?;
        std::fs::rename(&copy, &self.dir)?;
        Ok(())
    }
}

impl Tmpfs {
    /// Unmount, retrying for 2 s while it is busy: a file of it may still be open for an
    /// instant in a child another job of the campaign has forked and not yet exec'd (the
    /// descriptors close on exec; seed 1's run 111 of an all-kinds campaign with two jobs).
    fn unmount(&mut self) -> Result<()> {
        let target = c_path(&self.dir)?;
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        loop {
            // SAFETY: umount2(2) with a NUL-terminated path that outlives the call.
            if unsafe { libc::umount2(target.as_ptr(), 0) } == 0 {
                self.done = true;
                return Ok(());
            }
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::EBUSY) || std::time::Instant::now() > deadline {
                bail!("a tmpfs left mounted at {}: {e}", self.dir.display());
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        if !self.done {
            if let Ok(target) = c_path(&self.dir) {
                // SAFETY: umount2(2) with a NUL-terminated path that outlives the call.
                unsafe { libc::umount2(target.as_ptr(), libc::MNT_DETACH) };
            }
        }
    }
}

fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type()?.is_dir() {
            copy_tree(&src, &dst)?;
        } else {
            std::fs::copy(&src, &dst).with_context(|| format!("copying {}", src.display()))?;
        }
    }
    Ok(())
}

/// Mounts under `dir` still in the kernel's table: what a campaign must not leave behind.
pub fn mounts_under(dir: &Path) -> Vec<String> {
    let needle = dir.to_string_lossy().into_owned();
    std::fs::read_to_string("/proc/self/mounts")
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_whitespace().nth(1))
        .filter(|m| m.starts_with(&needle))
        .map(String::from)
        .collect()
}
