//! Pushes one of the bench workloads through a monitor a given number of times, for counting
//! instructions per env-step with callgrind (docs/RESULTS.md, "Kernel round 2"):
//!
//! `cargo run --release --example monitor_loop -- pushcube 4096 30`
//! (workloads: `w3`, `pushcube`, `locomotion`, `prefix`; a fourth argument `smooth` selects the
//! smooth semantics). Run it at two lengths and divide the difference by the extra pushes.

#[path = "../benches/common/mod.rs"]
mod common;

use std::collections::BTreeMap;

use video2stl::{Backbone, Formula, PrefixMonitor, RollingMonitor, Semantics};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, which, envs, pushes, rest @ ..] = args.as_slice() else {
        return Err("usage: monitor_loop WORKLOAD ENVS PUSHES [smooth]".into());
    };
    let (envs, pushes): (usize, usize) = (envs.parse()?, pushes.parse()?);
    let mut total = 0.0;
    if which == "prefix" {
        let f = Formula::parse(common::BACKBONE, &BTreeMap::new())?;
        let cols = f.predicates();
        let x = common::random_walk(256 * envs, cols.len(), 5);
        let mut pm = PrefixMonitor::new(Backbone::from_formula(&f, &cols)?, envs)?;
        let row = envs * cols.len();
        for s in 0..pushes {
            if s % 256 == 0 {
                pm.reset(None)?;
            }
            total += pm.step(&x[(s % 256) * row..(s % 256 + 1) * row])?[0];
        }
    } else {
        let (texts, window): (&[&str], usize) = match which.as_str() {
            "pushcube" => (&common::PUSHCUBE, 50),
            "locomotion" => (&common::LOCOMOTION_GPT, 30),
            _ => (&[common::W3], 50),
        };
        let prog = common::compile(texts);
        let row = envs * prog.columns().len();
        let x = common::random_walk(64 * envs, prog.columns().len(), 3);
        let sem = if rest.first().is_some_and(|s| s == "smooth") {
            Semantics::smooth(10.0, 10.0)?
        } else {
            Semantics::Hard
        };
        let mut mon = RollingMonitor::new(prog, envs, window, sem)?;
        for s in 0..pushes {
            total += mon.push(&x[(s % 64) * row..(s % 64 + 1) * row])?[0];
        }
    }
    println!("{which}: {pushes} pushes of {envs} envs, checksum {total}");
    Ok(())
}
