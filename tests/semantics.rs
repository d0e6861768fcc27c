//! Property tests of the compiled kernel against a direct recursive evaluation of the
//! semantics, for full signals, rolling windows, the online monitor and the prefix monitor.

use std::collections::BTreeMap;

use proptest::prelude::*;
use video2stl::batch::{robustness, rolling, Dims};
use video2stl::smooth::{smax_sp, smin_sp};
use video2stl::{Backbone, Formula, Node, PrefixMonitor, Program, RollingMonitor, Semantics, TemporalOp};

/// Direct evaluation of `node` at time `t` of the trace `x[t][p]`, windows clipped at its end.
fn naive(node: &Node, x: &[Vec<f64>], cols: &[String], t: usize, sem: Semantics) -> f64 {
    let red = |vals: Vec<f64>, is_max: bool, temporal: bool| -> f64 {
        match sem {
            Semantics::Hard => {
                if is_max {
                    vals.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                } else {
                    vals.iter().copied().fold(f64::INFINITY, f64::min)
                }
            }
            Semantics::Smooth {
                beta_bool,
                beta_temporal,
            } => {
                let beta = if temporal { beta_temporal } else { beta_bool };
                if is_max {
                    smax_sp(&vals, beta)
                } else {
                    smin_sp(&vals, beta)
                }
            }
        }
    };
    match node {
        Node::Pred { name, args } => {
            let text = Node::atom_text(name, args);
            x[t][cols.iter().position(|c| *c == text).expect("known column")]
        }
        Node::Not(c) => -naive(c, x, cols, t, sem),
        Node::And(cs) => red(cs.iter().map(|c| naive(c, x, cols, t, sem)).collect(), false, false),
        Node::Or(cs) => red(cs.iter().map(|c| naive(c, x, cols, t, sem)).collect(), true, false),
        Node::Implies(l, r) => red(vec![-naive(l, x, cols, t, sem), naive(r, x, cols, t, sem)], true, false),
        Node::Temporal { op, lo, hi, child } => {
            let (a, b) = (lo.value().unwrap() as usize, hi.value().unwrap() as usize);
            let end = (t + b).min(x.len() - 1);
            let vals: Vec<f64> = (t + a..=end)
                .filter(|&u| u < x.len())
                .map(|u| naive(child, x, cols, u, sem))
                .collect();
            red(vals, *op == TemporalOp::Eventually, true)
        }
    }
}

fn formula_strategy() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![Just("a".to_string()), Just("b".to_string()), Just("c".to_string())];
    leaf.prop_recursive(4, 24, 3, |inner| {
        prop_oneof![
            inner.clone().prop_map(|f| format!("NOT ({f})")),
            prop::collection::vec(inner.clone(), 2..4).prop_map(|fs| format!("({})", fs.join(" AND "))),
            prop::collection::vec(inner.clone(), 2..4).prop_map(|fs| format!("({})", fs.join(" OR "))),
            (inner.clone(), inner.clone()).prop_map(|(l, r)| format!("(({l}) -> ({r}))")),
            (0u64..4, 0u64..6, inner.clone()).prop_map(|(a, w, f)| format!("F_[{a},{}]({f})", a + w)),
            (0u64..4, 0u64..6, inner).prop_map(|(a, w, f)| format!("G_[{a},{}]({f})", a + w)),
        ]
    })
}

fn value_strategy() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(1.0), Just(-1.0), -5.0f64..5.0]
}

fn close(x: f64, y: f64) -> bool {
    x == y || (x - y).abs() <= 1e-9 * (1.0 + y.abs())
}

fn sem_strategy() -> impl Strategy<Value = Semantics> {
    prop_oneof![
        Just(Semantics::Hard),
        (0.5f64..20.0, 0.5f64..20.0).prop_map(|(b, t)| Semantics::smooth(b, t).unwrap()),
    ]
}

fn columns() -> Vec<String> {
    vec!["a".into(), "b".into(), "c".into()]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn full_signal_matches_naive(texts in prop::collection::vec(formula_strategy(), 1..4), x in prop::collection::vec(prop::collection::vec(value_strategy(), 3), 1..25), sem in sem_strategy()) {
        let fs: Vec<Formula> = texts.iter().map(|t| Formula::parse(t, &BTreeMap::new()).unwrap()).collect();
        let cols = columns();
        let prog = Program::compile(&fs, &cols).unwrap();
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let d = Dims { envs: 1, time: x.len(), preds: 3 };
        let out = robustness(&prog, &flat, d, sem).unwrap();
        for t in 0..x.len() {
            for (i, f) in fs.iter().enumerate() {
                let want = naive(f.root(), &x, &cols, t, sem);
                let got = out[t * fs.len() + i];
                prop_assert!(close(got, want), "{} at t={}: {} vs {}", f, t, got, want);
                prop_assert_eq!(got >= 0.0, naive(f.root(), &x, &cols, t, Semantics::Hard) >= 0.0, "sign of {} at {}", f, t);
            }
        }
    }

    #[test]
    fn rolling_and_monitor_match_truncated_naive(texts in prop::collection::vec(formula_strategy(), 1..3), x in prop::collection::vec(prop::collection::vec(value_strategy(), 3), 1..30), window in 0usize..8, sem in sem_strategy(), reset_at in 0usize..30) {
        let fs: Vec<Formula> = texts.iter().map(|t| Formula::parse(t, &BTreeMap::new()).unwrap()).collect();
        let cols = columns();
        let prog = Program::compile(&fs, &cols).unwrap();
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let d = Dims { envs: 1, time: x.len(), preds: 3 };
        let out = rolling(&prog, &flat, d, window, sem).unwrap();
        let mut mon = RollingMonitor::new(prog.clone(), 2, window, sem).unwrap();
        let mut since_reset = 0usize;
        for t in 0..x.len() {
            let s = t.saturating_sub(window);
            let seg = &x[s..=t];
            if t == reset_at {
                mon.reset(Some(&[false, true])).unwrap();
                since_reset = t;
            }
            let row: Vec<f64> = x[t].iter().chain(x[t].iter()).copied().collect();
            let pushed = mon.push(&row).unwrap();
            let s1 = t.saturating_sub(window).max(since_reset);
            let seg1 = &x[s1..=t];
            for (i, f) in fs.iter().enumerate() {
                let want = naive(f.root(), seg, &cols, 0, sem);
                prop_assert!(close(out[t * fs.len() + i], want), "rolling {} t={}", f, t);
                prop_assert!(close(pushed[i], want), "monitor env0 {} t={}", f, t);
                let want1 = naive(f.root(), seg1, &cols, 0, sem);
                prop_assert!(close(pushed[fs.len() + i], want1), "monitor env1 {} t={}", f, t);
            }
        }
    }

    #[test]
    fn prefix_monitor_matches_brute_force(k in 1usize..4, bounds in prop::collection::vec((0u64..3, 0u64..5), 4), hold in prop::option::of(0u64..4), x in prop::collection::vec(prop::collection::vec(prop_oneof![Just(1.0f64), Just(-1.0), Just(0.0)], 3), 1..25)) {
        let names = ["a", "b", "c"];
        let last = match hold {
            Some(g) => format!("G_[0,{g}]({})", names[k - 1]),
            None => names[k - 1].to_string(),
        };
        let mut text = last;
        for i in (0..k).rev() {
            let (lo, w) = bounds[i];
            let inner = if i + 1 == k { text.clone() } else { format!("{} AND {}", names[i], text) };
            text = format!("F_[{lo},{}]({inner})", lo + w);
        }
        let f = Formula::parse(&text, &BTreeMap::new()).unwrap();
        let cols = columns();
        let mut pm = PrefixMonitor::new(Backbone::from_formula(&f, &cols).unwrap(), 1).unwrap();
        let mut total = 0.0;
        for t in 0..x.len() {
            total += pm.step(&x[t]).unwrap()[0];
            // Brute force: the furthest stage j such that some increasing chain of witness times
            // t_1 <= ... <= t_j <= t exists, within the windows, using samples up to t only.
            let holds = |stage: usize, u: usize| x[u][stage] >= 0.0;
            let g = hold.unwrap_or(0) as usize;
            let mut reach: Vec<Vec<bool>> = vec![vec![false; t + 1]; k];
            for stage in 0..k {
                let (lo, w) = bounds[stage];
                let (lo, hi) = (lo as usize, (lo + w) as usize);
                for u in 0..=t {
                    let in_window = |tau: usize| {
                        if stage == 0 {
                            lo <= tau && tau <= hi
                        } else {
                            (0..=tau).any(|p| reach[stage - 1][p] && p + lo <= tau && tau <= p + hi)
                        }
                    };
                    reach[stage][u] = if stage + 1 == k && hold.is_some() {
                        u >= g && in_window(u - g) && (u - g..=u).all(|v| holds(stage, v))
                    } else {
                        in_window(u) && holds(stage, u)
                    };
                }
            }
            let best = (0..k).filter(|&s| reach[s].iter().any(|&r| r)).map(|s| s + 1).max().unwrap_or(0);
            prop_assert_eq!(pm.stages()[0], best, "{} at t={}", text, t);
            prop_assert!((total - best as f64 / k as f64).abs() < 1e-12);
        }
    }
}

#[test]
fn finite_trace_edges() {
    let cols = vec!["a".to_string()];
    let f = |s: &str| Formula::parse(s, &BTreeMap::new()).unwrap();
    let prog = Program::compile(&[f("F_[2,3](a)"), f("G_[2,3](a)"), f("G_[0,100](a)")], &cols).unwrap();
    let x = [1.0, -2.0, 3.0, -4.0];
    let out = robustness(
        &prog,
        &x,
        Dims {
            envs: 1,
            time: 4,
            preds: 1,
        },
        Semantics::Hard,
    )
    .unwrap();
    let row = |t: usize| &out[t * 3..t * 3 + 3];
    assert_eq!(row(0), &[3.0, -4.0, -4.0]);
    assert_eq!(row(1), &[-4.0, -4.0, -4.0]);
    assert_eq!(row(2), &[f64::NEG_INFINITY, f64::INFINITY, -4.0]);
    assert_eq!(row(3), &[f64::NEG_INFINITY, f64::INFINITY, -4.0]);
}

#[test]
fn large_margins_stay_finite_with_sharp_beta() {
    let cols = vec!["a".to_string(), "b".to_string()];
    let f = Formula::parse("F_[0,3](a AND G_[0,2](b)) OR (a -> b)", &BTreeMap::new()).unwrap();
    let prog = Program::compile(&[f], &cols).unwrap();
    let x: Vec<f64> = (0..40).map(|i| if i % 3 == 0 { 1e6 } else { -1e6 }).collect();
    let sem = Semantics::smooth(100.0, 100.0).unwrap();
    let out = robustness(
        &prog,
        &x,
        Dims {
            envs: 1,
            time: 20,
            preds: 2,
        },
        sem,
    )
    .unwrap();
    assert!(out.iter().all(|v| !v.is_nan()));
    let hard = robustness(
        &prog,
        &x,
        Dims {
            envs: 1,
            time: 20,
            preds: 2,
        },
        Semantics::Hard,
    )
    .unwrap();
    for (s, h) in out.iter().zip(&hard) {
        assert_eq!(*s >= 0.0, *h >= 0.0);
    }
}

#[test]
fn nan_is_refused_with_its_position() {
    let cols = vec!["a".to_string(), "b".to_string()];
    let prog = Program::compile(&[Formula::parse("a AND b", &BTreeMap::new()).unwrap()], &cols).unwrap();
    let mut x = vec![0.0; 2 * 3 * 2];
    x[2 * 3 + 2 * 2 + 1] = f64::NAN;
    let e = robustness(
        &prog,
        &x,
        Dims {
            envs: 2,
            time: 3,
            preds: 2,
        },
        Semantics::Hard,
    )
    .unwrap_err();
    assert_eq!(e.to_string(), "NaN margin at env 1, time 2, predicate \"b\"");
}
