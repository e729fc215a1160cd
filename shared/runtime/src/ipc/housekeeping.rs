//! Housekeeping of /dev/shm: checking that a prefix's files are this user's and usable, and
//! removing the leftovers no dead-node clean-up removes.

use super::config::root_dir;

/// Where iceoryx2 keeps the shared memory of every prefix (its node counter `…global_mgmt`, the
/// services' segments), world-writable and shared by all users.
pub const SHM_DIR: &str = "/dev/shm";

/// The files of the iceoryx2 prefix `prefix` in [`SHM_DIR`]: iceoryx2 names them
/// `<prefix><hash>_…`.
pub(super) fn shm_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    dir.filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name();
            let rest = name.to_str().and_then(|n| n.strip_prefix(prefix));
            rest.is_some_and(|r| r.len() > 21 && r.bytes().take(20).all(|b| b.is_ascii_hexdigit()))
        })
        .map(|e| e.path())
        .collect()
}

/// A user's name from /etc/passwd, else its uid.
fn user_name(uid: u32) -> String {
    let passwd = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
    passwd
        .lines()
        .map(|l| l.split(':').collect::<Vec<_>>())
        .find(|f| f.len() > 2 && f[2] == uid.to_string())
        .map_or_else(|| format!("uid {uid}"), |f| format!("{} (uid {uid})", f[0]))
}

/// A shared-memory file or directory of a prefix that no test can use, in words with the fix.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ForeignResource {
    /// This user's iceoryx2 directory is not this user's alone.
    #[error(
        "{} (this user's iceoryx2 directory) belongs to {owner} with mode {mode:03o}: it must be this user's alone; remove it, or set XDG_RUNTIME_DIR to a directory of this user's",
        dir.display()
    )]
    Directory {
        /// The directory.
        dir: std::path::PathBuf,
        /// Its owner's name.
        owner: String,
        /// Its permission bits.
        mode: u32,
    },
    /// A file of the prefix belongs to another user.
    #[error(
        "{shown} (iceoryx2 shared memory of the prefix {prefix}) belongs to {owner}, not to this user {me}: no test can start on this prefix; remove it as root or as its owner (rm {shown}), or choose another --ipc-prefix",
        shown = path.display()
    )]
    OthersFile {
        /// The file.
        path: std::path::PathBuf,
        /// The prefix.
        prefix: String,
        /// Its owner's name.
        owner: String,
        /// This user's name.
        me: String,
    },
    /// A file of the prefix this user cannot open for reading and writing.
    #[error(
        "{} (iceoryx2 shared memory of the prefix {prefix}) cannot be opened for reading and writing (mode {mode:03o}): no test can start on this prefix; `rths clean --ipc-prefix {prefix}` removes it",
        path.display()
    )]
    Unusable {
        /// The file.
        path: std::path::PathBuf,
        /// The prefix.
        prefix: String,
        /// Its permission bits.
        mode: u32,
    },
}

/// Checks that every shared-memory file of the iceoryx2 prefix `prefix` is this user's and usable:
/// another user's file (or one this user cannot open) makes every node creation on the prefix fail
/// ("UnableToGenerateUniqueNodeId"). The error names the file, its owner and the fix.
pub fn check_shm_files(prefix: &str) -> Result<(), ForeignResource> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for dir in [crate::prefix_lock::lock_dir(), root_dir()] {
        let Ok(meta) = std::fs::symlink_metadata(&dir) else {
            continue; // iceoryx2 makes it
        };
        if meta.uid() != me || meta.mode() & 0o022 != 0 || !meta.is_dir() {
            return Err(ForeignResource::Directory {
                dir,
                owner: user_name(meta.uid()),
                mode: meta.mode() & 0o777,
            });
        }
    }
    for path in shm_files(prefix) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue; // gone meanwhile
        };
        if meta.uid() != me {
            return Err(ForeignResource::OthersFile {
                path,
                prefix: prefix.to_string(),
                owner: user_name(meta.uid()),
                me: user_name(me),
            });
        }
        let c_path =
            std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap_or_default();
        // SAFETY: a NUL-terminated path that lives across the call.
        if unsafe { libc::access(c_path.as_ptr(), libc::R_OK | libc::W_OK) } != 0 {
            return Err(ForeignResource::Unusable {
                path,
                prefix: prefix.to_string(),
                mode: meta.mode() & 0o777,
            });
        }
    }
    Ok(())
}

/// Removes this user's leftovers of the iceoryx2 prefix `prefix` in [`SHM_DIR`] that no dead-node
/// clean-up removes: the node counter (`…global_mgmt`, which iceoryx2 leaves behind after every
/// run, clean or not) and files this user cannot open. Only for a prefix no daemon runs on.
pub fn remove_shm_leftovers(prefix: &str) -> Leftovers {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    let mut removed = Leftovers::default();
    for path in shm_files(prefix) {
        let mine = std::fs::symlink_metadata(&path).is_ok_and(|m| m.uid() == me);
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let unusable = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .is_err();
        let counter = name.ends_with(".global_mgmt");
        if mine && (counter || unusable) && std::fs::remove_file(&path).is_ok() {
            if counter && !unusable {
                removed.node_counters += 1;
            } else {
                removed.unusable += 1;
            }
        }
    }
    removed
}

/// What [`remove_shm_leftovers`] removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Leftovers {
    /// Node counters (`…global_mgmt`): every run leaves one, so removing it is routine.
    pub node_counters: usize,
    /// Files this user could not open: what a run that died, or a foreign process, left.
    pub unusable: usize,
}
