//! Parser for the textual PSTL grammar of the paper (Sec. 4.2), extended
//! with `OR`, `NOT` and parentheses:
//!
//! ```text
//! formula := or ( "->" formula )?              right-associative, lowest precedence
//! or      := and ( "OR" and )*                 one n-ary disjunction per chain
//! and     := unary ( "AND" unary )*            one n-ary conjunction per chain
//! unary   := "NOT" unary | ("F_"|"G_") "[" bound "," bound "]" unary | "(" formula ")" | atom
//! atom    := IDENT ( "(" arg ( "," arg )* ")" )?
//! bound   := INT | IDENT                       a symbolic bound is bound later through params
//! arg     := IDENT | INT
//! ```
//!
//! `∧`, `∨`, `¬` and `→` are accepted as spellings of `AND`, `OR`, `NOT` and `->`; `F[a,b]` of
//! `F_[a,b]`. Errors give the 0-based character position and the offending token.
//!
//! The parser keeps its own stack of open parentheses and prefix operators, so no text nests the
//! call stack, however deep. The tree it returns nests at most [`MAX_DEPTH`] operators (an atom
//! is depth 0, `NOT a` depth 1, `a AND (b OR c)` depth 2), which bounds every recursive walk
//! over it (compilation, the canonical text, the Python tree tuples and the Python walks over
//! them); deeper text is a parse error at the operator that crosses the limit. Parentheses add
//! no depth.

use crate::error::{Error, Result};
use crate::formula::{Bound, Node, TemporalOp, MAX_DEPTH};

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Int(String),
    LParen,
    RParen,
    LBracket,
    RBracket,
    Comma,
    Arrow,
    And,
    Or,
    Not,
    End,
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    pos: usize,
    text: String,
}

fn lex(text: &str) -> Result<Vec<Token>> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let start = i;
        let single = |tok: Tok| Token {
            tok,
            pos: start,
            text: c.to_string(),
        };
        match c {
            c if c.is_whitespace() => {
                i += 1;
                continue;
            }
            '(' => out.push(single(Tok::LParen)),
            ')' => out.push(single(Tok::RParen)),
            '[' => out.push(single(Tok::LBracket)),
            ']' => out.push(single(Tok::RBracket)),
            ',' => out.push(single(Tok::Comma)),
            '∧' => out.push(single(Tok::And)),
            '∨' => out.push(single(Tok::Or)),
            '¬' => out.push(single(Tok::Not)),
            '→' => out.push(single(Tok::Arrow)),
            '-' if chars.get(i + 1) == Some(&'>') => {
                out.push(Token {
                    tok: Tok::Arrow,
                    pos: start,
                    text: "->".into(),
                });
                i += 2;
                continue;
            }
            c if c.is_ascii_digit() => {
                while i < chars.len() && chars[i].is_ascii_digit() {
                    i += 1;
                }
                let s: String = chars[start..i].iter().collect();
                out.push(Token {
                    tok: Tok::Int(s.clone()),
                    pos: start,
                    text: s,
                });
                continue;
            }
            c if c.is_ascii_alphabetic() || c == '_' => {
                while i < chars.len() && (chars[i].is_ascii_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                let s: String = chars[start..i].iter().collect();
                let tok = match s.as_str() {
                    "AND" => Tok::And,
                    "OR" => Tok::Or,
                    "NOT" => Tok::Not,
                    _ => Tok::Ident(s.clone()),
                };
                out.push(Token {
                    tok,
                    pos: start,
                    text: s,
                });
                continue;
            }
            other => {
                return Err(Error::Parse {
                    position: start,
                    token: other.to_string(),
                    message: if other == '-' {
                        "unexpected '-': bounds and arguments are non-negative integers".into()
                    } else {
                        "unexpected character".into()
                    },
                })
            }
        }
        i += 1;
    }
    out.push(Token {
        tok: Tok::End,
        pos: chars.len(),
        text: String::new(),
    });
    Ok(out)
}

/// A parsed subtree with its operator depth (0 for an atom).
struct Sub {
    node: Node,
    depth: usize,
}

/// A prefix operator waiting for its operand.
enum Prefix {
    Not(Token),
    Temporal {
        op: TemporalOp,
        lo: Bound,
        hi: Bound,
        at: Token,
    },
}

/// One `formula` of the grammar being read: the premises of `->` read so far (each with its
/// arrow), the finished disjuncts of the current premise and the conjuncts of the current
/// disjunct, each chain with its first operator token.
#[derive(Default)]
struct Level {
    /// The `(` that opened it; `None` for the whole text.
    paren: Option<Token>,
    premises: Vec<(Sub, Token)>,
    disjuncts: Vec<Sub>,
    or_at: Option<Token>,
    conjuncts: Vec<Sub>,
    and_at: Option<Token>,
}

/// What the parser is inside of: an open formula level or a prefix operator.
enum Frame {
    Level(Level),
    Prefix(Prefix),
}

struct Parser {
    toks: Vec<Token>,
    i: usize,
}

impl Parser {
    fn peek(&self) -> &Token {
        &self.toks[self.i.min(self.toks.len() - 1)]
    }

    fn peek2(&self) -> &Token {
        &self.toks[(self.i + 1).min(self.toks.len() - 1)]
    }

    fn next(&mut self) -> Token {
        let t = self.peek().clone();
        if self.i < self.toks.len() - 1 {
            self.i += 1;
        }
        t
    }

    fn error(&self, tok: &Token, message: impl Into<String>) -> Error {
        Error::Parse {
            position: tok.pos,
            token: tok.text.clone(),
            message: message.into(),
        }
    }

    fn expect(&mut self, want: &Tok, what: &str) -> Result<Token> {
        let t = self.next();
        if &t.tok == want {
            Ok(t)
        } else {
            Err(self.error(&t, format!("expected {what}")))
        }
    }

    /// A node over operands of the given depths, refused at `at` past [`MAX_DEPTH`].
    fn node(&self, at: &Token, node: Node, operands: impl IntoIterator<Item = usize>) -> Result<Sub> {
        let depth = operands.into_iter().max().unwrap_or(0) + 1;
        if depth > MAX_DEPTH {
            return Err(self.error(
                at,
                format!("the formula nests deeper than {MAX_DEPTH} operators, the parser's nesting limit"),
            ));
        }
        Ok(Sub { node, depth })
    }

    /// One n-ary chain: its only item, or `make(items)` built at its first operator.
    fn chain(&self, items: Vec<Sub>, at: Option<Token>, make: fn(Vec<Node>) -> Node) -> Result<Sub> {
        match (items.len(), at) {
            (1, _) | (_, None) => items
                .into_iter()
                .next()
                .ok_or_else(|| self.error(self.peek(), "expected an operand")),
            (_, Some(at)) => {
                let depths: Vec<usize> = items.iter().map(|s| s.depth).collect();
                self.node(&at, make(items.into_iter().map(|s| s.node).collect()), depths)
            }
        }
    }

    /// Ends the current conjunction of `level`, making it a disjunct.
    fn end_conjunction(&self, level: &mut Level) -> Result<()> {
        let conjunction = self.chain(std::mem::take(&mut level.conjuncts), level.and_at.take(), Node::And)?;
        level.disjuncts.push(conjunction);
        Ok(())
    }

    /// Ends the current disjunction of `level` and returns it.
    fn end_disjunction(&self, level: &mut Level) -> Result<Sub> {
        self.end_conjunction(level)?;
        self.chain(std::mem::take(&mut level.disjuncts), level.or_at.take(), Node::Or)
    }

    /// Ends `level`: `->` is right-associative, so the premises fold from the right.
    fn end_level(&self, mut level: Level) -> Result<Sub> {
        let mut acc = self.end_disjunction(&mut level)?;
        while let Some((premise, arrow)) = level.premises.pop() {
            let depths = [premise.depth, acc.depth];
            acc = self.node(
                &arrow,
                Node::Implies(Box::new(premise.node), Box::new(acc.node)),
                depths,
            )?;
        }
        Ok(acc)
    }

    fn apply(&self, prefix: Prefix, operand: Sub) -> Result<Sub> {
        let depth = [operand.depth];
        match prefix {
            Prefix::Not(at) => self.node(&at, Node::Not(Box::new(operand.node)), depth),
            Prefix::Temporal { op, lo, hi, at } => {
                let child = Box::new(operand.node);
                self.node(&at, Node::Temporal { op, lo, hi, child }, depth)
            }
        }
    }

    fn temporal_op(&self) -> Option<TemporalOp> {
        match (&self.peek().tok, &self.peek2().tok) {
            (Tok::Ident(s), Tok::LBracket) => match s.as_str() {
                "F" | "F_" => Some(TemporalOp::Eventually),
                "G" | "G_" => Some(TemporalOp::Always),
                _ => None,
            },
            _ => None,
        }
    }

    /// Reads prefix operators and opening parentheses onto `stack` up to the next atom.
    fn operand(&mut self, stack: &mut Vec<Frame>) -> Result<Sub> {
        loop {
            if self.peek().tok == Tok::Not {
                stack.push(Frame::Prefix(Prefix::Not(self.next())));
                continue;
            }
            if let Some(op) = self.temporal_op() {
                let at = self.next();
                self.next();
                let lo = self.bound()?;
                self.expect(&Tok::Comma, "',' between the interval bounds")?;
                let hi = self.bound()?;
                self.expect(&Tok::RBracket, "']' closing the interval")?;
                stack.push(Frame::Prefix(Prefix::Temporal { op, lo, hi, at }));
                continue;
            }
            let t = self.next();
            return match t.tok {
                Tok::LParen => {
                    stack.push(Frame::Level(Level {
                        paren: Some(t),
                        ..Level::default()
                    }));
                    continue;
                }
                Tok::Ident(name) => {
                    let args = self.atom_args()?;
                    Ok(Sub {
                        node: Node::Pred { name, args },
                        depth: 0,
                    })
                }
                Tok::End => Err(self.error(&t, "unexpected end of formula")),
                _ => Err(self.error(&t, "expected a predicate, 'NOT', 'F_[..]', 'G_[..]' or '('")),
            };
        }
    }

    /// The argument list of an atom, if one follows.
    fn atom_args(&mut self) -> Result<Vec<String>> {
        let mut args = Vec::new();
        if self.peek().tok != Tok::LParen {
            return Ok(args);
        }
        self.next();
        loop {
            let a = self.next();
            match a.tok {
                Tok::Ident(s) | Tok::Int(s) => args.push(s),
                _ => return Err(self.error(&a, "expected a predicate argument")),
            }
            let sep = self.next();
            match sep.tok {
                Tok::Comma => continue,
                Tok::RParen => return Ok(args),
                _ => return Err(self.error(&sep, "expected ',' or ')' in the argument list")),
            }
        }
    }

    /// The whole formula, read with an explicit stack of open levels and prefix operators so
    /// that no input nests the call stack.
    fn formula(&mut self) -> Result<Sub> {
        let mut stack = vec![Frame::Level(Level::default())];
        loop {
            let mut operand = self.operand(&mut stack)?;
            // Apply finished prefix operators and close finished levels until an infix
            // operator asks for the next operand.
            loop {
                match stack.pop() {
                    Some(Frame::Prefix(prefix)) => operand = self.apply(prefix, operand)?,
                    Some(Frame::Level(mut level)) => {
                        level.conjuncts.push(operand);
                        match self.peek().tok {
                            Tok::And => {
                                let t = self.next();
                                level.and_at.get_or_insert(t);
                            }
                            Tok::Or => {
                                let t = self.next();
                                self.end_conjunction(&mut level)?;
                                level.or_at.get_or_insert(t);
                            }
                            Tok::Arrow => {
                                let t = self.next();
                                let premise = self.end_disjunction(&mut level)?;
                                level.premises.push((premise, t));
                            }
                            _ => {
                                let opened = level.paren.is_some();
                                operand = self.end_level(level)?;
                                if !opened {
                                    return Ok(operand);
                                }
                                self.expect(&Tok::RParen, "')'")?;
                                continue;
                            }
                        }
                        stack.push(Frame::Level(level));
                        break;
                    }
                    None => unreachable!("the whole text is an open level until it ends"),
                }
            }
        }
    }

    fn bound(&mut self) -> Result<Bound> {
        let t = self.next();
        match &t.tok {
            Tok::Int(s) => s
                .parse::<u64>()
                .map(Bound::Lit)
                .map_err(|_| self.error(&t, "interval bound out of range")),
            Tok::Ident(s) => Ok(Bound::Sym {
                name: s.clone(),
                value: None,
            }),
            _ => Err(self.error(&t, "expected an integer or a symbolic interval bound")),
        }
    }
}

/// Parses formula text into a tree with unbound symbols.
pub fn parse(text: &str) -> Result<Node> {
    let toks = lex(text)?;
    let mut p = Parser { toks, i: 0 };
    let parsed = p.formula()?;
    let t = p.peek().clone();
    if t.tok != Tok::End {
        return Err(p.error(&t, "unexpected token after the end of the formula"));
    }
    Ok(parsed.node)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formula::{Formula, MAX_DEPTH};
    use std::collections::BTreeMap;

    fn roundtrip(s: &str) -> String {
        let f = Formula::parse(s, &BTreeMap::new()).expect("parses");
        let text = f.to_string();
        let g = Formula::parse(&text, &BTreeMap::new()).expect("canonical text parses");
        assert_eq!(f, g, "{s} -> {text}");
        text
    }

    #[test]
    fn canonical_text() {
        assert_eq!(
            roundtrip("F_[0,H](Near(effector,object) AND F_[0,h](Engaged(effector, object)))"),
            "F_[0,H](Near(effector,object) AND F_[0,h](Engaged(effector,object)))"
        );
        assert_eq!(roundtrip("a AND b OR c -> d"), "((a AND b) OR c) -> d");
        assert_eq!(roundtrip("a -> b -> c"), "a -> (b -> c)");
        assert_eq!(roundtrip("(a -> b) -> c"), "(a -> b) -> c");
        assert_eq!(roundtrip("a AND (b AND c)"), "a AND (b AND c)");
        assert_eq!(roundtrip("NOT F[1,2] a ∧ ¬(b ∨ c)"), "NOT F_[1,2](a) AND NOT (b OR c)");
        assert_eq!(
            roundtrip("G_[0,H](Support_count_at_least(2))"),
            "G_[0,H](Support_count_at_least(2))"
        );
    }

    #[test]
    fn errors_name_position_and_token() {
        let e = parse("F_[0,H](a AND ").unwrap_err();
        assert!(matches!(e, Error::Parse { position: 14, .. }), "{e:?}");
        let e = parse("F_[0,H)(a)").unwrap_err();
        assert!(
            matches!(&e, Error::Parse { position: 6, token, .. } if token == ")"),
            "{e:?}"
        );
        let e = parse("a b").unwrap_err();
        assert!(
            matches!(&e, Error::Parse { position: 2, token, .. } if token == "b"),
            "{e:?}"
        );
        let e = parse("F_[-1,2](a)").unwrap_err();
        assert!(matches!(&e, Error::Parse { position: 3, .. }), "{e:?}");
        assert!(parse("").is_err());
        assert!(parse("(a").is_err());
        assert!(parse("a)").is_err());
        assert!(parse("Near()").is_err());
        assert!(parse("a $ b").is_err());
        let e = Formula::parse("F_[5,2](a)", &BTreeMap::new()).unwrap_err();
        assert!(matches!(e, Error::ReversedInterval { lo: 5, hi: 2, .. }));
    }

    /// Texts nesting `n` operators in each of the ways the grammar allows.
    fn nested_texts(n: usize) -> Vec<String> {
        vec![
            format!("{}a", "NOT ".repeat(n)),
            format!("{}a{}", "F_[0,1](".repeat(n), ")".repeat(n)),
            format!("{}a", "G_[0,1] ".repeat(n)),
            format!("{}a", "a -> ".repeat(n)),
            format!("{}a{}", "a AND (".repeat(n), ")".repeat(n)),
            format!("{}a{}", "(a OR NOT ".repeat(n.div_ceil(2)), ")".repeat(n.div_ceil(2))),
            format!("{}a{}", "((((b ∨ ".repeat(n), "))))".repeat(n)),
        ]
    }

    fn limit_error(text: &str) -> (usize, String) {
        match parse(text) {
            Err(Error::Parse {
                position,
                token,
                message,
            }) => {
                assert!(message.contains(&format!("{MAX_DEPTH} operators")), "{message}");
                (position, token)
            }
            other => panic!(
                "{} chars: expected the nesting-limit error, got {:?}",
                text.len(),
                other.map(|n| n.to_string())
            ),
        }
    }

    #[test]
    fn nesting_up_to_the_limit_parses_compiles_and_prints() {
        let params = BTreeMap::new();
        for text in nested_texts(MAX_DEPTH) {
            let f = Formula::parse(&text, &params).unwrap_or_else(|e| panic!("{e}"));
            let printed = f.to_string();
            assert_eq!(Formula::parse(&printed, &params).as_ref(), Ok(&f));
            let cols = f.predicates();
            crate::program::Program::compile(std::slice::from_ref(&f), &cols).expect("compiles");
            assert!(f.span().is_ok());
        }
    }

    #[test]
    fn nesting_past_the_limit_is_a_parse_error_at_the_crossing_operator() {
        for text in nested_texts(MAX_DEPTH + 1) {
            limit_error(&text);
        }
        // The outermost of MAX_DEPTH + 1 `NOT`s is the one past the limit.
        assert_eq!(
            limit_error(&format!("{}a", "NOT ".repeat(MAX_DEPTH + 1))),
            (0, "NOT".into())
        );
        let text = format!("b AND {}a", "NOT ".repeat(MAX_DEPTH));
        assert_eq!(limit_error(&text), (2, "AND".into()));
        // Three operators per repetition: the outermost OR is the 257th level.
        let text = format!("{}a{}", "a AND (b OR (c -> (".repeat(86), ")))".repeat(86));
        assert_eq!(limit_error(&text).1, "OR");
        let text = format!("{}a{}", "a AND (b OR (c -> (".repeat(85), ")))".repeat(85));
        assert!(parse(&text).is_ok());
    }

    #[test]
    fn inputs_that_used_to_overflow_the_stack_are_refused() {
        let texts = [
            format!("{}a", "NOT ".repeat(20_000)),
            format!("{}a{}", "F_[0,1](".repeat(5_000), ")".repeat(5_000)),
            format!("{}a", "G_[0,1] ".repeat(5_000)),
            format!("{}a", "a -> ".repeat(100_000)),
        ];
        for text in &texts {
            limit_error(text);
        }
    }

    #[test]
    fn parentheses_nest_without_limit() {
        let text = format!("{}a{}", "(".repeat(100_000), ")".repeat(100_000));
        assert_eq!(
            parse(&text),
            Ok(Node::Pred {
                name: "a".into(),
                args: vec![]
            })
        );
        let e = parse(&format!("{}a{}", "(".repeat(100_000), ")".repeat(99_999))).unwrap_err();
        assert!(matches!(&e, Error::Parse { position: 200_000, .. }), "{e:?}");
    }

    #[test]
    fn trees_built_in_code_are_held_to_the_same_limit() {
        let mut node = Node::Pred {
            name: "a".into(),
            args: vec![],
        };
        for _ in 0..MAX_DEPTH {
            node = Node::Not(Box::new(node));
        }
        assert!(Formula::new(node.clone()).is_ok());
        let deeper = Node::And(vec![
            Node::Pred {
                name: "b".into(),
                args: vec![],
            },
            node,
        ]);
        assert_eq!(Formula::new(deeper), Err(Error::TooDeep { limit: MAX_DEPTH }));
    }
}
