//! Cost of reading the record onto the tick grid, which the numerical substructure's loop does every
//! tick: linear against cubic-spline reading of El Centro, and the spline's worst tick (one interval
//! entered, its second derivative solved within the window).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rths_model::config::{AccelUnit, Interpolation, RecordReadingSection};
use rths_model::ground_motion::Record;
use rths_model::ground_motion::reading::{GroundMotion, spline_second_derivative};
use std::hint::black_box;
use std::path::Path;

fn el_centro() -> Record {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/elcentro_1940_ns.csv");
    Record::load(&path, AccelUnit::MPerS2).expect("El Centro")
}

fn reading(cr: &mut Criterion) {
    let record = el_centro();
    let mut g = cr.benchmark_group("record_reading");
    for interpolation in [Interpolation::Linear, Interpolation::CubicSpline] {
        let r = RecordReadingSection {
            interpolation,
            taper_in_s: 0.0,
        };
        let ground = GroundMotion::new(&record, 4096.0, 0.8, None, &r).expect("reading");
        g.throughput(Throughput::Elements(ground.ticks() as u64));
        g.bench_function(format!("every_tick/{}", interpolation.name()), |b| {
            b.iter(|| {
                let mut gm = ground.clone();
                let mut sum = 0.0;
                for k in 0..gm.ticks() as u64 {
                    sum += gm.at(k);
                }
                black_box(sum)
            })
        });
    }
    g.throughput(Throughput::Elements(1));
    let (t, y) = (&record.time_s, &record.accel_mm_s2);
    let mid = t.len() / 2;
    g.bench_function("one_interval_entered/cubic-spline", |b| {
        b.iter(|| black_box(spline_second_derivative(t, y, black_box(mid))))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = reading
}
criterion_main!(benches);
