//! Recursive-descent parser for the textual PSTL grammar of the paper (Sec. 4.2), extended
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

use crate::error::{Error, Result};
use crate::formula::{Bound, Node, TemporalOp};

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

    fn formula(&mut self) -> Result<Node> {
        let lhs = self.or()?;
        if self.peek().tok == Tok::Arrow {
            self.next();
            let rhs = self.formula()?;
            return Ok(Node::Implies(Box::new(lhs), Box::new(rhs)));
        }
        Ok(lhs)
    }

    fn or(&mut self) -> Result<Node> {
        let mut items = vec![self.and()?];
        while self.peek().tok == Tok::Or {
            self.next();
            items.push(self.and()?);
        }
        Ok(if items.len() == 1 { items.remove(0) } else { Node::Or(items) })
    }

    fn and(&mut self) -> Result<Node> {
        let mut items = vec![self.unary()?];
        while self.peek().tok == Tok::And {
            self.next();
            items.push(self.unary()?);
        }
        Ok(if items.len() == 1 { items.remove(0) } else { Node::And(items) })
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

    fn unary(&mut self) -> Result<Node> {
        if self.peek().tok == Tok::Not {
            self.next();
            return Ok(Node::Not(Box::new(self.unary()?)));
        }
        if let Some(op) = self.temporal_op() {
            self.next();
            self.next();
            let lo = self.bound()?;
            self.expect(&Tok::Comma, "',' between the interval bounds")?;
            let hi = self.bound()?;
            self.expect(&Tok::RBracket, "']' closing the interval")?;
            let child = self.unary()?;
            return Ok(Node::Temporal {
                op,
                lo,
                hi,
                child: Box::new(child),
            });
        }
        let t = self.next();
        match t.tok {
            Tok::LParen => {
                let inner = self.formula()?;
                self.expect(&Tok::RParen, "')'")?;
                Ok(inner)
            }
            Tok::Ident(name) => {
                let mut args = Vec::new();
                if self.peek().tok == Tok::LParen {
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
                            Tok::RParen => break,
                            _ => return Err(self.error(&sep, "expected ',' or ')' in the argument list")),
                        }
                    }
                }
                Ok(Node::Pred { name, args })
            }
            Tok::End => Err(self.error(&t, "unexpected end of formula")),
            _ => Err(self.error(&t, "expected a predicate, 'NOT', 'F_[..]', 'G_[..]' or '('")),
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
    let node = p.formula()?;
    let t = p.peek().clone();
    if t.tok != Tok::End {
        return Err(p.error(&t, "unexpected token after the end of the formula"));
    }
    Ok(node)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formula::Formula;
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
        assert_eq!(roundtrip("G_[0,H](Support_count_at_least(2))"), "G_[0,H](Support_count_at_least(2))");
    }

    #[test]
    fn errors_name_position_and_token() {
        let e = parse("F_[0,H](a AND ").unwrap_err();
        assert!(matches!(e, Error::Parse { position: 14, .. }), "{e:?}");
        let e = parse("F_[0,H)(a)").unwrap_err();
        assert!(matches!(&e, Error::Parse { position: 6, token, .. } if token == ")"), "{e:?}");
        let e = parse("a b").unwrap_err();
        assert!(matches!(&e, Error::Parse { position: 2, token, .. } if token == "b"), "{e:?}");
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
}
