//! Opening an input file (a record, a matrix) so that no path can hang or exhaust the process: a
//! regular file only (a FIFO blocks its reader, a device such as `/dev/zero` never ends), of at most
//! a size the caller bounds, read no further than that bound even if it grows meanwhile.

use std::fs::File;
use std::io::Read;
use std::path::Path;

/// Why an input file was not opened or read.
#[derive(Debug)]
pub enum Refused {
    /// The OS's error (missing, unreadable, not text).
    Io(String),
    /// A FIFO, device, socket or directory.
    NotRegular,
    /// Larger than the bound: its size in bytes (at least the bound plus one).
    TooLarge(u64),
}

/// Opens `path` for reading after checking that it is a regular file of at most `max_bytes`.
pub fn open(path: &Path, max_bytes: u64) -> Result<File, Refused> {
    use std::os::unix::fs::OpenOptionsExt;
    let io = |e: std::io::Error| Refused::Io(e.to_string());
    // Checked before opening, so that a FIFO is never opened at all.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(Refused::NotRegular);
    }
    if meta.len() > max_bytes {
        return Err(Refused::TooLarge(meta.len()));
    }
    // Non-blocking, and checked again as opened: a FIFO put in its place since cannot hang the open.
    let file = File::options()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(Refused::NotRegular);
    }
    if meta.len() > max_bytes {
        return Err(Refused::TooLarge(meta.len()));
    }
    Ok(file)
}

/// Reads `path` whole as text, refused as [`open`] refuses it or when it grew past `max_bytes`.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String, Refused> {
    let file = open(path, max_bytes)?;
    let mut bytes = Vec::new();
    // The file may grow between the check and the read: read at most one byte past the bound.
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Refused::Io(e.to_string()))?;
    if bytes.len() as u64 > max_bytes {
        return Err(Refused::TooLarge(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| Refused::Io(format!("is not text: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_and_fifos_are_refused_and_sizes_bounded() {
        assert!(matches!(
            open(Path::new("/dev/zero"), 1 << 20),
            Err(Refused::NotRegular)
        ));
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo touches no memory of ours.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert!(matches!(open(&fifo, 1 << 20), Err(Refused::NotRegular)));
        let f = dir.path().join("f.txt");
        std::fs::write(&f, "12345").unwrap();
        assert!(matches!(read_text(&f, 4), Err(Refused::TooLarge(5))));
        assert_eq!(read_text(&f, 5).unwrap(), "12345");
        assert!(matches!(
            read_text(&dir.path().join("none"), 5),
            Err(Refused::Io(_))
        ));
    }
}
