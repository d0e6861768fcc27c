//! Formulas compiled once into a flat program, and its evaluation over a block of samples.
//!
//! A bank of formulas becomes one list of instructions in post-order with shared
//! subformulas merged (hash-consing), so a subformula that several formulas of the bank contain
//! is computed once. Evaluation runs the list front to back over contiguous per-node buffers;
//! temporal operators use the sliding reductions of [`crate::window`]. Each node is computed
//! only over the positions its parents read (`need`), so evaluating a trailing window at its
//! first sample (the rolling-window reward, Sec. 4.6.1) touches no more than it must.

use std::collections::HashMap;

use crate::error::{Error, Result};
use crate::formula::{Formula, Node, TemporalOp};
use crate::smooth::{smax2, SoftMax};
use crate::window::{sliding, sliding_soft, Max, Min, Scratch, SoftScratch};

/// Which quantitative semantics to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Semantics {
    /// Classical min/max robustness.
    Hard,
    /// The paper's sign-preserving Boltzmann reductions (Sec. 4.5) for every min/max: `beta_bool`
    /// for AND/OR/->, `beta_temporal` for F/G.
    Smooth {
        /// Sharpness of Boolean reductions.
        beta_bool: f64,
        /// Sharpness of temporal reductions.
        beta_temporal: f64,
    },
}

impl Semantics {
    /// Smooth semantics with validated sharpness values (finite and > 0).
    pub fn smooth(beta_bool: f64, beta_temporal: f64) -> Result<Self> {
        for (what, b) in [("beta_bool", beta_bool), ("beta_temporal", beta_temporal)] {
            if !(b.is_finite() && b > 0.0) {
                return Err(Error::invalid(what, "a finite number > 0", b));
            }
        }
        Ok(Semantics::Smooth {
            beta_bool,
            beta_temporal,
        })
    }
}

/// One compiled node; children are indices of earlier instructions.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(crate) enum Instr {
    Atom(usize),
    Not(usize),
    And(Vec<usize>),
    Or(Vec<usize>),
    Implies(usize, usize),
    Temporal {
        op: TemporalOp,
        a: usize,
        b: usize,
        child: usize,
    },
}

/// A compiled bank: instructions in post-order and one root per formula.
#[derive(Debug, Clone)]
pub struct Program {
    instrs: Vec<Instr>,
    roots: Vec<usize>,
    columns: Vec<String>,
}

/// Which positions of each instruction a trailing-window evaluation reads; see
/// [`Program::reach`].
pub(crate) struct Reach {
    pub(crate) lo: Vec<usize>,
    pub(crate) hi: Vec<usize>,
    pub(crate) lo_read: Vec<usize>,
    pub(crate) span: Vec<usize>,
}

/// A view of `P` signal columns of equal length, laid out as blocks of `stride` samples:
/// column `p` is `data[p*stride + offset ..][..len]`.
#[derive(Debug, Clone, Copy)]
pub struct Columns<'a> {
    /// The backing samples.
    pub data: &'a [f64],
    /// Distance between the starts of consecutive columns.
    pub stride: usize,
    /// Start of the block inside each column.
    pub offset: usize,
    /// Samples per column.
    pub len: usize,
}

impl<'a> Columns<'a> {
    #[inline]
    fn col(&self, p: usize) -> &'a [f64] {
        let start = p * self.stride + self.offset;
        &self.data[start..start + self.len]
    }
}

fn to_usize(v: u64) -> usize {
    usize::try_from(v).unwrap_or(usize::MAX)
}

impl Program {
    /// Compiles formulas against the column order `columns`; every formula must be fully bound
    /// and use only predicates among the columns.
    pub fn compile(formulas: &[Formula], columns: &[String]) -> Result<Self> {
        let mut index = HashMap::new();
        for (i, c) in columns.iter().enumerate() {
            if index.insert(c.clone(), i).is_some() {
                return Err(Error::DuplicatePredicate { predicate: c.clone() });
            }
        }
        let mut prog = Program {
            instrs: Vec::new(),
            roots: Vec::new(),
            columns: columns.to_vec(),
        };
        let mut memo = HashMap::new();
        for f in formulas {
            f.require_bound()?;
            let root = prog.emit(f.root(), &index, &mut memo)?;
            prog.roots.push(root);
        }
        Ok(prog)
    }

    fn emit(&mut self, node: &Node, index: &HashMap<String, usize>, memo: &mut HashMap<Instr, usize>) -> Result<usize> {
        let instr = match node {
            Node::Pred { name, args } => {
                let text = Node::atom_text(name, args);
                let col = *index.get(&text).ok_or_else(|| Error::UnknownPredicate {
                    predicate: text.clone(),
                    columns: self.columns.clone(),
                })?;
                Instr::Atom(col)
            }
            Node::Not(c) => Instr::Not(self.emit(c, index, memo)?),
            Node::And(cs) => Instr::And(cs.iter().map(|c| self.emit(c, index, memo)).collect::<Result<_>>()?),
            Node::Or(cs) => Instr::Or(cs.iter().map(|c| self.emit(c, index, memo)).collect::<Result<_>>()?),
            Node::Implies(l, r) => Instr::Implies(self.emit(l, index, memo)?, self.emit(r, index, memo)?),
            Node::Temporal { op, lo, hi, child } => {
                let a = lo.value().ok_or_else(|| node.unbound(lo))?;
                let b = hi.value().ok_or_else(|| node.unbound(hi))?;
                Instr::Temporal {
                    op: *op,
                    a: to_usize(a),
                    b: to_usize(b),
                    child: self.emit(child, index, memo)?,
                }
            }
        };
        if let Some(&i) = memo.get(&instr) {
            return Ok(i);
        }
        self.instrs.push(instr.clone());
        let i = self.instrs.len() - 1;
        memo.insert(instr, i);
        Ok(i)
    }

    /// Number of formulas (outputs).
    pub fn num_outputs(&self) -> usize {
        self.roots.len()
    }

    /// The column order the program reads.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Evaluates every formula at positions `0..root_need` of the block `cols` (treated as a
    /// whole trace: windows are clipped at its end) and calls `emit(formula, values)`.
    pub fn eval(
        &self,
        cols: &Columns<'_>,
        root_need: usize,
        sem: Semantics,
        ws: &mut Workspace,
        mut emit: impl FnMut(usize, &[f64]),
    ) {
        let len = cols.len;
        let root_need = root_need.min(len);
        let n = self.instrs.len();
        ws.need.clear();
        ws.need.resize(n, 0);
        for &r in &self.roots {
            ws.need[r] = root_need;
        }
        for i in (0..n).rev() {
            let need = ws.need[i];
            let mut raise = |c: usize, v: usize| {
                if ws.need[c] < v {
                    ws.need[c] = v;
                }
            };
            match &self.instrs[i] {
                Instr::Atom(_) => {}
                Instr::Not(c) => raise(*c, need),
                Instr::And(cs) | Instr::Or(cs) => cs.iter().for_each(|&c| raise(c, need)),
                Instr::Implies(l, r) => {
                    raise(*l, need);
                    raise(*r, need);
                }
                Instr::Temporal { b, child, .. } => raise(*child, need.saturating_add(*b).min(len)),
            }
        }
        if ws.bufs.len() < n {
            ws.bufs.resize_with(n, Vec::new);
        }
        for i in 0..n {
            let mut out = std::mem::take(&mut ws.bufs[i]);
            out.resize(ws.need[i], 0.0);
            let Workspace { bufs, hard, soft, .. } = ws;
            let bufs = &*bufs;
            self.apply(i, sem, (hard, soft), &mut out, |c| match self.instrs[c] {
                Instr::Atom(p) => cols.col(p),
                _ => &bufs[c],
            });
            ws.bufs[i] = out;
        }
        for (f, &r) in self.roots.iter().enumerate() {
            let vals = match self.instrs[r] {
                Instr::Atom(p) => &cols.col(p)[..root_need],
                _ => &ws.bufs[r][..root_need],
            };
            emit(f, vals);
        }
    }

    /// Computes instruction `i` into `out`. `operand(c)` gives the values of child `c` from the
    /// position of `out[0]` on, as far as they are known (the end of that slice is the end of
    /// the trace for temporal operators).
    pub(crate) fn apply<'v>(
        &self,
        i: usize,
        sem: Semantics,
        scratch: (&mut Scratch<f64>, &mut SoftScratch),
        out: &mut [f64],
        operand: impl Fn(usize) -> &'v [f64],
    ) {
        let n = out.len();
        match (&self.instrs[i], sem) {
            (Instr::Atom(_), _) => {}
            (Instr::Not(c), _) => {
                for (o, v) in out.iter_mut().zip(operand(*c)) {
                    *o = -v;
                }
            }
            (Instr::And(cs) | Instr::Or(cs), Semantics::Hard) => {
                let is_and = matches!(self.instrs[i], Instr::And(_));
                out.copy_from_slice(&operand(cs[0])[..n]);
                for &c in &cs[1..] {
                    for (o, &v) in out.iter_mut().zip(operand(c)) {
                        *o = if is_and { o.min(v) } else { o.max(v) };
                    }
                }
            }
            (Instr::And(cs) | Instr::Or(cs), Semantics::Smooth { beta_bool, .. }) => {
                // AND is -smax_sp(-operands): one sign flip on the way in and out.
                let sign = if matches!(self.instrs[i], Instr::And(_)) {
                    -1.0
                } else {
                    1.0
                };
                if let [l, r] = cs.as_slice() {
                    for ((o, &p), &q) in out.iter_mut().zip(operand(*l)).zip(operand(*r)) {
                        *o = sign * smax2(sign * p, sign * q, beta_bool);
                    }
                } else {
                    let xs: Vec<&[f64]> = cs.iter().map(|&c| operand(c)).collect();
                    for (u, o) in out.iter_mut().enumerate() {
                        let s = xs.iter().fold(SoftMax::EMPTY, |acc, x| {
                            acc.merge(SoftMax::single(sign * x[u]), beta_bool)
                        });
                        *o = sign * s.value();
                    }
                }
            }
            (Instr::Implies(l, r), sem) => {
                let (x, y) = (operand(*l), operand(*r));
                for (u, o) in out.iter_mut().enumerate() {
                    *o = match sem {
                        Semantics::Hard => (-x[u]).max(y[u]),
                        Semantics::Smooth { beta_bool, .. } => smax2(-x[u], y[u], beta_bool),
                    };
                }
            }
            (Instr::Temporal { op, a, b, child }, sem) => {
                let c = operand(*child);
                let (hard, soft) = scratch;
                match (op, sem) {
                    (TemporalOp::Eventually, Semantics::Hard) => sliding(&Max, c, *a, *b, out, hard),
                    (TemporalOp::Always, Semantics::Hard) => sliding(&Min, c, *a, *b, out, hard),
                    (TemporalOp::Eventually, Semantics::Smooth { beta_temporal, .. }) => {
                        sliding_soft(beta_temporal, false, c, *a, *b, out, soft);
                    }
                    (TemporalOp::Always, Semantics::Smooth { beta_temporal, .. }) => {
                        sliding_soft(beta_temporal, true, c, *a, *b, out, soft);
                    }
                }
            }
        }
    }

    /// The instructions, children before parents.
    pub(crate) fn instrs(&self) -> &[Instr] {
        &self.instrs
    }

    /// Per instruction: the column it reads if it is an atom.
    pub(crate) fn atom_column(&self, i: usize) -> Option<usize> {
        match self.instrs[i] {
            Instr::Atom(p) => Some(p),
            _ => None,
        }
    }

    /// The root instruction of each formula.
    pub(crate) fn roots(&self) -> &[usize] {
        &self.roots
    }

    /// For every instruction, relative to the position a root is read at: the offsets
    /// `[lo, hi]` of the positions its parents read, the smallest offset `lo_read` at which a
    /// parent's own needed range starts (so the child's values are handed over from there),
    /// and its span. `lo` is `usize::MAX` for an instruction no root reads; the offsets of one
    /// that is read saturate at `usize::MAX - 1` (far past any trace), so an interval bound
    /// near `u64::MAX` cannot pass for that marker.
    pub(crate) fn reach(&self) -> Reach {
        let n = self.instrs.len();
        let (mut lo, mut hi) = (vec![usize::MAX; n], vec![0usize; n]);
        let mut lo_read = vec![usize::MAX; n];
        for &r in &self.roots {
            lo[r] = 0;
            lo_read[r] = 0;
        }
        for i in (0..n).rev() {
            if lo[i] == usize::MAX {
                continue;
            }
            let (l, h) = (lo[i], hi[i]);
            let mut raise = |c: usize, dl: usize, dh: usize| {
                lo[c] = lo[c].min(l.saturating_add(dl).min(usize::MAX - 1));
                hi[c] = hi[c].max(h.saturating_add(dh));
                lo_read[c] = lo_read[c].min(l);
            };
            match &self.instrs[i] {
                Instr::Atom(_) => {}
                Instr::Not(c) => raise(*c, 0, 0),
                Instr::And(cs) | Instr::Or(cs) => cs.iter().for_each(|&c| raise(c, 0, 0)),
                Instr::Implies(l, r) => {
                    raise(*l, 0, 0);
                    raise(*r, 0, 0);
                }
                Instr::Temporal { a, b, child, .. } => raise(*child, *a, *b),
            }
        }
        let mut span = vec![0usize; n];
        for i in 0..n {
            span[i] = match &self.instrs[i] {
                Instr::Atom(_) => 0,
                Instr::Not(c) => span[*c],
                Instr::And(cs) | Instr::Or(cs) => cs.iter().map(|&c| span[c]).max().unwrap_or(0),
                Instr::Implies(l, r) => span[*l].max(span[*r]),
                Instr::Temporal { b, child, .. } => b.saturating_add(span[*child]),
            };
        }
        Reach { lo, hi, lo_read, span }
    }
}

/// Buffers reused across evaluations (one per thread, or one per parallel call).
#[derive(Default)]
pub struct Workspace {
    need: Vec<usize>,
    bufs: Vec<Vec<f64>>,
    hard: Scratch<f64>,
    soft: SoftScratch,
}

impl Workspace {
    /// A workspace whose long window passes run on the current rayon pool. Use it only where
    /// no thread-local workspace is borrowed across the call.
    pub fn parallel() -> Self {
        Workspace {
            hard: Scratch::parallel(),
            soft: SoftScratch::parallel(),
            ..Workspace::default()
        }
    }
}
