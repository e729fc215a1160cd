//! `[rig]`: which rig the plant host drives, its envelope and the UDP bridge.

use super::checks::{positive, positive_at_most};
use super::realtime::MAX_WAIT_S;
use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The kinds of rig behind the plant host.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum RigKind {
    /// The simulated servo-hydraulic rig with spring, specimen and sensors.
    #[default]
    Virtual,
    /// The target force applied exactly to the specimen (isolates the coupling error).
    Ideal,
    /// An external real-time target over UDP.
    Udp,
}

impl RigKind {
    /// The name used in configs and summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// The rig the plant host drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RigSection {
    /// Which rig.
    pub kind: RigKind,
    /// Settings of the UDP bridge.
    pub udp: UdpSection,
    /// The limits the host checks on every measurement and command, for every rig.
    pub envelope: EnvelopeSection,
}

/// The rig's envelope: leaving it is a latched fault (ramp to a safe hold, stop, exit code 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopeSection {
    /// Whether the limits are checked (the studies switch them off to score every run).
    pub enabled: bool,
    /// Piston stroke, |x_p| at most this, mm.
    pub stroke_mm: f64,
    /// Piston velocity from two measurements, |v_p| at most this, mm/s.
    pub velocity_mm_per_s: f64,
    /// Actuator force capacity on the load cell, |f_m| at most this, kN (8.9 kN: the benchmark's).
    pub force_kn: f64,
    /// Command range, |x_c| at most this, mm.
    pub command_mm: f64,
    /// Specimen displacement, |x_e| at most this, mm.
    pub specimen_mm: f64,
    /// Time of the ramp from the last command to the safe hold, s.
    pub ramp_s: f64,
}

impl Default for EnvelopeSection {
    fn default() -> Self {
        // The paper's El Centro case peaks at |x_p| 3.4 mm, |v_p| 160 mm/s, |f_m| 1.75 kN,
        // |x_e| 0.16 mm; IFF and AMBC commands spike to about 90 mm for single ticks at the record's
        // kinks (their third-derivative term), which the rig filters out.
        EnvelopeSection {
            enabled: true,
            stroke_mm: 10.0,
            velocity_mm_per_s: 500.0,
            force_kn: 8.9,
            command_mm: 200.0,
            specimen_mm: 1.0,
            ramp_s: 0.25,
        }
    }
}

impl EnvelopeSection {
    /// Checks every limit and the ramp time.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("rig.envelope.stroke_mm", self.stroke_mm)?;
        positive("rig.envelope.velocity_mm_per_s", self.velocity_mm_per_s)?;
        positive("rig.envelope.force_kn", self.force_kn)?;
        positive("rig.envelope.command_mm", self.command_mm)?;
        positive("rig.envelope.specimen_mm", self.specimen_mm)?;
        // The ramp is what a stop waits for: seconds, not hours.
        positive_at_most("rig.envelope.ramp_s", self.ramp_s, 60.0)
    }
}

/// Where the UDP target is and how long to wait for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpSection {
    /// The target's address, host:port.
    pub target: String,
    /// The local address to bind, host:port (port 0: any).
    pub bind: String,
    /// Longest wait for a tick's reading before it counts as lost, ms.
    pub timeout_ms: f64,
    /// Most consecutive ticks whose reading may be lost (each replaced by the last reading, held)
    /// before the test stops; 0: the first lost reading stops it. A server given a step after
    /// lost ones holds its last command over their ticks.
    pub max_lost_ticks: u32,
    /// Longest wait for the target to answer the arming, ms.
    pub arm_timeout_ms: f64,
    /// The link's shared key (the file's bytes, at least 16), relative to the config; without it
    /// datagrams carry the session id but no keyed MAC. The file must be a regular file of at most
    /// 4 KiB, owned by the user running the process and readable by that user only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key_file: Option<PathBuf>,
}

impl Default for UdpSection {
    fn default() -> Self {
        UdpSection {
            target: "127.0.0.1:47100".into(),
            bind: "0.0.0.0:0".into(),
            timeout_ms: 100.0,
            max_lost_ticks: 3,
            arm_timeout_ms: 5000.0,
            key_file: None,
        }
    }
}

impl UdpSection {
    /// Checks both addresses and the reading timeout.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        for (key, addr) in [
            ("rig.udp.target", &self.target),
            ("rig.udp.bind", &self.bind),
        ] {
            if addr.parse::<std::net::SocketAddr>().is_err() {
                return Err(InputError::invalid(
                    key,
                    format!("{addr:?}"),
                    "must be an IP address with a port, like 127.0.0.1:47100",
                ));
            }
        }
        if self.max_lost_ticks > MAX_LOST_TICKS {
            return Err(InputError::invalid(
                "rig.udp.max_lost_ticks",
                self.max_lost_ticks,
                format!(
                    "must be at most {MAX_LOST_TICKS} (a rig without readings that long has failed)"
                ),
            ));
        }
        positive_at_most("rig.udp.timeout_ms", self.timeout_ms, 60_000.0)
    }

    /// The longest wait for one tick's reading.
    pub fn timeout(&self) -> Duration {
        Duration::from_secs_f64((self.timeout_ms / 1e3).clamp(0.0, MAX_WAIT_S))
    }

    /// The longest wait for the target to answer the arming.
    pub fn arm_timeout(&self) -> Duration {
        Duration::from_secs_f64((self.arm_timeout_ms / 1e3).clamp(0.0, MAX_WAIT_S))
    }

    /// Checks the arming timeout (apart from the rest: `Config` checks it after the health section).
    pub(super) fn validate_arm_timeout(&self) -> Result<(), InputError> {
        positive_at_most(
            "rig.udp.arm_timeout_ms",
            self.arm_timeout_ms,
            1e3 * MAX_WAIT_S,
        )
    }
}

/// Most consecutive lost readings `rig.udp.max_lost_ticks` may tolerate.
pub const MAX_LOST_TICKS: u32 = 64;

/// Shortest shared key accepted, bytes.
pub const MIN_KEY_LEN: usize = 16;

/// Longest key file accepted, bytes: a key is tens of bytes, and nothing bigger is read.
pub const MAX_KEY_FILE_BYTES: u64 = 4096;

impl UdpSection {
    /// The shared key of the link, read from `key_file`: refused unless it is a regular file of at
    /// most [`MAX_KEY_FILE_BYTES`] owned by the user running the process and readable or writable
    /// by nobody else (a key others can read authenticates nobody), and at least [`MIN_KEY_LEN`]
    /// bytes long. `None` without a key file.
    pub fn read_key(&self) -> Result<Option<Vec<u8>>, InputError> {
        let Some(path) = &self.key_file else {
            return Ok(None);
        };
        read_key_file(path).map(Some)
    }
}

/// The effective user id of this process: who the key file must belong to.
fn effective_uid() -> u32 {
    // SAFETY: geteuid takes nothing, cannot fail and touches no memory of ours.
    unsafe { libc::geteuid() }
}

/// The bytes of a key file, refused unless it is a small regular file of this process's user that
/// only that user can read.
pub fn read_key_file(path: &Path) -> Result<Vec<u8>, InputError> {
    read_key_file_as(path, effective_uid())
}

/// [`read_key_file`] for a process whose effective user id is `euid`.
fn read_key_file_as(path: &Path, euid: u32) -> Result<Vec<u8>, InputError> {
    use std::io::Read;
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    let io = |e: std::io::Error| InputError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let refuse = |what: String, why: &str| {
        InputError::invalid(
            "rig.udp.key_file",
            format!("{} ({what})", path.display()),
            why,
        )
    };
    // Non-blocking, so that a FIFO (or a device) named as the key cannot hang the open; a symlink is
    // followed, and what is checked below is the file it leads to, as opened.
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(refuse(
            "not a regular file".into(),
            "must be a regular file (a FIFO, device or directory is no key)",
        ));
    }
    if meta.uid() != euid {
        // Another user's key is that user's to use: whoever owns it can arm and drive the rig.
        return Err(refuse(
            format!(
                "owned by uid {}, this process runs as uid {euid}",
                meta.uid()
            ),
            "must belong to the user running the daemon (chown it, or make a key of your own)",
        ));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(refuse(
            format!("mode {mode:o}"),
            "must be readable by its owner only (chmod 600)",
        ));
    }
    if meta.len() > MAX_KEY_FILE_BYTES {
        return Err(refuse(
            format!("{} bytes", meta.len()),
            &format!("must hold at most {MAX_KEY_FILE_BYTES} bytes (a key is 32)"),
        ));
    }
    // Bounded whatever the file does after the check (it may grow).
    let mut key = Vec::new();
    file.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_end(&mut key)
        .map_err(io)?;
    if key.len() as u64 > MAX_KEY_FILE_BYTES {
        return Err(refuse(
            format!("more than {MAX_KEY_FILE_BYTES} bytes"),
            &format!("must hold at most {MAX_KEY_FILE_BYTES} bytes (a key is 32)"),
        ));
    }
    if key.len() < MIN_KEY_LEN {
        return Err(refuse(
            format!("{} bytes", key.len()),
            &format!("must hold at least {MIN_KEY_LEN} bytes (head -c 32 /dev/urandom > FILE)"),
        ));
    }
    Ok(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_key_file_is_refused_unless_its_owner_alone_can_read_it_and_it_is_long_enough() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.key");
        std::fs::write(&path, [7u8; 32]).unwrap();
        let mode = |m| std::fs::set_permissions(&path, std::fs::Permissions::from_mode(m)).unwrap();
        mode(0o600);
        assert_eq!(read_key_file(&path).unwrap(), vec![7u8; 32]);
        for (m, shown) in [
            (0o640, "mode 640"),
            (0o604, "mode 604"),
            (0o620, "mode 620"),
        ] {
            mode(m);
            let e = read_key_file(&path).unwrap_err().to_string();
            assert!(e.contains(shown) && e.contains("rig.key"), "{e}");
        }
        mode(0o600);
        std::fs::write(&path, [7u8; 15]).unwrap();
        let e = read_key_file(&path).unwrap_err().to_string();
        assert!(e.contains("15 bytes"), "{e}");
        let e = read_key_file(&dir.path().join("absent.key"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("absent.key"), "{e}");
    }

    #[test]
    fn a_key_file_must_be_a_small_regular_file_of_the_user_running_the_process() {
        use std::os::unix::fs::MetadataExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.key");
        std::fs::write(&path, [7u8; 32]).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let owner = std::fs::metadata(&path).unwrap().uid();
        // Through a symlink: the target is what counts, and here it is the owner's own.
        let link = dir.path().join("link.key");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        assert_eq!(read_key_file_as(&link, owner).unwrap(), vec![7u8; 32]);
        // Seen by a process of another user, the same file (direct or through the link) is refused.
        for p in [&path, &link] {
            let e = read_key_file_as(p, owner + 1).unwrap_err().to_string();
            assert!(
                e.contains(&format!("owned by uid {owner}")) && e.contains("rig.udp.key_file"),
                "{e}"
            );
        }
        // Larger than a key file can be: refused before it is read.
        std::fs::write(&path, vec![7u8; MAX_KEY_FILE_BYTES as usize + 1]).unwrap();
        let e = read_key_file_as(&path, owner).unwrap_err().to_string();
        assert!(
            e.contains("4097 bytes") && e.contains("at most 4096"),
            "{e}"
        );
        // A directory is no key.
        let e = read_key_file_as(dir.path(), owner).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}
