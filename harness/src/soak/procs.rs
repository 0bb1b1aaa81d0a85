//! The processes of a soak and what is read about them: children killed when dropped, memory
//! from `/proc/PID/status`, iceoryx2's files in `/dev/shm` and the ones a process maps.

use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed when dropped, so an error leaves nothing behind.
pub(crate) struct Kid {
    pub child: Child,
}

impl Kid {
    /// Starts `cmd` with no stdin or stdout and its stderr to `log`.
    pub fn spawn(name: &'static str, cmd: &mut Command, log: &Path) -> Result<Kid> {
        let err =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(err))
            .spawn()
            .with_context(|| format!("starting {name}"))?;
        Ok(Kid { child })
    }

    /// Sends signal `sig`.
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid; no memory is touched.
        unsafe {
            libc::kill(self.child.id() as i32, sig);
        }
    }

    /// Waits up to `d` for the process to exit.
    pub fn wait_for(&mut self, d: Duration) -> Option<std::process::ExitStatus> {
        let t = Instant::now();
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if t.elapsed() > d {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Memory of a process from `/proc/PID/status`, KiB.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Mem {
    /// Resident set (`VmRSS`).
    pub rss: u64,
    /// Resident anonymous memory, the heap (`RssAnon`).
    pub anon: u64,
    /// Resident file-backed memory: the bank, the code (`RssFile`).
    pub file: u64,
    /// Resident shared memory (`RssShmem`).
    pub shmem: u64,
}

/// The memory of process `pid`, `None` when it is gone.
pub(crate) fn proc_mem(pid: u32) -> Option<Mem> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    mem_of_status(&s)
}

fn mem_of_status(s: &str) -> Option<Mem> {
    let field = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    Some(Mem {
        rss: field("VmRSS:")?,
        anon: field("RssAnon:").unwrap_or(0),
        file: field("RssFile:").unwrap_or(0),
        shmem: field("RssShmem:").unwrap_or(0),
    })
}

/// `iox2_*` files in /dev/shm: (count, bytes allocated).
pub(crate) fn shm_usage() -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let mut n = 0;
    let mut bytes = 0;
    if let Ok(d) = std::fs::read_dir("/dev/shm") {
        for e in d.filter_map(|e| e.ok()) {
            if e.file_name().to_string_lossy().starts_with("iox2_") {
                n += 1;
                bytes += e.metadata().map(|m| m.blocks() * 512).unwrap_or(0);
            }
        }
    }
    (n, bytes)
}

/// The iceoryx2 shared-memory files a process maps (`/proc/PID/maps`), with the bytes mapped
/// of each: this run's own segments, whatever else runs on the machine.
pub(crate) fn mapped_shm(pid: &str) -> std::collections::BTreeMap<PathBuf, u64> {
    let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/maps")) else {
        return std::collections::BTreeMap::new();
    };
    shm_of_maps(&text)
}

fn shm_of_maps(text: &str) -> std::collections::BTreeMap<PathBuf, u64> {
    let mut m = std::collections::BTreeMap::new();
    for line in text.lines() {
        let Some(i) = line.find("/dev/shm/iox2_") else {
            continue;
        };
        let path = line[i..].trim_end_matches(" (deleted)");
        let range = line.split_whitespace().next().unwrap_or("");
        let len = range
            .split_once('-')
            .and_then(|(a, b)| {
                Some(u64::from_str_radix(b, 16).ok()? - u64::from_str_radix(a, 16).ok()?)
            })
            .unwrap_or(0);
        *m.entry(PathBuf::from(path)).or_insert(0) += len;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_from_status() {
        let s = "Name:\tplaced\nVmRSS:\t  20480 kB\nRssAnon:\t 4096 kB\nRssFile:\t 16000 kB\nRssShmem:\t 384 kB\n";
        assert_eq!(
            mem_of_status(s),
            Some(Mem {
                rss: 20480,
                anon: 4096,
                file: 16000,
                shmem: 384
            })
        );
        assert_eq!(mem_of_status("Name:\tx\n"), None);
        assert_eq!(proc_mem(std::process::id()).map(|m| m.rss > 0), Some(true));
    }

    #[test]
    fn mapped_iceoryx2_segments_add_up_per_file() {
        let maps = "\
7f0000000000-7f0000001000 rw-s 00000000 00:1a 12 /dev/shm/iox2_a.data
7f0000002000-7f0000004000 rw-s 00001000 00:1a 12 /dev/shm/iox2_a.data
7f0000005000-7f0000006000 rw-s 00000000 00:1a 13 /dev/shm/iox2_b.data (deleted)
7f0000007000-7f0000008000 r--p 00000000 08:01 14 /usr/lib/libc.so.6
";
        let m = shm_of_maps(maps);
        assert_eq!(m.len(), 2);
        assert_eq!(m[Path::new("/dev/shm/iox2_a.data")], 0x3000);
        assert_eq!(m[Path::new("/dev/shm/iox2_b.data")], 0x1000);
    }
}
