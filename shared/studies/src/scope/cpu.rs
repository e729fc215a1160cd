//! Keeping the scope off the real-time loop's CPU: the daemons pin themselves to the CPU their
//! config names (`[realtime] cpu`), and the scope, which starts unpinned, takes that CPU out of
//! the set its threads may run on, and runs at a lower priority (nice) than anything else.

use std::collections::BTreeSet;

/// How much lower than normal the scope's threads run (nice).
pub const NICE: i32 = 10;

/// Lowers the calling thread's priority by [`NICE`]; threads it starts afterwards inherit it.
/// Best effort: returns whether the system agreed.
pub fn lower_priority() -> bool {
    // SAFETY: setpriority takes plain integers; PRIO_PROCESS with 0 is the calling thread on Linux.
    unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, NICE) == 0 }
}

/// The CPUs the calling thread may run on.
pub fn allowed() -> BTreeSet<usize> {
    // SAFETY: cpu_set_t is plain data, sized for sched_getaffinity; CPU_ISSET stays in bounds.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return BTreeSet::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Restricts every thread of this process to `cpus` (threads started later inherit it from the
/// thread that starts them). Returns whether each thread took it.
pub fn restrict(cpus: &BTreeSet<usize>) -> bool {
    if cpus.is_empty() {
        return false;
    }
    // SAFETY: a zeroed cpu_set_t is empty; CPU_SET stays in bounds (checked).
    let set = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        set
    };
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return false;
    };
    let mut ok = true;
    for tid in tasks
        .flatten()
        .filter_map(|t| t.file_name().to_str()?.parse().ok())
    {
        // SAFETY: a valid cpu_set_t of the size given; a thread that ended is an error, no harm.
        ok &= unsafe {
            libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
    }
    ok
}

/// What the scope's affinity is after avoiding `daemons_cpu`, from the CPUs it started with.
#[derive(Debug, Clone, PartialEq)]
pub enum Avoid {
    /// Nothing to avoid (the daemons are not pinned).
    Nothing,
    /// The scope now runs on these CPUs, not the daemons'.
    Done(BTreeSet<usize>),
    /// The daemons' CPU is the only one the scope may use, or the system refused: it shares it.
    Cannot(String),
}

/// Takes `daemons_cpu` out of `start` (the scope's CPUs at its start) for every thread.
pub fn avoid(start: &BTreeSet<usize>, daemons_cpu: Option<usize>) -> Avoid {
    let Some(cpu) = daemons_cpu else {
        return Avoid::Nothing;
    };
    let rest: BTreeSet<usize> = start.iter().copied().filter(|&c| c != cpu).collect();
    if rest.is_empty() {
        return Avoid::Cannot(format!(
            "the daemons are pinned to CPU {cpu}, the only CPU the scope may use: it shares it \
             (at nice {NICE}); start it with taskset -c on another CPU"
        ));
    }
    if restrict(&rest) {
        Avoid::Done(rest)
    } else {
        Avoid::Cannot(format!(
            "the system refused to keep the scope off CPU {cpu} (the daemons'): {}",
            std::io::Error::last_os_error()
        ))
    }
}
