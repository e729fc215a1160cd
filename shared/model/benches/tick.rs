//! Speed of the virtual test: nanoseconds per simulated tick for each compensator, and the wall time
//! of one whole El Centro run (41.18 s of record, 168 674 ticks) including its metrics.

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use rths_model::config::{CompensatorKind, Config};
use rths_model::tick::virtual_test::{VirtualTest, ground_motion, run};
use std::hint::black_box;
use std::path::Path;

fn paper(kind: CompensatorKind) -> (Config, Vec<f64>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
    let mut c = Config::load(&path).expect("paper config");
    c.compensator.kind = kind;
    let ag = ground_motion(&c).expect("El Centro");
    (c, ag)
}

const KINDS: [CompensatorKind; 3] = [
    CompensatorKind::None,
    CompensatorKind::Iff,
    CompensatorKind::Ambc,
];

fn per_tick(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("tick");
    const TICKS: usize = 4096;
    g.throughput(Throughput::Elements(TICKS as u64));
    for kind in KINDS {
        let (c, ag) = paper(kind);
        // Ticks of the strong motion (from 5 s), so the numbers include real signal levels.
        let window = &ag[5 * 4096..5 * 4096 + TICKS];
        g.bench_function(kind.name(), |b| {
            b.iter_batched_ref(
                || VirtualTest::new(&c),
                |t| {
                    for (k, &a) in window.iter().enumerate() {
                        let _ = black_box(t.tick(k as u64, black_box(a)));
                    }
                },
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn whole_run(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("el_centro_run");
    g.sample_size(20);
    for kind in KINDS {
        let (c, ag) = paper(kind);
        g.bench_function(kind.name(), |b| b.iter(|| black_box(run(&c, &ag).metrics)));
    }
    g.finish();
}

criterion_group! {
    name = benches;
    // Numbers on the terminal; criterion's HTML plots fail on machines without its fonts.
    config = Criterion::default().without_plots();
    targets = per_tick, whole_run
}
criterion_main!(benches);
