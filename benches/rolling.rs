//! Rolling-window monitors (W2, W3): one sample pushed per environment per call.

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use video2stl::batch::{rolling, Dims};
use video2stl::{RollingMonitor, Semantics};

fn stream(c: &mut Criterion, group_name: &str, texts: &[&str], envs_list: &[usize], window: usize) {
    let prog = common::compile(texts);
    let np = prog.columns().len();
    let mut group = c.benchmark_group(group_name);
    for &envs in envs_list {
        let steps = 256;
        let x = common::random_walk(steps * envs, np, 3);
        group.throughput(Throughput::Elements(envs as u64));
        for (name, sem) in [
            ("hard", Semantics::Hard),
            ("smooth_b10", Semantics::smooth(10.0, 10.0).unwrap()),
        ] {
            let mut mon = RollingMonitor::new(prog.clone(), envs, window, sem).unwrap();
            for s in 0..window + 1 {
                mon.push(&x[s * envs * np..(s + 1) * envs * np]).unwrap();
            }
            let mut s = 0;
            group.bench_function(BenchmarkId::new(name, envs), |b| {
                b.iter(|| {
                    s = (s + 1) % steps;
                    black_box(mon.push(&x[s * envs * np..(s + 1) * envs * np]).unwrap())
                });
            });
        }
    }
    group.finish();
}

fn w2(c: &mut Criterion) {
    stream(c, "w2_single_env_push", &[common::W2], &[1], 50);
}

fn w3(c: &mut Criterion) {
    stream(c, "w3_push_two_stage", &[common::W3], &[256, 2048], 50);
    stream(c, "w3_push_pushcube_bank", &common::PUSHCUBE, &[1024, 4096], 50);
}

fn locomotion(c: &mut Criterion) {
    stream(c, "push_locomotion_gpt_bank", &common::LOCOMOTION_GPT, &[8192], 30);
}

fn offline(c: &mut Criterion) {
    let prog = common::compile(&common::PUSHCUBE);
    let np = prog.columns().len();
    let mut group = c.benchmark_group("rolling_offline_pushcube_bank");
    let t = 10_000;
    let x = common::random_walk(t, np, 4);
    group.throughput(Throughput::Elements(t as u64));
    group.bench_function(BenchmarkId::new("hard", t), |b| {
        b.iter(|| {
            rolling(
                &prog,
                black_box(&x),
                Dims {
                    envs: 1,
                    time: t,
                    preds: np,
                },
                50,
                Semantics::Hard,
            )
            .unwrap()
        });
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = w2, w3, locomotion, offline
}
criterion_main!(benches);
