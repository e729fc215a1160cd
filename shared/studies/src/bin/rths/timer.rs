//! `rths timer`: the platform's own wake-up latency, without any of the stack.

use crate::error::ToolError;

/// The options of `rths timer`.
#[derive(clap::Args)]
pub struct Args {
    /// How long to run, s.
    #[arg(long, default_value_t = 41.18)]
    seconds: f64,
    /// Tick rate, Hz.
    #[arg(long, default_value_t = 4096.0)]
    fs_hz: f64,
    /// SCHED_FIFO priority (0: none).
    #[arg(long, default_value_t = 80)]
    priority: i32,
    /// CPU to pin to (negative: none).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    cpu: i64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs a bare timer loop set up like plant-sim and prints its latency report.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let cpu = usize::try_from(a.cpu).ok();
    let report = rths_runtime::realtime::timer_loop(a.seconds, a.fs_hz, cpu, a.priority);
    if a.json {
        outln!(
            "{}",
            serde_json::to_string(&report).expect("report serialises")
        );
    } else {
        let w = report.wake_us;
        outln!(
            "bare timer loop, {} ticks at {} Hz: wake-up p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; \
             late {} ({:.3} %), skipped slots {}",
            report.ticks,
            a.fs_hz,
            w.p50,
            w.p99,
            w.p999,
            w.max,
            report.late_ticks,
            100.0 * report.late_ticks as f64 / report.ticks.max(1) as f64,
            report.skipped_ticks
        );
    }
    Ok(())
}
