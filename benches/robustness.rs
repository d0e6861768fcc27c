//! Full robustness signals (W1): `ρ(φ, x, t)` for every `t` of one long trace.

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use video2stl::batch::{robustness, Dims};
use video2stl::Semantics;

fn w1(c: &mut Criterion) {
    let prog = common::compile(&[common::W1]);
    let mut group = c.benchmark_group("w1_full_signal");
    for t in [1_000usize, 10_000, 100_000] {
        let x = common::random_walk(t, 3, 1);
        let d = Dims {
            envs: 1,
            time: t,
            preds: 3,
        };
        group.throughput(Throughput::Elements(t as u64));
        for (name, sem) in [
            ("hard", Semantics::Hard),
            ("smooth_b10", Semantics::smooth(10.0, 10.0).unwrap()),
        ] {
            group.bench_with_input(BenchmarkId::new(name, t), &x, |b, x| {
                b.iter(|| robustness(&prog, black_box(x), d, sem).unwrap());
            });
        }
    }
    group.finish();
}

fn batched(c: &mut Criterion) {
    let prog = common::compile(&common::PUSHCUBE);
    let np = prog.columns().len();
    let mut group = c.benchmark_group("pushcube_bank_batched");
    for envs in [64usize, 512] {
        let t = 200;
        let x = common::random_walk(envs * t, np, 2);
        let d = Dims {
            envs,
            time: t,
            preds: np,
        };
        group.throughput(Throughput::Elements((envs * t) as u64));
        for (name, sem) in [
            ("hard", Semantics::Hard),
            ("smooth_b10", Semantics::smooth(10.0, 10.0).unwrap()),
        ] {
            group.bench_with_input(BenchmarkId::new(name, envs), &x, |b, x| {
                b.iter(|| robustness(&prog, black_box(x), d, sem).unwrap());
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = w1, batched
}
criterion_main!(benches);
