//! The formula tree: atoms, Boolean connectives and bounded temporal operators.
//!
//! Bounds are integers or symbolic names (the paper's PSTL parameters, Sec. 3.2 and 4.2), bound
//! to values through [`Formula::bind`]. The canonical text ([`std::fmt::Display`]) keeps symbols
//! as names and parses back to an equal formula given the same parameters.

use std::collections::BTreeMap;
use std::fmt;

use crate::error::{Error, Result};

/// The deepest operator nesting a formula may have (an atom is depth 0, `NOT a` depth 1).
///
/// Every walk over a formula tree (parsing, compilation, the canonical text, the Python tree
/// tuples) recurses once per level, so this bounds their stack use; real specifications nest
/// fewer than ten levels. The parser refuses deeper text with a parse error, and
/// [`Formula::new`] refuses deeper trees built in code.
pub const MAX_DEPTH: usize = 256;

/// One end of a temporal interval.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Bound {
    /// A numeric literal written in the formula.
    Lit(u64),
    /// A symbolic parameter, with its value once bound.
    Sym {
        /// The symbol as written.
        name: String,
        /// Its value, if bound.
        value: Option<u64>,
    },
}

impl Bound {
    /// The numeric value, if known.
    pub fn value(&self) -> Option<u64> {
        match self {
            Bound::Lit(v) => Some(*v),
            Bound::Sym { value, .. } => *value,
        }
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Bound::Lit(v) => write!(f, "{v}"),
            Bound::Sym { name, .. } => f.write_str(name),
        }
    }
}

/// The two bounded temporal operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TemporalOp {
    /// `F_[a,b]`, eventually: a maximum over the window.
    Eventually,
    /// `G_[a,b]`, always: a minimum over the window.
    Always,
}

impl TemporalOp {
    fn symbol(self) -> &'static str {
        match self {
            TemporalOp::Eventually => "F",
            TemporalOp::Always => "G",
        }
    }
}

/// A node of the formula tree.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Node {
    /// An atomic predicate `Name(arg, ...)`; its robustness is its margin column.
    Pred {
        /// Predicate name.
        name: String,
        /// Arguments (identifiers or integers), possibly empty.
        args: Vec<String>,
    },
    /// Negation.
    Not(Box<Node>),
    /// An n-ary conjunction, one reduction over all operands.
    And(Vec<Node>),
    /// An n-ary disjunction, one reduction over all operands.
    Or(Vec<Node>),
    /// `lhs -> rhs`, i.e. `max(-lhs, rhs)`.
    Implies(Box<Node>, Box<Node>),
    /// `F_[lo,hi] child` or `G_[lo,hi] child`.
    Temporal {
        /// Which operator.
        op: TemporalOp,
        /// Lower bound of the interval.
        lo: Bound,
        /// Upper bound of the interval.
        hi: Bound,
        /// Operand.
        child: Box<Node>,
    },
}

impl Node {
    /// The canonical text of an atom, `Name` or `Name(a,b)`: the column name of its margin.
    pub fn atom_text(name: &str, args: &[String]) -> String {
        if args.is_empty() {
            name.to_string()
        } else {
            format!("{name}({})", args.join(","))
        }
    }

    fn is_compound(&self) -> bool {
        matches!(self, Node::And(_) | Node::Or(_) | Node::Implies(..))
    }

    /// The operator depth (an atom is 0), computed without recursion; counting stops as soon as
    /// it exceeds `cap`, so an over-deep tree costs no more than `cap` levels to refuse.
    fn depth_capped(&self, cap: usize) -> usize {
        let mut deepest = 0;
        let mut todo = vec![(self, 0usize)];
        while let Some((node, depth)) = todo.pop() {
            deepest = deepest.max(depth);
            if deepest > cap {
                break;
            }
            match node {
                Node::Pred { .. } => {}
                Node::Not(c) | Node::Temporal { child: c, .. } => todo.push((c, depth + 1)),
                Node::And(cs) | Node::Or(cs) => todo.extend(cs.iter().map(|c| (c, depth + 1))),
                Node::Implies(l, r) => todo.extend([(&**l, depth + 1), (&**r, depth + 1)]),
            }
        }
        deepest
    }

    fn visit<'a>(&'a self, out: &mut impl FnMut(&'a Node)) {
        out(self);
        match self {
            Node::Pred { .. } => {}
            Node::Not(c) | Node::Temporal { child: c, .. } => c.visit(out),
            Node::And(cs) | Node::Or(cs) => cs.iter().for_each(|c| c.visit(out)),
            Node::Implies(l, r) => {
                l.visit(out);
                r.visit(out);
            }
        }
    }

    /// The number of future steps this node needs beyond the current one:
    /// `span(F_[a,b] g) = b + span(g)`, Boolean nodes take the maximum of their operands.
    pub fn span(&self) -> Result<u64> {
        Ok(match self {
            Node::Pred { .. } => 0,
            Node::Not(c) => c.span()?,
            Node::And(cs) | Node::Or(cs) => {
                let mut m = 0;
                for c in cs {
                    m = m.max(c.span()?);
                }
                m
            }
            Node::Implies(l, r) => l.span()?.max(r.span()?),
            Node::Temporal { hi, child, .. } => {
                let b = hi.value().ok_or_else(|| self.unbound(hi))?;
                b.saturating_add(child.span()?)
            }
        })
    }

    pub(crate) fn unbound(&self, bound: &Bound) -> Error {
        Error::UnboundParameter {
            name: bound.to_string(),
            context: self.to_string(),
        }
    }

    fn map_bounds(&self, f: &impl Fn(&Bound) -> Bound) -> Node {
        match self {
            Node::Pred { .. } => self.clone(),
            Node::Not(c) => Node::Not(Box::new(c.map_bounds(f))),
            Node::And(cs) => Node::And(cs.iter().map(|c| c.map_bounds(f)).collect()),
            Node::Or(cs) => Node::Or(cs.iter().map(|c| c.map_bounds(f)).collect()),
            Node::Implies(l, r) => Node::Implies(Box::new(l.map_bounds(f)), Box::new(r.map_bounds(f))),
            Node::Temporal { op, lo, hi, child } => Node::Temporal {
                op: *op,
                lo: f(lo),
                hi: f(hi),
                child: Box::new(child.map_bounds(f)),
            },
        }
    }

    /// Checks that no interval is reversed once both of its bounds are known.
    pub(crate) fn check_intervals(&self) -> Result<()> {
        let mut err = None;
        self.visit(&mut |n| {
            if let Node::Temporal { lo, hi, .. } = n {
                if let (Some(a), Some(b)) = (lo.value(), hi.value()) {
                    if a > b && err.is_none() {
                        err = Some(Error::ReversedInterval {
                            lo: a,
                            hi: b,
                            context: n.to_string(),
                        });
                    }
                }
            }
        });
        err.map_or(Ok(()), Err)
    }
}

impl fmt::Display for Node {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let operand = |f: &mut fmt::Formatter<'_>, c: &Node| {
            if c.is_compound() {
                write!(f, "({c})")
            } else {
                write!(f, "{c}")
            }
        };
        let join = |f: &mut fmt::Formatter<'_>, cs: &[Node], sep: &str| {
            for (i, c) in cs.iter().enumerate() {
                if i > 0 {
                    f.write_str(sep)?;
                }
                operand(f, c)?;
            }
            Ok(())
        };
        match self {
            Node::Pred { name, args } => f.write_str(&Node::atom_text(name, args)),
            Node::Not(c) => {
                f.write_str("NOT ")?;
                operand(f, c)
            }
            Node::And(cs) => join(f, cs, " AND "),
            Node::Or(cs) => join(f, cs, " OR "),
            Node::Implies(l, r) => {
                operand(f, l)?;
                f.write_str(" -> ")?;
                operand(f, r)
            }
            Node::Temporal { op, lo, hi, child } => {
                write!(f, "{}_[{lo},{hi}]({child})", op.symbol())
            }
        }
    }
}

/// A parsed formula: a tree whose symbolic bounds may or may not be bound yet.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Formula {
    root: Node,
}

impl Formula {
    /// Wraps a tree, checking that it nests at most [`MAX_DEPTH`] operators deep and that every
    /// interval with known bounds is ordered.
    pub fn new(root: Node) -> Result<Self> {
        if root.depth_capped(MAX_DEPTH) > MAX_DEPTH {
            return Err(Error::TooDeep { limit: MAX_DEPTH });
        }
        root.check_intervals()?;
        Ok(Formula { root })
    }

    /// Parses formula text (see [`crate::parser`]) and binds `params`.
    pub fn parse(text: &str, params: &BTreeMap<String, u64>) -> Result<Self> {
        Formula::new(crate::parser::parse(text)?)?.bind(params)
    }

    /// The tree.
    pub fn root(&self) -> &Node {
        &self.root
    }

    /// Binds (or rebinds) the named symbols; symbols not named keep their value.
    pub fn bind(&self, params: &BTreeMap<String, u64>) -> Result<Self> {
        let root = self.root.map_bounds(&|b| match b {
            Bound::Sym { name, value } => Bound::Sym {
                name: name.clone(),
                value: params.get(name).copied().or(*value),
            },
            Bound::Lit(_) => b.clone(),
        });
        Formula::new(root)
    }

    /// See [`Node::span`].
    pub fn span(&self) -> Result<u64> {
        self.root.span()
    }

    /// Distinct atoms as canonical text, in order of first appearance.
    pub fn predicates(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        self.root.visit(&mut |n| {
            if let Node::Pred { name, args } = n {
                let t = Node::atom_text(name, args);
                if !out.contains(&t) {
                    out.push(t);
                }
            }
        });
        out
    }

    /// Symbolic bound names in order of first appearance.
    pub fn symbols(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        self.root.visit(&mut |n| {
            if let Node::Temporal { lo, hi, .. } = n {
                for b in [lo, hi] {
                    if let Bound::Sym { name, .. } = b {
                        if !out.contains(name) {
                            out.push(name.clone());
                        }
                    }
                }
            }
        });
        out
    }

    /// The values bound to symbols so far.
    pub fn params(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        self.root.visit(&mut |n| {
            if let Node::Temporal { lo, hi, .. } = n {
                for b in [lo, hi] {
                    if let Bound::Sym { name, value: Some(v) } = b {
                        out.insert(name.clone(), *v);
                    }
                }
            }
        });
        out
    }

    /// Fails with [`Error::UnboundParameter`] naming the first symbol without a value.
    pub fn require_bound(&self) -> Result<()> {
        let mut err = None;
        self.root.visit(&mut |n| {
            if let Node::Temporal { lo, hi, .. } = n {
                for b in [lo, hi] {
                    if b.value().is_none() && err.is_none() {
                        err = Some(n.unbound(b));
                    }
                }
            }
        });
        err.map_or(Ok(()), Err)
    }
}

impl fmt::Display for Formula {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.root.fmt(f)
    }
}
