//! Step throughput of the seed scheme, measured side by side with the array-of-structs
//! baseline, and the plugin's cost with many small and many sleeping surfaces.
//!
//! `cargo bench --no-default-features --bench step`; the README's performance table comes from
//! `examples/perf_table.rs`, which runs the same cases and prints the ratios.

mod aos_baseline;

use aos_baseline::AosSurface;
use bevy::tasks::TaskPoolBuilder;
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::plugin::TaskPoolExecutor;
use bevy_mudcrack::{Lattice, SimParams, Surface};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

/// The foundation issue's flags: fast drying that cracks within the measured steps.
fn params(kernel: Kernel) -> SimParams {
    SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        kernel,
        ..SimParams::default()
    }
}

fn surface(n: usize, kernel: Kernel) -> Surface {
    Surface::new(Lattice::grid(n, n).build().unwrap(), params(kernel)).unwrap()
}

fn throughput(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(10);
    let two = TaskPoolBuilder::new().num_threads(2).build();
    for n in [64usize, 256, 1000] {
        let mut plain = surface(n, Kernel::Plain);
        let mut fast = surface(n, Kernel::Fast);
        let mut fast2 = surface(n, Kernel::Fast);
        group.throughput(Throughput::Elements(plain.springs.len() as u64));
        let mut aos = AosSurface::from_surface(&plain);
        group.bench_function(BenchmarkId::new("aos_baseline", n), |b| {
            b.iter(|| aos.step())
        });
        group.bench_function(BenchmarkId::new("plain", n), |b| b.iter(|| plain.step()));
        group.bench_function(BenchmarkId::new("fast_1_thread", n), |b| {
            b.iter(|| fast.step())
        });
        group.bench_function(BenchmarkId::new("fast_2_threads", n), |b| {
            b.iter(|| fast2.step_with_bands(&TaskPoolExecutor(&two), 2))
        });
    }
    group.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
