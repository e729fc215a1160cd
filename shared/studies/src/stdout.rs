//! The `rths` tool's standard output. A reader that has gone (`rths … | head`) is not an error: what
//! is left to print is dropped, and the tool finishes its work (files, exit code) as if nothing had
//! happened, as Unix filters do. Any other failure to write (a full disk) is reported once and makes
//! the tool fail at its end.

use std::io::Write;
use std::sync::atomic::{AtomicU8, Ordering};

const OPEN: u8 = 0;
const GONE: u8 = 1;
const FAILED: u8 = 2;

static STATE: AtomicU8 = AtomicU8::new(OPEN);

/// Writes `args` to stdout (nothing once the reader has gone or a write has failed).
pub fn write(args: std::fmt::Arguments) {
    if STATE.load(Ordering::Relaxed) != OPEN {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args) {
        note(&e);
    }
}

/// Flushes stdout, as `write` treats its errors.
pub fn flush() {
    if STATE.load(Ordering::Relaxed) == OPEN
        && let Err(e) = std::io::stdout().lock().flush()
    {
        note(&e);
    }
}

fn note(e: &std::io::Error) {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        STATE.store(GONE, Ordering::Relaxed);
    } else {
        STATE.store(FAILED, Ordering::Relaxed);
        eprintln!("error: writing to stdout: {e}");
    }
}

/// Whether nothing more can be shown: the reader has gone or a write failed.
pub fn closed() -> bool {
    STATE.load(Ordering::Relaxed) != OPEN
}

/// Whether a write failed other than by the reader going away.
pub fn failed() -> bool {
    STATE.load(Ordering::Relaxed) == FAILED
}
