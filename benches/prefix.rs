//! Causal prefix monitor: one step for every environment per call.

mod common;

use std::collections::BTreeMap;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use video2stl::{Backbone, Formula, PrefixMonitor};

fn step(c: &mut Criterion) {
    let f = Formula::parse(common::BACKBONE, &BTreeMap::new()).unwrap();
    let cols: Vec<String> = f.predicates();
    let mut group = c.benchmark_group("prefix_step_k3");
    for envs in [1024usize, 4096] {
        let steps = 256;
        let x = common::random_walk(steps * envs, cols.len(), 5);
        let mut pm = PrefixMonitor::new(Backbone::from_formula(&f, &cols).unwrap(), envs).unwrap();
        let np = cols.len();
        let mut s = 0;
        group.throughput(Throughput::Elements(envs as u64));
        group.bench_function(BenchmarkId::from_parameter(envs), |b| {
            b.iter(|| {
                s = (s + 1) % steps;
                if s == 0 {
                    pm.reset(None).unwrap();
                }
                black_box(pm.step(&x[s * envs * np..(s + 1) * envs * np]).unwrap())
            });
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = step
}
criterion_main!(benches);
