//! Step throughput of the original scheme, measured side by side with the array-of-structs
//! baseline, and the plugin's cost with many small and many sleeping surfaces.
//!
//! `cargo bench --no-default-features --bench step`; the README's performance table comes from
//! `examples/perf_table.rs`, which runs the same cases and prints the ratios.

// Shared with tests/baseline.rs and examples/perf_table.rs, which use other parts of it.
#[allow(dead_code)]
mod aos_baseline;

use aos_baseline::AosSurface;
use bevy::tasks::TaskPoolBuilder;
use bevy_mudcrack::Surface;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};

use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::model::fast::BandPool;
use bevy_mudcrack::plugin::TaskPoolExecutor;
use bevy_mudcrack::prelude::*;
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
    let dedicated = BandPool::new(2).unwrap();
    for n in [64usize, 256, 1000] {
        let mut plain = surface(n, Kernel::Plain);
        let mut fast = surface(n, Kernel::Fast);
        let mut fast2 = surface(n, Kernel::Fast);
        let mut fast_dedicated = surface(n, Kernel::Fast);
        group.throughput(Throughput::Elements(plain.springs().len() as u64));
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
        group.bench_function(BenchmarkId::new("fast_2_dedicated_threads", n), |b| {
            b.iter(|| fast_dedicated.step_with_bands(&dedicated, 2))
        });
    }
    group.finish();
}

/// One fixed step of a whole app: 100 surfaces of 32×32 against one of 320×320 (the same
/// number of points), and one active 200×200 surface alone against the same beside 1000
/// sleeping 32×32 surfaces.
fn plugin(c: &mut Criterion) {
    let mut group = c.benchmark_group("plugin");
    group.sample_size(20);
    let app = |surfaces: &[(usize, SimParams)]| {
        let mut app = headless_app(MudPlugin::default());
        for (n, p) in surfaces {
            app.world_mut()
                .spawn(MudSurface::new(Lattice::grid(*n, *n).build().unwrap(), p.clone()).unwrap());
        }
        run_fixed_steps(&mut app, 64);
        app
    };
    let small: Vec<_> = (0..100)
        .map(|seed| {
            (
                32,
                SimParams {
                    seed,
                    ..params(Kernel::Fast)
                },
            )
        })
        .collect();
    let mut many = app(&small);
    let mut one = app(&[(320, params(Kernel::Fast))]);
    group.bench_function("many_small_100x32", |b| {
        b.iter(|| run_fixed_steps(&mut many, 1))
    });
    group.bench_function("one_large_320", |b| b.iter(|| run_fixed_steps(&mut one, 1)));

    let active = SimParams {
        shrink_rate: 1e-4,
        ..SimParams::default()
    };
    let settled = SimParams {
        alpha: 1.0,
        ..SimParams::default()
    };
    let mut crowd: Vec<_> = (0..1000)
        .map(|seed| {
            (
                32,
                SimParams {
                    seed,
                    ..settled.clone()
                },
            )
        })
        .collect();
    crowd.push((200, active.clone()));
    let mut alone = app(&[(200, active)]);
    let mut with_sleepers = app(&crowd);
    group.bench_function("active_200", |b| b.iter(|| run_fixed_steps(&mut alone, 1)));
    group.bench_function("active_200_plus_1000_sleeping", |b| {
        b.iter(|| run_fixed_steps(&mut with_sleepers, 1))
    });
    group.finish();
}

criterion_group!(benches, throughput, plugin);
criterion_main!(benches);
