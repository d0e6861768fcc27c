//! Seeded workloads shared by the criterion benches (issue 2, W1–W3).

#![allow(dead_code)]

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use video2stl::{Formula, Program};

/// `P` random-walk margin columns of length `t`, row-major `[t, p]`, seeded.
pub fn random_walk(t: usize, p: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = vec![0.0; t * p];
    let mut cur = vec![0.0f64; p];
    for row in x.chunks_exact_mut(p) {
        for (c, v) in cur.iter_mut().zip(row.iter_mut()) {
            *c += rng.random_range(-0.1..0.1);
            *v = *c;
        }
    }
    x
}

/// Compiles formula texts against their predicates in order of first appearance.
pub fn compile(texts: &[&str]) -> Program {
    let fs: Vec<Formula> = texts
        .iter()
        .map(|t| Formula::parse(t, &BTreeMap::new()).expect("bench formula parses"))
        .collect();
    let mut cols: Vec<String> = Vec::new();
    for f in &fs {
        for p in f.predicates() {
            if !cols.contains(&p) {
                cols.push(p);
            }
        }
    }
    Program::compile(&fs, &cols).expect("bench formula compiles")
}

/// W1: the nested three-stage sequence.
pub const W1: &str = "F_[0,200](a AND F_[0,50](b AND F_[0,50](c)))";
/// W2: recurrence over a window.
pub const W2: &str = "G_[0,30](F_[0,20](a))";
/// W3: the two-stage local formula.
pub const W3: &str = "F_[0,10](a AND F_[0,10](b))";
/// The 8 PushCube candidate shapes of the paper's appendix (A.2.1) with bounds ≤ 50:
/// H_task = 50, h_engage = h_settle = 10, h_progress = h_goal = 20.
pub const PUSHCUBE: [&str; 8] = [
    "F_[0,50](Near AND F_[0,10](Engaged))",
    "F_[0,50](Toward_goal AND F_[0,20](At_goal))",
    "F_[0,50](Engaged AND F_[0,20](Toward_goal AND F_[0,20](At_goal)))",
    "F_[0,50](Displaced) AND F_[0,50](Toward_goal)",
    "G_[0,50](On_support)",
    "F_[0,50](At_goal AND F_[0,10](Static))",
    "F_[0,50](Toward_goal AND F_[0,20](At_goal AND F_[0,10](Static)))",
    "F_[0,50](Toward_goal AND F_[0,20](At_goal)) AND G_[0,50](On_support)",
];
/// The K = 3 backbone of the prefix bench.
pub const BACKBONE: &str = "F_[0,100](a AND F_[0,30](b AND F_[0,30](c)))";
/// The paper's locomotion GPT-5.6 bank (`python/video2stl/data/banks/locomotion_gpt.json`, 11
/// formulas, appendix table tab:gpt_specs) bound with the trot preset of `tab:gpt_parameters`:
/// H = 30, h_c = 20, h_s = 10 (docs/GROUNDING.md).
pub const LOCOMOTION_GPT: [&str; 11] = [
    "G_[0,30](F_[0,20](Touchdown(front_left))) AND G_[0,30](F_[0,20](Touchdown(front_right))) AND G_[0,30](F_[0,20](Touchdown(hind_left))) AND G_[0,30](F_[0,20](Touchdown(hind_right)))",
    "G_[0,30](F_[0,20](Liftoff(front_left))) AND G_[0,30](F_[0,20](Liftoff(front_right))) AND G_[0,30](F_[0,20](Liftoff(hind_left))) AND G_[0,30](F_[0,20](Liftoff(hind_right)))",
    "G_[0,30](F_[0,20](Touchdown(front_left) AND Touchdown(hind_right))) AND G_[0,30](F_[0,20](Touchdown(front_right) AND Touchdown(hind_left)))",
    "G_[0,30](F_[0,20](Liftoff(front_left) AND Liftoff(hind_right))) AND G_[0,30](F_[0,20](Liftoff(front_right) AND Liftoff(hind_left)))",
    "G_[0,30](F_[0,20](Contact(front_left) AND Contact(hind_right))) AND G_[0,30](F_[0,20](Contact(front_right) AND Contact(hind_left)))",
    "G_[0,30](F_[0,20](Swing(front_left) AND Swing(hind_right))) AND G_[0,30](F_[0,20](Swing(front_right) AND Swing(hind_left)))",
    "G_[0,30](Touchdown(front_left) -> F_[0,10](Touchdown(front_right))) AND G_[0,30](Touchdown(front_right) -> F_[0,10](Touchdown(front_left))) AND G_[0,30](Touchdown(hind_left) -> F_[0,10](Touchdown(hind_right))) AND G_[0,30](Touchdown(hind_right) -> F_[0,10](Touchdown(hind_left)))",
    "G_[0,30](Swing(front_left) -> F_[0,10](Swing(hind_left))) AND G_[0,30](Swing(hind_left) -> F_[0,10](Swing(front_left))) AND G_[0,30](Swing(front_right) -> F_[0,10](Swing(hind_right))) AND G_[0,30](Swing(hind_right) -> F_[0,10](Swing(front_right)))",
    "G_[0,30](Trunk_height_stable(trunk)) AND G_[0,30](Trunk_pitch_stable(trunk))",
    "G_[0,30](Support_count_at_least(2))",
    "G_[0,30](Periodic_leg_motion(front_left)) AND G_[0,30](Periodic_leg_motion(front_right)) AND G_[0,30](Periodic_leg_motion(hind_left)) AND G_[0,30](Periodic_leg_motion(hind_right))",
];
