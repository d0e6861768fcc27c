//! The env-lane monitors against direct evaluation, for many envs with partial resets: sizes
//! on both sides of the lane width (`lanes::TILE`) and of the thread-pool thresholds. The
//! smooth monitor is checked against the offline full robustness of each env's window (the
//! program's own window passes, Sec. 4.5) and, for its sign, against the hard evaluator.

use std::collections::BTreeMap;

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use video2stl::batch::{robustness, rolling, Dims};
use video2stl::lanes::{PARALLEL_ENVS, TILE};
use video2stl::prefix::PARALLEL_ENVS as PREFIX_BLOCK;
use video2stl::{Backbone, Formula, Node, PrefixMonitor, Program, RollingMonitor, Semantics, TemporalOp};

/// Hard robustness of `node` at time `t` of the trace `x[t][p]`, windows clipped at its end.
fn direct(node: &Node, x: &[Vec<f64>], t: usize) -> f64 {
    match node {
        Node::Pred { name, .. } => x[t][usize::from(name.as_bytes()[0] - b'a')],
        Node::Not(c) => -direct(c, x, t),
        Node::And(cs) => cs.iter().map(|c| direct(c, x, t)).fold(f64::INFINITY, f64::min),
        Node::Or(cs) => cs.iter().map(|c| direct(c, x, t)).fold(f64::NEG_INFINITY, f64::max),
        Node::Implies(l, r) => (-direct(l, x, t)).max(direct(r, x, t)),
        Node::Temporal { op, lo, hi, child } => {
            let (a, b) = (lo.value().unwrap() as usize, hi.value().unwrap() as usize);
            let vals = (t + a..=(t + b).min(x.len() - 1)).map(|u| direct(child, x, u));
            match op {
                TemporalOp::Eventually => vals.fold(f64::NEG_INFINITY, f64::max),
                TemporalOp::Always => vals.fold(f64::INFINITY, f64::min),
            }
        }
    }
}

/// `-1`, `0` or `1`: the sign the sign-preserving semantics keep exactly (Sec. 4.5).
fn sign(v: f64) -> i8 {
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// Equal up to rounding: the same infinity, or within `1e-10` relative (absolute below 1).
fn close(got: f64, want: f64) -> bool {
    got == want || (got - want).abs() <= 1e-10 * want.abs().max(1.0)
}

fn beta_strategy() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.5), Just(3.0), Just(10.0), Just(100.0), 0.1f64..20.0]
}

fn formula_strategy() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![Just("a".to_string()), Just("b".to_string()), Just("c".to_string())];
    leaf.prop_recursive(4, 20, 3, |inner| {
        prop_oneof![
            inner.clone().prop_map(|f| format!("NOT ({f})")),
            prop::collection::vec(inner.clone(), 2..4).prop_map(|fs| format!("({})", fs.join(" AND "))),
            prop::collection::vec(inner.clone(), 2..4).prop_map(|fs| format!("({})", fs.join(" OR "))),
            (inner.clone(), inner.clone()).prop_map(|(l, r)| format!("(({l}) -> ({r}))")),
            (0u64..4, 0u64..7, inner.clone()).prop_map(|(a, w, f)| format!("F_[{a},{}]({f})", a + w)),
            (0u64..4, 0u64..7, inner).prop_map(|(a, w, f)| format!("G_[{a},{}]({f})", a + w)),
        ]
    })
}

fn sample(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..20) {
        0 => f64::INFINITY,
        1 => f64::NEG_INFINITY,
        2..=5 => 0.0,
        6..=8 => 1.0,
        _ => rng.random_range(-5.0..5.0),
    }
}

/// Env counts around the lane width and the parallel threshold.
fn envs_strategy() -> impl Strategy<Value = usize> {
    prop_oneof![
        1usize..4,
        TILE - 1..TILE + 3,
        PARALLEL_ENVS - 1..PARALLEL_ENVS + 70,
        PREFIX_BLOCK - 1..PREFIX_BLOCK + 3
    ]
}

fn columns() -> Vec<String> {
    vec!["a".into(), "b".into(), "c".into()]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn lane_monitor_matches_direct_evaluation(texts in prop::collection::vec(formula_strategy(), 1..4), envs in envs_strategy(), window in 0usize..14, steps in 1usize..40, reset_rate in 0u32..4, seed in any::<u64>()) {
        let fs: Vec<Formula> = texts.iter().map(|t| Formula::parse(t, &BTreeMap::new()).unwrap()).collect();
        let prog = Program::compile(&fs, &columns()).unwrap();
        let mut mon = RollingMonitor::new(prog.clone(), envs, window, Semantics::Hard).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Per env, the samples since its last reset.
        let mut episodes: Vec<Vec<Vec<f64>>> = vec![Vec::new(); envs];
        let mut trace: Vec<Vec<f64>> = Vec::new();
        let nf = fs.len();
        for t in 0..steps {
            let mask: Vec<bool> = (0..envs).map(|_| rng.random_range(0..10) < reset_rate).collect();
            if t > 0 && mask.iter().any(|&m| m) {
                mon.reset(Some(&mask)).unwrap();
                for (ep, &m) in episodes.iter_mut().zip(&mask) {
                    if m {
                        ep.clear();
                    }
                }
            }
            let rows: Vec<Vec<f64>> = (0..envs).map(|_| (0..3).map(|_| sample(&mut rng)).collect()).collect();
            let flat: Vec<f64> = rows.iter().flatten().copied().collect();
            let out = mon.push(&flat).unwrap();
            trace.push(rows[0].clone());
            for (e, row) in rows.into_iter().enumerate() {
                episodes[e].push(row);
                let ep = &episodes[e];
                prop_assert_eq!(mon.steps()[e], ep.len());
                let seg = &ep[ep.len().saturating_sub(window + 1)..];
                for (i, f) in fs.iter().enumerate() {
                    let want = direct(f.root(), seg, 0);
                    let got = out[e * nf + i];
                    prop_assert!(got == want, "{} env {} of {} t={} window {}: {} vs {}", f, e, envs, t, window, got, want);
                }
            }
        }
        // With no reset, env 0 agrees with the offline rolling robustness bit for bit.
        if reset_rate == 0 {
            let flat: Vec<f64> = trace.iter().flatten().copied().collect();
            let offline = rolling(&prog, &flat, Dims { envs: 1, time: trace.len(), preds: 3 }, window, Semantics::Hard).unwrap();
            let mut again = RollingMonitor::new(prog.clone(), 1, window, Semantics::Hard).unwrap();
            for (t, row) in trace.iter().enumerate() {
                let out = again.push(row).unwrap();
                for i in 0..nf {
                    prop_assert_eq!(out[i].to_bits() == offline[t * nf + i].to_bits() || out[i] == offline[t * nf + i], true);
                }
            }
        }
    }

    #[test]
    fn smooth_lane_monitor_matches_offline_evaluation(texts in prop::collection::vec(formula_strategy(), 1..4), envs in envs_strategy(), window in 0usize..14, steps in 1usize..40, reset_rate in 0u32..4, beta_bool in beta_strategy(), beta_temporal in beta_strategy(), seed in any::<u64>()) {
        let fs: Vec<Formula> = texts.iter().map(|t| Formula::parse(t, &BTreeMap::new()).unwrap()).collect();
        let prog = Program::compile(&fs, &columns()).unwrap();
        let sem = Semantics::smooth(beta_bool, beta_temporal).unwrap();
        let mut mon = RollingMonitor::new(prog.clone(), envs, window, sem).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut episodes: Vec<Vec<Vec<f64>>> = vec![Vec::new(); envs];
        let mut trace: Vec<Vec<f64>> = Vec::new();
        let mut outs: Vec<Vec<f64>> = Vec::new();
        let nf = fs.len();
        for t in 0..steps {
            let mask: Vec<bool> = (0..envs).map(|_| rng.random_range(0..10) < reset_rate).collect();
            if t > 0 && mask.iter().any(|&m| m) {
                mon.reset(Some(&mask)).unwrap();
                for (ep, &m) in episodes.iter_mut().zip(&mask) {
                    if m {
                        ep.clear();
                    }
                }
            }
            let rows: Vec<Vec<f64>> = (0..envs).map(|_| (0..3).map(|_| sample(&mut rng)).collect()).collect();
            let flat: Vec<f64> = rows.iter().flatten().copied().collect();
            let out = mon.push(&flat).unwrap();
            trace.push(rows[0].clone());
            outs.push(out[..nf].to_vec());
            for (e, row) in rows.into_iter().enumerate() {
                episodes[e].push(row);
                let ep = &episodes[e];
                prop_assert_eq!(mon.steps()[e], ep.len());
                let seg = &ep[ep.len().saturating_sub(window + 1)..];
                let seg_flat: Vec<f64> = seg.iter().flatten().copied().collect();
                let offline = robustness(&prog, &seg_flat, Dims { envs: 1, time: seg.len(), preds: 3 }, sem).unwrap();
                for (i, f) in fs.iter().enumerate() {
                    let (got, want) = (out[e * nf + i], offline[i]);
                    prop_assert!(close(got, want), "{} env {} of {} t={} window {} betas {} {}: {} vs {}", f, e, envs, t, window, beta_bool, beta_temporal, got, want);
                    let hard = direct(f.root(), seg, 0);
                    prop_assert_eq!(sign(got), sign(hard), "{} env {} t={}: smooth {} hard {}", f, e, t, got, hard);
                }
            }
        }
        // With no reset, env 0 agrees with the per-env engine of the offline rolling robustness.
        if reset_rate == 0 {
            let flat: Vec<f64> = trace.iter().flatten().copied().collect();
            let offline = rolling(&prog, &flat, Dims { envs: 1, time: trace.len(), preds: 3 }, window, sem).unwrap();
            for (t, out) in outs.iter().enumerate() {
                for i in 0..nf {
                    prop_assert!(close(out[i], offline[t * nf + i]), "t={} formula {}: {} vs {}", t, i, out[i], offline[t * nf + i]);
                }
            }
        }
    }

    #[test]
    fn prefix_monitor_with_partial_resets_matches_one_env_monitors(k in 1usize..4, bounds in prop::collection::vec((0u64..3, 0u64..5), 4), hold in prop::option::of(0u64..4), envs in envs_strategy(), steps in 1usize..30, seed in any::<u64>()) {
        let names = ["a", "b", "c"];
        let mut text = match hold {
            Some(g) => format!("G_[0,{g}]({})", names[k - 1]),
            None => names[k - 1].to_string(),
        };
        for i in (0..k).rev() {
            let (lo, w) = bounds[i];
            let inner = if i + 1 == k { text.clone() } else { format!("{} AND {}", names[i], text) };
            text = format!("F_[{lo},{}]({inner})", lo + w);
        }
        let f = Formula::parse(&text, &BTreeMap::new()).unwrap();
        let backbone = Backbone::from_formula(&f, &columns()).unwrap();
        let mut batched = PrefixMonitor::new(backbone.clone(), envs).unwrap();
        // Reference: one single-env monitor per env, rebuilt at each of its resets.
        let mut single: Vec<PrefixMonitor> = (0..envs).map(|_| PrefixMonitor::new(backbone.clone(), 1).unwrap()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..steps {
            let mask: Vec<bool> = (0..envs).map(|_| rng.random_range(0..10) == 0).collect();
            batched.reset(Some(&mask)).unwrap();
            for (m, &r) in single.iter_mut().zip(&mask) {
                if r {
                    *m = PrefixMonitor::new(backbone.clone(), 1).unwrap();
                }
            }
            let rows: Vec<f64> = (0..envs * 3).map(|_| [1.0, -1.0, 0.0][rng.random_range(0..3)]).collect();
            let out = batched.step(&rows).unwrap();
            let stages = batched.stages();
            for (e, m) in single.iter_mut().enumerate() {
                let want = m.step(&rows[e * 3..e * 3 + 3]).unwrap()[0];
                prop_assert_eq!(out[e], want, "{} env {}", text, e);
                prop_assert_eq!(stages[e], m.stages()[0]);
            }
        }
    }
}

proptest! {
    // Cheap cases; witness runs only overflow a too-small ring on rare chains of samples.
    #![proptest_config(ProptestConfig::with_cases(1500))]

    #[test]
    fn prefix_runs_with_late_tight_windows_match_brute_force(k in 2usize..4, bounds in prop::collection::vec((0u64..9, 0u64..3), 4), hold in prop::option::of(0u64..5), x in prop::collection::vec(prop::collection::vec(prop_oneof![Just(1.0f64), Just(-1.0)], 3), 1..40)) {
        let names = ["a", "b", "c"];
        let mut text = match hold {
            Some(g) => format!("G_[0,{g}]({})", names[k - 1]),
            None => names[k - 1].to_string(),
        };
        for i in (0..k).rev() {
            let (lo, w) = bounds[i];
            let inner = if i + 1 == k { text.clone() } else { format!("{} AND {}", names[i], text) };
            text = format!("F_[{lo},{}]({inner})", lo + w);
        }
        let f = Formula::parse(&text, &BTreeMap::new()).unwrap();
        let mut pm = PrefixMonitor::new(Backbone::from_formula(&f, &columns()).unwrap(), 1).unwrap();
        let g = hold.unwrap_or(0) as usize;
        // reach[stage][u]: the stage is reached at step u by some chain of witnesses.
        let mut reach: Vec<Vec<bool>> = vec![Vec::new(); k];
        for t in 0..x.len() {
            pm.step(&x[t]).unwrap();
            for stage in 0..k {
                let (lo, w) = bounds[stage];
                let (lo, hi) = (lo as usize, (lo + w) as usize);
                let opens = |tau: usize, reach: &Vec<Vec<bool>>| {
                    if stage == 0 {
                        lo <= tau && tau <= hi
                    } else {
                        (0..=tau).any(|p| reach[stage - 1][p] && p + lo <= tau && tau <= p + hi)
                    }
                };
                let r = if stage + 1 == k && hold.is_some() {
                    t >= g && opens(t - g, &reach) && (t - g..=t).all(|v| x[v][stage] >= 0.0)
                } else {
                    opens(t, &reach) && x[t][stage] >= 0.0
                };
                reach[stage].push(r);
            }
            let best = (0..k).filter(|&s| reach[s].iter().any(|&r| r)).map(|s| s + 1).max().unwrap_or(0);
            prop_assert_eq!(pm.stages()[0], best, "{} at t={}", text, t);
        }
    }
}
