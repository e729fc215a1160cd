//! What a real-time loop needs from the OS: a monotonic clock, absolute sleeps, SCHED_FIFO, CPU
//! affinity, locked memory, `/dev/cpu_dma_latency`, and a count of heap allocations.
//!
//! Every OS facility is best effort: when the OS refuses one, the daemon warns once and carries on.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fs::File;
use std::io::Write;

/// CLOCK_MONOTONIC now, ns.
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute, so errors do not accumulate).
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid timespec; the null remainder is allowed with TIMER_ABSTIME. EINTR just retries.
    while unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    } == libc::EINTR
    {}
}

/// Asks the kernel to send SIGTERM to this process when its parent ends, and says whether the parent
/// is still `supervisor` (false: it ended before the request took hold, and no signal will come).
pub fn stop_with_parent(supervisor: u32) -> bool {
    // SAFETY: PR_SET_PDEATHSIG takes a signal number and touches no memory of ours.
    unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) };
    parent_pid() == supervisor
}

/// The pid of this process's parent now (1 or a subreaper once the parent is gone).
pub fn parent_pid() -> u32 {
    // SAFETY: getppid has no preconditions and cannot fail.
    unsafe { libc::getppid() as u32 }
}

/// What a bare timer loop saw: the platform's own wake-up latency, without any of the stack.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TimerReport {
    /// Ticks run.
    pub ticks: u64,
    /// Wake-up lateness t_wake - t_slot, µs.
    pub wake_us: crate::timing::Percentiles,
    /// Wake-ups later than one period.
    pub late_ticks: u64,
    /// Slots skipped by re-anchoring after such wake-ups.
    pub skipped_ticks: u64,
    /// Real-time facilities the OS refused.
    pub refused: Vec<String>,
}

/// Sleeps to each slot of a `fs_hz` schedule for `seconds`, as plant-sim does, and records only
/// the wake-up lateness: what the platform itself allows.
pub fn timer_loop(seconds: f64, fs_hz: f64, cpu: Option<usize>, priority: i32) -> TimerReport {
    let setup = RealtimeSetup::apply(cpu, priority, true, true);
    let period = (1e9 / fs_hz).round() as u64;
    let total = (seconds * fs_hz) as u64;
    let mut wake = crate::timing::Latency::new();
    let (mut late, mut skipped, mut slot, mut ticks) = (0, 0, 1u64, 0u64);
    let t0 = now_ns();
    while slot < total {
        let t_slot = t0 + slot * period;
        sleep_until_ns(t_slot);
        let lateness = now_ns() - t_slot;
        wake.record_ns(lateness);
        ticks += 1;
        let behind = lateness / period;
        if behind > 0 {
            late += 1;
            skipped += behind;
        }
        slot += 1 + behind;
    }
    TimerReport {
        ticks,
        wake_us: wake.percentiles(),
        late_ticks: late,
        skipped_ticks: skipped,
        refused: setup.refused,
    }
}

/// The facilities a daemon obtained, and what the OS refused.
#[derive(Debug, Default)]
pub struct RealtimeSetup {
    /// What was refused, one line each (already warned about).
    pub refused: Vec<String>,
    /// What was obtained.
    pub obtained: Vec<String>,
    dma_latency: Option<File>,
}

impl RealtimeSetup {
    /// Applies to the calling thread: pin to `cpu`, SCHED_FIFO at `priority` (0: unchanged), lock
    /// memory, hold `/dev/cpu_dma_latency` at 0. Call after allocating and before the loop.
    pub fn apply(cpu: Option<usize>, priority: i32, lock_memory: bool, dma_latency: bool) -> Self {
        let mut s = RealtimeSetup::default();
        if let Some(cpu) = cpu {
            // SAFETY: cpu_set_t is plain data; CPU_SET stays in bounds for cpu < CPU_SETSIZE (checked).
            let ok = cpu < libc::CPU_SETSIZE as usize
                && unsafe {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(cpu, &mut set);
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
                };
            s.note(ok, format!("pinned to CPU {cpu}"));
        }
        if lock_memory {
            // SAFETY: mlockall takes flags only.
            let ok = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
            s.note(ok, "memory locked (mlockall)".into());
        }
        if dma_latency {
            let held = File::options()
                .write(true)
                .open("/dev/cpu_dma_latency")
                .and_then(|mut f| {
                    f.write_all(&0i32.to_ne_bytes())?;
                    Ok(f)
                });
            s.note(held.is_ok(), "/dev/cpu_dma_latency held at 0".into());
            s.dma_latency = held.ok();
        }
        if priority > 0 {
            let param = libc::sched_param {
                sched_priority: priority,
            };
            // SAFETY: a valid sched_param for the calling thread (pid 0).
            let ok = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
            s.note(ok, format!("SCHED_FIFO priority {priority}"));
        }
        s
    }

    fn note(&mut self, ok: bool, what: String) {
        if ok {
            self.obtained.push(what);
        } else {
            tracing::warn!(
                "not {what}: {}; carrying on",
                std::io::Error::last_os_error()
            );
            self.refused.push(what);
        }
    }
}

/// A global allocator that counts allocations, so a loop can prove it allocates nothing.
pub struct CountingAllocator;

thread_local! {
    // Const-initialised and without a destructor: reading it never allocates.
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

/// Heap allocations made by the calling thread (when the counting allocator is installed).
pub fn thread_allocations() -> u64 {
    THREAD_ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

#[inline]
fn count() {
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call to the system allocator unchanged; the counter has no effect on memory.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract for `alloc`, passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract for `alloc_zeroed`, passed on unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: the caller's contract for `realloc`, passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract for `dealloc`, passed on unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Waits until `fd` is readable or `timeout` passed (ppoll keeps µs deadlines, unlike SO_RCVTIMEO,
/// which the kernel rounds to its timer tick); true when readable. EINTR counts as a spurious wake-up.
#[inline]
pub fn wait_readable(fd: std::os::fd::RawFd, timeout: std::time::Duration) -> bool {
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd and a valid timespec; the caller keeps fd open for the call.
    unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) > 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_sleep_does_not_return_early() {
        let start = now_ns();
        sleep_until_ns(start + 2_000_000);
        assert!(now_ns() >= start + 2_000_000);
        sleep_until_ns(start); // a deadline in the past returns at once
    }
}
