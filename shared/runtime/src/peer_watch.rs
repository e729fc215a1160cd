//! A watch on the prefix's peers, off the loop's thread: iceoryx2's scan for dead nodes reads
//! directories and allocates (about 900 allocations a scan), so an ordinary thread scans every
//! [`SCAN_EVERY`] and the loop only reads an atomic.

use crate::ipc::{Role, dead_daemons};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the watch scans for dead peers.
pub const SCAN_EVERY: Duration = Duration::from_millis(10);

/// The dead peers of one daemon's prefix, as last seen by a scanning thread.
pub struct PeerWatch {
    /// One bit per [`Role`] that iceoryx2 sees dead.
    dead: Arc<AtomicU8>,
    done: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl PeerWatch {
    /// Starts watching the iceoryx2 prefix `prefix` for dead peers of `me`. Call before the loop's
    /// thread raises its priority or pins itself, so that the scans stay an ordinary thread's work.
    pub fn start(prefix: &str, me: Role) -> std::io::Result<PeerWatch> {
        let dead = Arc::new(AtomicU8::new(0));
        let done = Arc::new(AtomicBool::new(false));
        let (seen, stop, prefix) = (dead.clone(), done.clone(), prefix.to_string());
        let thread = std::thread::Builder::new()
            .name("peer-watch".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    // A scan that fails (a directory in flux) says nothing; the next one will.
                    if let Ok(roles) = dead_daemons(&prefix) {
                        let bits = roles
                            .iter()
                            .filter(|r| **r != me)
                            .fold(0u8, |b, r| b | 1 << *r as u8);
                        seen.store(bits, Ordering::Release);
                    }
                    std::thread::sleep(SCAN_EVERY);
                }
            })?;
        Ok(PeerWatch {
            dead,
            done,
            thread: Some(thread),
        })
    }

    /// A peer the last scan saw dead, if any (the first in ring order); never allocates.
    #[inline]
    pub fn dead_peer(&self) -> Option<Role> {
        let bits = self.dead.load(Ordering::Acquire);
        Role::ALL.into_iter().find(|r| bits & (1 << *r as u8) != 0)
    }
}

impl Drop for PeerWatch {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
