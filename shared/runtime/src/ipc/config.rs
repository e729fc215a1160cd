//! The iceoryx2 configuration of a test (its prefix and this user's root path) and the error
//! every iceoryx2 call here fails with.

use iceoryx2::prelude::*;
use std::os::unix::fs::DirBuilderExt;

/// An iceoryx2 failure: what was being done, and iceoryx2's own error as the source.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what}: {source:?}")]
pub struct IpcError {
    /// What was being done, in words.
    pub what: String,
    /// iceoryx2's error.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl IpcError {
    /// The failure of `what` with iceoryx2's error `source`.
    pub fn new(
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        IpcError {
            what: what.into(),
            source: Box::new(source),
        }
    }
}

pub(super) fn ipc_err<E: std::error::Error + Send + Sync + 'static>(
    what: &str,
) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::new(what, e)
}

/// The iceoryx2 configuration of a test: `prefix` keeps two tests on one host apart, and
/// the root path (iceoryx2's nodes, services and sockets) is this user's own directory
/// ([`root_dir`]), so that another user can neither block nor read it.
pub fn ipc_config(prefix: &str) -> Result<Config, IpcError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(ipc_err("invalid ipc prefix"))?;
    let root = root_dir();
    // Made 0700 if missing; one that is not this user's alone is refused by `check_shm_files`.
    for dir in [crate::prefix_lock::lock_dir(), root.clone()] {
        if !dir.exists() {
            let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        }
    }
    let bytes = format!("{}/", root.display());
    let path = Path::new(bytes.as_bytes()).map_err(ipc_err("invalid iceoryx2 root path"))?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// iceoryx2's root path for this user's tests: `iceoryx2/` in the lock directory
/// (`$XDG_RUNTIME_DIR/rths/`, else `/tmp/rths-<uid>/`).
pub fn root_dir() -> std::path::PathBuf {
    crate::prefix_lock::lock_dir().join("iceoryx2")
}
