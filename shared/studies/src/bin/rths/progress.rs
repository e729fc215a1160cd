//! Progress of a long study: a bar on a terminal, a plain line every few seconds in a log.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How often a log gets a progress line.
const LINE_EVERY: Duration = Duration::from_secs(5);

/// The progress of `total` units of work, counted from any thread.
pub struct Progress {
    bar: ProgressBar,
    what: &'static str,
    total: u64,
    done: AtomicU64,
    started: Instant,
    /// When the last line was written (None on a terminal, where the bar draws itself).
    last_line: Option<Mutex<Instant>>,
}

impl Progress {
    /// Starts counting `total` units called `what` (e.g. "runs"), shown where `shown` (rank 0 of a
    /// job; the other ranks count and show nothing).
    pub fn shown(shown: bool, total: u64, what: &'static str) -> Progress {
        let tty = shown && std::io::stderr().is_terminal();
        let bar = if tty {
            ProgressBar::new(total).with_style(
                ProgressStyle::with_template(&format!(
                    "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what}, {{per_sec}}, eta {{eta}} {{msg}}"
                ))
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            )
        } else {
            ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden())
        };
        let p = Progress {
            bar,
            what,
            total,
            done: AtomicU64::new(0),
            started: Instant::now(),
            last_line: (shown && !tty).then(|| Mutex::new(Instant::now())),
        };
        p.line(0, "");
        p
    }

    /// One more unit done.
    pub fn inc(&self) {
        self.bar.inc(1);
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(last) = &self.last_line
            && let Ok(mut at) = last.try_lock()
            && at.elapsed() >= LINE_EVERY
        {
            *at = Instant::now();
            drop(at);
            self.line(done, "");
        }
    }

    /// A note beside the count (the bar's message; the next line's tail in a log).
    pub fn note(&self, msg: String) {
        if self.last_line.is_some() {
            self.line(self.done.load(Ordering::Relaxed), &msg);
        }
        self.bar.set_message(msg);
    }

    /// The work is done: the bar is cleared, a log gets its last line.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
        self.line(self.done.load(Ordering::Relaxed), "done");
    }

    fn line(&self, done: u64, msg: &str) {
        if self.last_line.is_none() {
            return;
        }
        let s = self.started.elapsed().as_secs_f64();
        let eta = if done > 0 && done < self.total {
            format!(
                ", about {:.0} s left",
                s * (self.total - done) as f64 / done as f64
            )
        } else {
            String::new()
        };
        let rate = match s > 0.0 && done > 0 {
            true => format!(" ({:.2}/s)", done as f64 / s),
            false => String::new(),
        };
        eprintln!(
            "progress: {done}/{} {} after {s:.0} s{rate}{eta}{}{msg}",
            self.total,
            self.what,
            if msg.is_empty() { "" } else { "; " }
        );
    }
}
