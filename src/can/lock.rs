//! One console per bus: an exclusive `flock` on a file named after the bus URI, held while
//! connected. A second pkmctl (or a second session in this process) on the same URI is
//! refused at connect, naming the holder's pid. The kernel drops the lock when its holder
//! exits, even on `kill -9`, so a stale lock never blocks the rig.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// The held lock; dropping it frees the bus.
#[derive(Debug)]
pub struct BusLock {
    path: PathBuf,
    // Kept open: the flock lives as long as this descriptor.
    _file: File,
}

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "bus {uri} is in use by another pkmctl (pid {holder}; lock {path}): one console per rig"
    )]
    Held {
        uri: String,
        holder: String,
        path: PathBuf,
    },
    #[error("bus {uri}: cannot open the lock file {path}: {source}")]
    Open {
        uri: String,
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The lock file of `uri` in `dir`: the URI with every character but [A-Za-z0-9.-] as `_`.
/// A serial device is named by its canonical path, so two names of one adapter share a lock.
pub fn lock_path(dir: &Path, uri: &str) -> PathBuf {
    let canonical = match uri.split_once(':') {
        Some(("slcan", rest)) => {
            // The bitrate does not make it another bus.
            let dev = rest.split_once('@').map_or(rest, |(d, _)| d);
            let dev = std::fs::canonicalize(dev)
                .map(|p| p.display().to_string())
                .unwrap_or_else(|_| dev.to_string());
            format!("slcan:{dev}")
        }
        _ => uri.to_string(),
    };
    let name: String = canonical
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    dir.join(format!("pkmctl-bus-{name}.lock"))
}

impl BusLock {
    /// Lock `uri` with a lock file in the system's temporary directory.
    pub fn acquire(uri: &str) -> Result<BusLock, LockError> {
        BusLock::acquire_in(&std::env::temp_dir(), uri)
    }

    pub fn acquire_in(dir: &Path, uri: &str) -> Result<BusLock, LockError> {
        let path = lock_path(dir, uri);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|source| LockError::Open {
                uri: uri.to_string(),
                path: path.clone(),
                source,
            })?;
        // SAFETY: flock on a descriptor we own; no memory is passed.
        let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if r != 0 {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            return Err(LockError::Held {
                uri: uri.to_string(),
                holder: if holder.is_empty() {
                    "unknown".into()
                } else {
                    holder.to_string()
                },
                path,
            });
        }
        // Ours now: say who holds it, for the message the next console gets.
        let _ = file.set_len(0);
        let _ = file.rewind();
        let _ = write!(file, "{}", std::process::id());
        let _ = file.flush();
        Ok(BusLock { path, _file: file })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pkmctl-lock-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_lock_on_one_uri_is_refused_naming_the_holder_and_freed_on_drop() {
        let d = dir("second");
        let first = BusLock::acquire_in(&d, "slcan+tcp:127.0.0.1:5000").unwrap();
        let e = BusLock::acquire_in(&d, "slcan+tcp:127.0.0.1:5000").unwrap_err();
        let text = e.to_string();
        assert!(text.contains("in use by another pkmctl"), "{text}");
        assert!(
            text.contains(&format!("pid {}", std::process::id())),
            "{text}"
        );
        // Another bus is another lock.
        let other = BusLock::acquire_in(&d, "socketcan:can1").unwrap();
        drop(first);
        let again = BusLock::acquire_in(&d, "slcan+tcp:127.0.0.1:5000").unwrap();
        drop((again, other));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn lock_names_are_file_names_and_ignore_the_slcan_bitrate() {
        let d = Path::new("/tmp");
        assert_eq!(
            lock_path(d, "socketcan:can0"),
            Path::new("/tmp/pkmctl-bus-socketcan_can0.lock")
        );
        assert_eq!(
            lock_path(d, "slcan:/nonexistent/ttyACM0@500k"),
            lock_path(d, "slcan:/nonexistent/ttyACM0")
        );
    }
}
