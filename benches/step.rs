//! One CPU step of the lid-driven cavity (Re = 100) at N = 4096 and 65536 particles, fixed
//! dt = 1e-4 s. Throughput is reported in particle-steps per second (`Elements(N)`).
//!
//! `cargo bench --bench step`; the full sweep over sizes and backends is `sphgpu bench`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode, Throughput};
use sphgpu::backend::{BackendChoice, BackendOptions};
use sphgpu::{solver, Scene};
use std::time::Duration;

fn cpu_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("cpu_step_cavity_re100");
    g.sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    let opts = BackendOptions { choice: BackendChoice::Cpu, ..Default::default() };
    for res in [64u32, 256] {
        let scene = Scene::default_cavity()
            .with_overrides(&[format!("particles.resolution={res}"), "time.dt=1e-4".into(), "output.vtk=false".into()])
            .expect("cavity overrides");
        let mut be = solver::build(&scene, &opts).expect("building the CPU backend");
        let n = u64::from(res) * u64::from(res);
        g.throughput(Throughput::Elements(n));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| be.advance(f64::INFINITY, 1).expect("step"));
        });
    }
    g.finish();
}

criterion_group!(benches, cpu_step);
criterion_main!(benches);
