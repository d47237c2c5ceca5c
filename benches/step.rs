//! Step throughput of the seed scheme, measured side by side with the array-of-structs
//! baseline. Run with `cargo bench --no-default-features --bench step`.

mod aos_baseline;

use aos_baseline::AosSurface;
use bevy_mudcrack::{Lattice, SimParams, Surface};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

/// The foundation issue's flags: fast drying that cracks within the measured steps.
fn params() -> SimParams {
    SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        ..SimParams::default()
    }
}

fn surface(n: usize) -> Surface {
    Surface::new(Lattice::grid(n, n).build().unwrap(), params()).unwrap()
}

fn throughput(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(10);
    for n in [64usize, 256, 1000] {
        let mut s = surface(n);
        group.throughput(Throughput::Elements(s.springs.len() as u64));
        let mut aos = AosSurface::from_surface(&s);
        group.bench_function(BenchmarkId::new("aos_baseline", n), |b| {
            b.iter(|| aos.step())
        });
        group.bench_function(BenchmarkId::new("plain", n), |b| b.iter(|| s.step()));
    }
    group.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
