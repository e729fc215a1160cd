//! Which test holds an iceoryx2 prefix. `scripts/run.sh` holds a lock file per prefix
//! (`flock`) for the whole test, in a directory only its user can write, with its pid and run
//! directory inside; the kernel drops the lock when the last process holding it ends (even by
//! kill -9), so a crash never leaves a stale lock.

use std::fs::{File, TryLockError};
use std::io::Read;
use std::path::PathBuf;

/// The directory of the lock files: `$XDG_RUNTIME_DIR/rths`, else `/tmp/rths-<uid>` (run.sh
/// creates it with mode 0700).
pub fn lock_dir() -> PathBuf {
    match std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        Some(d) => PathBuf::from(d).join("rths"),
        // SAFETY: getuid has no preconditions and cannot fail.
        None => PathBuf::from(format!("/tmp/rths-{}", unsafe { libc::getuid() })),
    }
}

/// The lock file of the iceoryx2 prefix `prefix`.
pub fn lock_path(prefix: &str) -> PathBuf {
    lock_dir().join(format!("{prefix}.lock"))
}

/// Who holds the iceoryx2 prefix `prefix`, if a live process does: the pid and the run directory
/// the holder wrote into its lock file.
pub fn holder(prefix: &str) -> Option<Holder> {
    let mut file = File::open(lock_path(prefix)).ok()?;
    match file.try_lock_shared() {
        Ok(()) => None, // nobody holds it; the lock ends with the file's closing
        Err(TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            Some(Holder::parse(&text))
        }
        Err(TryLockError::Error(_)) => None,
    }
}

/// The run directory of the last test run.sh started on the iceoryx2 prefix `prefix`, running or
/// not (its lock file stays behind, unlocked, naming it).
pub fn last_run(prefix: &str) -> Option<PathBuf> {
    let text = std::fs::read_to_string(lock_path(prefix)).ok()?;
    Holder::parse(&text).out.map(PathBuf::from)
}

/// The holder of a prefix's lock, as it describes itself.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Holder {
    /// The pid of the holding launcher.
    pub pid: Option<u32>,
    /// The run directory of its test.
    pub out: Option<String>,
}

impl Holder {
    /// Reads a lock file's `pid=N` and `out=DIR` lines.
    pub fn parse(text: &str) -> Self {
        let value = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(key))
                .map(|v| v.trim().to_string())
        };
        Holder {
            pid: value("pid=").and_then(|p| p.parse().ok()),
            out: value("out="),
        }
    }

    /// The holder in words, for error messages.
    pub fn describe(&self) -> String {
        let out = self.out.as_deref().unwrap_or("an unknown run directory");
        match self.pid {
            Some(pid) => format!("the test in {out} (run.sh pid {pid})"),
            None => format!("the test in {out}"),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_lock_file_names_its_holder() {
        let h = Holder::parse("pid=42\nout=runs/x\n");
        assert_eq!(h.pid, Some(42));
        assert_eq!(h.describe(), "the test in runs/x (run.sh pid 42)");
        assert_eq!(
            Holder::parse("").describe(),
            "the test in an unknown run directory"
        );
    }
}
