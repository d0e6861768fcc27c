//! Property tests for text the kernel does not control (VLM-written banks reach the parser):
//! random bytes, random token soup and random deep formulas go through parsing, the canonical
//! text, bank compilation and a short evaluation, and must come back as a value or an
//! [`Error`], never a panic, an abort or a stack overflow (issue 9, section 1).
//!
//! The case count is proptest's (256 by default); `PROPTEST_CASES=N` runs a longer campaign.

use std::collections::BTreeMap;

use proptest::prelude::*;
use video2stl::batch::{robustness, rolling, Dims};
use video2stl::{Backbone, Error, Formula, Program, Semantics, MAX_DEPTH};

/// Everything a bank does with `text`, each step allowed to fail with an [`Error`] only.
fn exercise(text: &str) {
    let Ok(f) = Formula::parse(text, &BTreeMap::new()) else {
        return;
    };
    let printed = f.to_string();
    assert_eq!(Formula::parse(&printed, &BTreeMap::new()).as_ref(), Ok(&f), "{printed}");
    let params: BTreeMap<String, u64> = f.symbols().into_iter().map(|s| (s, 3)).collect();
    let Ok(f) = f.bind(&params) else { return };
    let cols = f.predicates();
    let _ = Backbone::from_formula(&f, &cols);
    let Ok(prog) = Program::compile(std::slice::from_ref(&f), &cols) else {
        return;
    };
    let d = Dims {
        envs: 2,
        time: 5,
        preds: cols.len(),
    };
    let x: Vec<f64> = (0..d.envs * d.time * d.preds).map(|i| (i % 7) as f64 - 3.0).collect();
    let smooth = Semantics::smooth(2.0, 0.5).expect("valid sharpness");
    for sem in [Semantics::Hard, smooth] {
        let full = robustness(&prog, &x, d, sem).expect("a compiled bank evaluates");
        assert_eq!(full.len(), d.envs * d.time);
        let rolled = rolling(&prog, &x, d, 2, sem).expect("a compiled bank evaluates");
        assert_eq!(rolled.len(), d.envs * d.time);
    }
}

/// Grammar tokens, so that random sequences reach deep and odd-but-valid structures.
fn token() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "(",
        ")",
        "(",
        ")",
        "NOT ",
        "¬",
        " AND ",
        " OR ",
        "∧",
        "∨",
        " -> ",
        "→",
        "F_[0,2]",
        "G_[1,3]",
        "F[0,H]",
        "G_[h,h]",
        "F_[0,18446744073709551615]",
        "F_[",
        "]",
        "[",
        ",",
        "a",
        "b",
        "Near(e,o)",
        "c(1)",
        " ",
    ])
}

/// A formula built by wrapping an atom `ops.len()` times, with its operator depth.
fn deep_formula(ops: &[u8]) -> (String, usize) {
    let (mut text, mut depth, mut bare) = ("a".to_string(), 0usize, true);
    for &op in ops {
        // `bare`: the text is an atom or starts with a prefix operator, so it needs no
        // parentheses as the operand of another prefix operator.
        let operand = if bare { text.clone() } else { format!("({text})") };
        (text, depth, bare) = match op % 9 {
            0 => (format!("NOT {operand}"), depth + 1, true),
            1 => (format!("F_[0,{}] {operand}", op % 4), depth + 1, true),
            2 => (format!("G_[{0},{0}]({text})", op % 3), depth + 1, true),
            3 => (format!("b AND ({text})"), depth + 1, false),
            4 => (format!("({text}) OR b OR c"), depth + 1, false),
            5 => (format!("({text}) -> b"), depth + 1, false),
            6 => (format!("b -> ({text})"), depth + 1, false),
            7 => (format!("(({text}))"), depth, bare),
            _ => (format!("b AND (c OR ({text}))"), depth + 2, false),
        };
    }
    (text, depth)
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        exercise(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn random_token_soup_never_panics(tokens in prop::collection::vec(token(), 0..400)) {
        exercise(&tokens.concat());
    }

    #[test]
    fn deep_formulas_parse_up_to_the_limit_and_are_refused_past_it(
        ops in prop::collection::vec(any::<u8>(), 0..(MAX_DEPTH + 200))
    ) {
        let (text, depth) = deep_formula(&ops);
        match Formula::parse(&text, &BTreeMap::new()) {
            Ok(_) => {
                prop_assert!(depth <= MAX_DEPTH, "{depth} levels accepted");
                exercise(&text);
            }
            Err(Error::Parse { message, .. }) => {
                prop_assert!(depth > MAX_DEPTH, "{depth} levels refused: {message}");
                prop_assert!(message.contains(&format!("{MAX_DEPTH} operators")), "{message}");
            }
            Err(other) => prop_assert!(false, "unexpected error {other}"),
        }
    }
}

/// A bound at the edges of the representable range.
fn bound() -> impl Strategy<Value = String> {
    prop_oneof![
        (0u64..4).prop_map(|v| v.to_string()),
        Just(u64::MAX.to_string()),
        Just((u64::MAX - 1).to_string()),
        Just((1u64 << 32).to_string()),
        Just("H".to_string()),
    ]
}

/// Valid formulas whose intervals reach the ends of the integer range.
fn extreme_formula() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![Just("a".to_string()), Just("b".to_string())];
    leaf.prop_recursive(4, 16, 2, |inner| {
        prop_oneof![
            (bound(), bound(), inner.clone()).prop_map(|(lo, hi, f)| format!("F_[{lo},{hi}]({f})")),
            (bound(), bound(), inner.clone()).prop_map(|(lo, hi, f)| format!("G_[{lo},{hi}]({f})")),
            (inner.clone(), inner.clone()).prop_map(|(l, r)| format!("({l}) AND ({r})")),
            (inner.clone(), inner).prop_map(|(l, r)| format!("({l}) -> ({r})")),
        ]
    })
}

proptest! {
    #[test]
    fn extreme_interval_bounds_never_panic(text in extreme_formula()) {
        exercise(&text);
    }
}
