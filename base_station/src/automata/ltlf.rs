//! The task language of temporal logic: LTL over finite runs (LTLf, De
//! Giacomo and Vardi), in the syntax `ltlf2dfa` reads, over the mission's
//! requests.
//!
//! ```text
//! &str --lex/parse--> formula --translate--> Ast (Any, Not, And, Next, Until)
//! ```
//!
//! A formula holds of a word of requests (a team's run, one request served
//! at each step), evaluated at its first position; a proposition `L1` holds
//! at a position when that position serves `L1`. The formula becomes an
//! expression of the one engine ([`Ast`] with its logic operators): a
//! proposition is `L1 Σ*`, `!`, `&&`, `||` are complement, intersection and
//! union, and `X`, `U` are [`NodeKind::Next`] and [`NodeKind::Until`] on
//! suffixes; everything else is derived:
//!
//! ```text
//! WX f = !X !f      F f = true U f      G f = !F !f      last = !X true
//! f R g = !(!f U !g)      f W g = g R (g || f)      f -> g = !f || g
//! ```
//!
//! Runs are never empty, so the task's expression is the formula's
//! intersected with `!()`. The derivatives of that expression are the
//! formula's progression ([`crate::automata::derive`]); its automaton is
//! built on demand like a regular expression's.
//!
//! Precedence, loosest first, as in `ltlf2dfa`: `<->`, `->`, `||`, `&&`,
//! `U` and `W`, `R`, then the unary `!`, `X`, `WX`, `F`, `G`. Binary
//! temporal operators and `->` group to the right; the others to the left.

use std::ops::Range;

use super::alphabet::{Alphabet, is_name_char};
use super::ids::Symbol;
use super::regex::{Ast, AstBuilder, NodeId, NodeKind};

/// How deep a formula may nest (parentheses and operators): the parser and
/// the derivatives recurse on it.
pub const MAX_NESTING: usize = 256;

/// A syntax error in a formula, with the byte range of the offending text.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct FormulaError {
    /// What went wrong.
    pub message: String,
    /// The offending text.
    pub span: Range<usize>,
    /// A short label for the caret.
    pub label: &'static str,
    /// Advice, when there is some.
    pub help: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tok {
    Name(Symbol),
    True,
    False,
    Last,
    Not,
    And,
    Or,
    Implies,
    Iff,
    Next,
    WeakNext,
    Eventually,
    Always,
    Until,
    Release,
    WeakUntil,
    Open,
    Close,
}

impl Tok {
    fn text(self) -> &'static str {
        match self {
            Tok::Name(_) => "a request",
            Tok::True => "true",
            Tok::False => "false",
            Tok::Last => "last",
            Tok::Not => "!",
            Tok::And => "&&",
            Tok::Or => "||",
            Tok::Implies => "->",
            Tok::Iff => "<->",
            Tok::Next => "X",
            Tok::WeakNext => "WX",
            Tok::Eventually => "F",
            Tok::Always => "G",
            Tok::Until => "U",
            Tok::Release => "R",
            Tok::WeakUntil => "W",
            Tok::Open => "(",
            Tok::Close => ")",
        }
    }
}

const OPERATORS: &str = "operators are `!`, `&&`, `||`, `->`, `<->`, `X`, `WX`, `F`, `G`, `U`, \
                         `R`, `W`, `true`, `false`, `last` and parentheses";

fn keyword(word: &str) -> Option<Tok> {
    Some(match word {
        "X" => Tok::Next,
        "WX" => Tok::WeakNext,
        "F" => Tok::Eventually,
        "G" => Tok::Always,
        "U" => Tok::Until,
        "R" => Tok::Release,
        "W" => Tok::WeakUntil,
        w if w.eq_ignore_ascii_case("true") => Tok::True,
        w if w.eq_ignore_ascii_case("false") => Tok::False,
        w if w.eq_ignore_ascii_case("last") => Tok::Last,
        _ => return None,
    })
}

fn error(
    span: Range<usize>,
    message: String,
    label: &'static str,
    help: Option<String>,
) -> FormulaError {
    FormulaError { message, span, label, help }
}

/// The end of the name that starts at `i`: a run of name characters, which
/// stops before `->`.
fn name_end(src: &str, i: usize) -> usize {
    let mut end = i;
    for (k, c) in src[i..].char_indices() {
        if !is_name_char(c) || src[i + k..].starts_with("->") {
            break;
        }
        end = i + k + c.len_utf8();
    }
    end
}

fn unknown(run: &str, span: Range<usize>, alphabet: &Alphabet) -> FormulaError {
    // `FL1`: an operator glued to a request.
    let glued = ["WX", "X", "F", "G"].iter().find_map(|op| {
        run.strip_prefix(op).filter(|rest| alphabet.lookup(rest).is_some()).map(|rest| (op, rest))
    });
    let help = match glued {
        Some((op, rest)) => {
            Some(format!("write `{op} {rest}`: an operator and a request are separate words"))
        }
        None => match super::regex::parser::suggest(run, alphabet) {
            Some(s) => Some(format!("did you mean `{s}`?")),
            None => Some(
                "every name must be declared under [requests] in the mission; a request named \
                 like an operator is written in double quotes, `\"F\"`"
                    .into(),
            ),
        },
    };
    error(span, format!("unknown request `{run}`"), "not a request of the mission", help)
}

/// Splits `src` into tokens with their byte ranges.
fn lex(src: &str, alphabet: &Alphabet) -> Result<Vec<(Tok, Range<usize>)>, FormulaError> {
    let mut toks = Vec::new();
    let mut i = 0;
    while let Some(c) = src[i..].chars().next() {
        let rest = &src[i..];
        let two = [("&&", Tok::And), ("||", Tok::Or), ("->", Tok::Implies), ("=>", Tok::Implies)];
        let three = [("<->", Tok::Iff), ("<=>", Tok::Iff)];
        if c.is_whitespace() {
            i += c.len_utf8();
        } else if c == '#' {
            i += rest.find('\n').unwrap_or(rest.len());
        } else if let Some((s, t)) = three.iter().find(|(s, _)| rest.starts_with(s)) {
            toks.push((*t, i..i + s.len()));
            i += s.len();
        } else if let Some((s, t)) = two.iter().find(|(s, _)| rest.starts_with(s)) {
            toks.push((*t, i..i + s.len()));
            i += s.len();
        } else if let Some(t) = match c {
            '!' | '~' => Some(Tok::Not),
            '&' => Some(Tok::And),
            '|' => Some(Tok::Or),
            '(' => Some(Tok::Open),
            ')' => Some(Tok::Close),
            _ => None,
        } {
            toks.push((t, i..i + 1));
            i += 1;
        } else if c == '"' {
            let Some(len) = rest[1..].find('"') else {
                return Err(error(
                    i..src.len(),
                    "unclosed `\"`".into(),
                    "opened here, never closed",
                    Some("a quoted request name ends with `\"`".into()),
                ));
            };
            let name = &rest[1..1 + len];
            let span = i..i + len + 2;
            let Some(s) = alphabet.lookup(name) else { return Err(unknown(name, span, alphabet)) };
            toks.push((Tok::Name(s), span));
            i += len + 2;
        } else if is_name_char(c) {
            let end = name_end(src, i);
            let run = &src[i..end];
            let tok = match keyword(run) {
                Some(t) => t,
                None => match alphabet.lookup(run) {
                    Some(s) => Tok::Name(s),
                    None => return Err(unknown(run, i..end, alphabet)),
                },
            };
            toks.push((tok, i..end));
            i = end;
        } else {
            return Err(error(
                i..i + c.len_utf8(),
                format!("unexpected character `{c}`"),
                "unexpected character",
                Some(OPERATORS.into()),
            ));
        }
    }
    Ok(toks)
}

/// The binary operators by precedence level, loosest first, and whether
/// the level groups to the right.
const LEVELS: [(&[Tok], bool); 6] = [
    (&[Tok::Iff], false),
    (&[Tok::Implies], true),
    (&[Tok::Or], false),
    (&[Tok::And], false),
    (&[Tok::Until, Tok::WeakUntil], true),
    (&[Tok::Release], true),
];

struct Parser<'a> {
    toks: Vec<(Tok, Range<usize>)>,
    pos: usize,
    b: AstBuilder,
    src_len: usize,
    alphabet: &'a Alphabet,
}

impl Parser<'_> {
    fn peek(&self) -> Option<Tok> {
        self.toks.get(self.pos).map(|t| t.0)
    }

    fn span_here(&self) -> Range<usize> {
        self.toks.get(self.pos).map_or(self.src_len..self.src_len, |t| t.1.clone())
    }

    fn push(&mut self, kind: NodeKind, span: Range<usize>) -> NodeId {
        self.b.push(kind, span)
    }

    fn join(&self, a: NodeId, c: NodeId) -> Range<usize> {
        let (x, y) = (self.b.span(a), self.b.span(c));
        x.start.min(y.start)..x.end.max(y.end)
    }

    fn not(&mut self, a: NodeId) -> NodeId {
        let span = self.b.span(a);
        self.push(NodeKind::Not(a), span)
    }

    fn until(&mut self, a: NodeId, c: NodeId) -> NodeId {
        let span = self.join(a, c);
        self.push(NodeKind::Until([a, c]), span)
    }

    /// A copy of the subtree at `id` (the expression is a tree: an operand
    /// used twice is written twice).
    fn copy(&mut self, id: NodeId) -> NodeId {
        let mut order = Vec::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            order.push(n);
            stack.extend(self.b.kind(n).children().iter().copied());
        }
        order.sort_unstable();
        order.dedup();
        let mut new = std::collections::HashMap::new();
        for n in order {
            let kind = self.b.kind(n).clone();
            let kids: Vec<NodeId> = kind.children().iter().map(|c| new[c]).collect();
            let span = self.b.span(n);
            new.insert(n, self.push(kind.with_children(&kids), span));
        }
        new[&id]
    }

    fn binary(&mut self, op: Tok, a: NodeId, c: NodeId) -> NodeId {
        let span = self.join(a, c);
        match op {
            Tok::And => self.push(NodeKind::And(vec![a, c]), span),
            Tok::Or => self.push(NodeKind::Union(vec![a, c]), span),
            Tok::Implies => {
                let na = self.not(a);
                self.push(NodeKind::Union(vec![na, c]), span)
            }
            Tok::Iff => {
                let (a2, c2) = (self.copy(a), self.copy(c));
                let both = self.push(NodeKind::And(vec![a, c]), span.clone());
                let (na, nc) = (self.not(a2), self.not(c2));
                let neither = self.push(NodeKind::And(vec![na, nc]), span.clone());
                self.push(NodeKind::Union(vec![both, neither]), span)
            }
            Tok::Until => self.until(a, c),
            Tok::Release => {
                let (na, nc) = (self.not(a), self.not(c));
                let u = self.until(na, nc);
                self.push(NodeKind::Not(u), span)
            }
            // f W g = g R (g || f) = !(!g U !(g || f))
            _ => {
                let c2 = self.copy(c);
                let nc = self.not(c);
                let either = self.push(NodeKind::Union(vec![c2, a]), span.clone());
                let ne = self.not(either);
                let u = self.until(nc, ne);
                self.push(NodeKind::Not(u), span)
            }
        }
    }

    /// A formula whose binary operators bind at least as tightly as
    /// level `min` of [`LEVELS`] (precedence climbing: two frames per
    /// nesting, so [`MAX_NESTING`] fits any stack).
    fn formula(&mut self, min: usize, depth: usize) -> Result<NodeId, FormulaError> {
        if depth > MAX_NESTING {
            return Err(self.too_deep());
        }
        let mut lhs = self.unary(depth)?;
        // `&&` and `||` chains make one node of all their operands (the
        // product of their automata is measured across all of them).
        let mut chain: (Option<Tok>, Vec<NodeId>) = (None, Vec::new());
        while let Some(op) = self.peek().filter(|&t| is_binary(t)) {
            let (level, right) = level_of(op);
            if level < min {
                break;
            }
            self.pos += 1;
            let rhs = self.operand(op, if right { level } else { level + 1 }, depth)?;
            if matches!(op, Tok::And | Tok::Or) && chain.0 == Some(op) {
                chain.1.push(rhs);
            } else {
                lhs = self.chain(lhs, std::mem::take(&mut chain));
                if matches!(op, Tok::And | Tok::Or) {
                    chain = (Some(op), vec![rhs]);
                } else {
                    lhs = self.binary(op, lhs, rhs);
                }
            }
        }
        Ok(self.chain(lhs, chain))
    }

    /// `lhs op rest[0] op rest[1] ..` as one node.
    fn chain(&mut self, lhs: NodeId, (op, rest): (Option<Tok>, Vec<NodeId>)) -> NodeId {
        let Some(&last) = rest.last() else { return lhs };
        let span = self.join(lhs, last);
        let mut all = vec![lhs];
        all.extend(rest);
        let kind = if op == Some(Tok::And) { NodeKind::And(all) } else { NodeKind::Union(all) };
        self.push(kind, span)
    }

    /// The right operand of `op`, parsed at `level`.
    fn operand(&mut self, op: Tok, level: usize, depth: usize) -> Result<NodeId, FormulaError> {
        if matches!(self.peek(), None | Some(Tok::Close)) || self.peek().is_some_and(is_binary) {
            return Err(self.missing(op));
        }
        self.formula(level, depth + 1)
    }

    fn too_deep(&self) -> FormulaError {
        error(
            self.span_here(),
            format!("the formula nests deeper than {MAX_NESTING} levels"),
            "too deep here",
            Some("split the task into simpler conjuncts".into()),
        )
    }

    fn missing(&self, op: Tok) -> FormulaError {
        let span = self.toks[self.pos - 1].1.clone();
        error(
            span,
            format!("missing operand after `{}`", op.text()),
            "nothing on the right",
            Some("write `true` or `false` for a constant".into()),
        )
    }

    fn unary(&mut self, depth: usize) -> Result<NodeId, FormulaError> {
        let Some((tok, span)) = self.toks.get(self.pos).cloned() else {
            return Err(error(
                self.src_len..self.src_len,
                "the formula ends where an operand is expected".into(),
                "an operand is missing here",
                None,
            ));
        };
        self.pos += 1;
        let operand = |p: &mut Self| -> Result<NodeId, FormulaError> {
            if matches!(p.peek(), None | Some(Tok::Close)) || p.peek().is_some_and(is_binary) {
                return Err(p.missing(tok));
            }
            if depth > MAX_NESTING {
                return Err(p.too_deep());
            }
            p.unary(depth + 1)
        };
        let wide = |p: &Self, id: NodeId| span.start..p.b.span(id).end;
        Ok(match tok {
            Tok::Name(s) => {
                let sym = self.push(NodeKind::Symbol(s), span.clone());
                let rest = self.push(NodeKind::Any, span.clone());
                self.push(NodeKind::Concat(vec![sym, rest]), span)
            }
            Tok::True => self.push(NodeKind::Any, span),
            Tok::False => {
                let any = self.push(NodeKind::Any, span.clone());
                self.push(NodeKind::Not(any), span)
            }
            Tok::Last => {
                let any = self.push(NodeKind::Any, span.clone());
                let next = self.push(NodeKind::Next(any), span.clone());
                self.push(NodeKind::Not(next), span)
            }
            Tok::Not => {
                let a = operand(self)?;
                let s = wide(self, a);
                self.push(NodeKind::Not(a), s)
            }
            Tok::Next => {
                let a = operand(self)?;
                let s = wide(self, a);
                self.push(NodeKind::Next(a), s)
            }
            Tok::WeakNext => {
                let a = operand(self)?;
                let s = wide(self, a);
                let na = self.not(a);
                let next = self.push(NodeKind::Next(na), s.clone());
                self.push(NodeKind::Not(next), s)
            }
            Tok::Eventually => {
                let a = operand(self)?;
                let s = wide(self, a);
                let any = self.push(NodeKind::Any, span);
                self.push(NodeKind::Until([any, a]), s)
            }
            Tok::Always => {
                let a = operand(self)?;
                let s = wide(self, a);
                let any = self.push(NodeKind::Any, span);
                let na = self.not(a);
                let f = self.push(NodeKind::Until([any, na]), s.clone());
                self.push(NodeKind::Not(f), s)
            }
            Tok::Open => {
                if self.peek() == Some(Tok::Close) {
                    return Err(error(
                        span.start..self.span_here().end,
                        "empty parentheses".into(),
                        "no formula inside",
                        Some("write `true` for a formula that always holds".into()),
                    ));
                }
                let inner = self.formula(0, depth + 1)?;
                if self.peek() != Some(Tok::Close) {
                    return Err(match self.toks.get(self.pos) {
                        None => {
                            error(span, "unclosed `(`".into(), "opened here, never closed", None)
                        }
                        Some((t, s)) => self.unexpected(*t, s.clone()),
                    });
                }
                let close = self.toks[self.pos].1.clone();
                self.pos += 1;
                self.b.widen(inner, span.start..close.end);
                inner
            }
            t => return Err(self.unexpected(t, span)),
        })
    }

    fn unexpected(&self, t: Tok, span: Range<usize>) -> FormulaError {
        match t {
            Tok::Close => error(span, "unbalanced `)`".into(), "no `(` to close", None),
            t if is_binary(t) => error(
                span,
                format!("missing operand before `{}`", t.text()),
                "nothing on the left",
                Some("write `true` or `false` for a constant".into()),
            ),
            t => error(
                span,
                match t {
                    Tok::Name(s) => {
                        format!(
                            "expected an operator, found the request `{}`",
                            self.alphabet.name(s)
                        )
                    }
                    t => format!("expected an operator, found `{}`", t.text()),
                },
                "two formulas side by side",
                Some("join formulas with an operator such as `&&`, `||` or `U`".into()),
            ),
        }
    }
}

fn is_binary(t: Tok) -> bool {
    LEVELS.iter().any(|(ops, _)| ops.contains(&t))
}

/// The level of the binary operator `t` in [`LEVELS`], and whether it
/// groups to the right.
fn level_of(t: Tok) -> (usize, bool) {
    LEVELS
        .iter()
        .enumerate()
        .find(|(_, (ops, _))| ops.contains(&t))
        .map_or((0, false), |(i, (_, right))| (i, *right))
}

/// Parses the LTLf formula `src` over the requests of `alphabet` into the
/// task's expression: the formula's words, which are never empty.
///
/// # Errors
/// A syntax error, an unknown request or a formula nested deeper than
/// [`MAX_NESTING`], with the offending text's range.
pub fn parse(src: &str, alphabet: &Alphabet) -> Result<Ast, FormulaError> {
    let toks = lex(src, alphabet)?;
    if toks.is_empty() {
        return Err(error(
            0..src.len(),
            "the task is empty".into(),
            "no formula here",
            Some("write a formula over the mission's requests, e.g. `F L1 && G !H2`".into()),
        ));
    }
    let mut p = Parser { toks, pos: 0, b: AstBuilder::default(), src_len: src.len(), alphabet };
    let root = p.formula(0, 0)?;
    if let Some((t, s)) = p.toks.get(p.pos).cloned() {
        return Err(p.unexpected(t, s));
    }
    let span = p.b.span(root);
    let eps = p.push(NodeKind::Empty, span.clone());
    let nonempty = p.push(NodeKind::Not(eps), span.clone());
    let top = p.push(NodeKind::And(vec![root, nonempty]), span);
    Ok(p.b.finish(top))
}

#[cfg(test)]
mod test {
    use super::*;

    fn alpha() -> Alphabet {
        Alphabet::new(["L1", "L2", "H1", "F1", "a-b"]).unwrap()
    }

    fn err(src: &str) -> FormulaError {
        parse(src, &alpha()).unwrap_err()
    }

    #[test]
    fn errors_point_at_the_offending_text() {
        let cases: [(&str, &str, std::ops::Range<usize>); 11] = [
            ("", "the task is empty", 0..0),
            ("F L9", "unknown request `L9`", 2..4),
            ("F L1 &&", "missing operand after `&&`", 5..7),
            ("&& L1", "missing operand before `&&`", 0..2),
            ("(F L1", "unclosed `(`", 0..1),
            ("F L1)", "unbalanced `)`", 4..5),
            ("L1 L2", "expected an operator, found the request `L2`", 3..5),
            ("L1 ^ L2", "unexpected character `^`", 3..4),
            ("()", "empty parentheses", 0..2),
            ("\"L1", "unclosed `\"`", 0..3),
            ("X", "missing operand after `X`", 0..1),
        ];
        for (src, message, span) in cases {
            let e = err(src);
            assert_eq!(e.message, message, "{src:?}");
            assert_eq!(e.span, span, "{src:?}");
        }
        assert_eq!(
            err("FL1").help.as_deref(),
            Some("write `F L1`: an operator and a request are separate words")
        );
        assert_eq!(err("G L3").help.as_deref(), Some("did you mean `L1`?"));
    }

    #[test]
    fn names_that_clash_with_operators_are_quoted_and_names_keep_their_characters() {
        assert!(parse("F \"F1\" && a-b -> L1", &alpha()).is_ok());
        // `F1` is a declared request, not `F` and `1`.
        assert!(parse("F1", &alpha()).is_ok());
        // `a-b->L1`: the name stops before `->`.
        assert!(parse("a-b->L1", &alpha()).is_ok());
    }

    #[test]
    fn nesting_is_bounded_not_a_stack_overflow() {
        let deep = format!("{}L1{}", "(".repeat(100_000), ")".repeat(100_000));
        assert!(err(&deep).message.contains("nests deeper"));
        let deep = format!("{}L1", "X ".repeat(100_000));
        assert!(err(&deep).message.contains("nests deeper"));
        let ok = format!("{}L1{}", "(".repeat(MAX_NESTING - 2), ")".repeat(MAX_NESTING - 2));
        assert!(parse(&ok, &alpha()).is_ok());
        let ok = format!("{}L1", "F !X ".repeat(MAX_NESTING / 3 - 1));
        let ast = parse(&ok, &alpha()).unwrap();
        // The derivatives recurse on it too.
        assert!(crate::automata::compile::min_dfa(&ast, &alpha()).is_ok());
        let chain = vec!["L1"; 2 * MAX_NESTING].join(" U ");
        assert!(err(&chain).message.contains("nests deeper"));
    }

    #[test]
    fn precedence_is_ltlf2dfas() {
        let a = Alphabet::new(["a", "b", "c"]).unwrap();
        let dfa = |src: &str| {
            crate::automata::compile::min_dfa(&parse(src, &a).unwrap(), &a).unwrap().canonical()
        };
        for (loose, grouped) in [
            ("a || b && c", "a || (b && c)"),
            ("!a U b", "(!a) U b"),
            ("a -> b -> c", "a -> (b -> c)"),
            ("a U b U c", "a U (b U c)"),
            ("a && b U c", "a && (b U c)"),
            ("a U b R c", "a U (b R c)"),
            ("F a && G !b", "(F a) && (G (!b))"),
            ("X a || WX b -> c", "((X a) || (WX b)) -> c"),
            ("a <-> b || c", "a <-> (b || c)"),
            ("a W b U c", "a W (b U c)"),
        ] {
            assert_eq!(dfa(loose), dfa(grouped), "{loose}");
        }
        assert_ne!(dfa("a U b U c"), dfa("(a U b) U c"));
    }

    #[test]
    fn chains_of_conjunctions_make_one_node() {
        let ast = parse("F L1 && F L2 && F H1", &alpha()).unwrap();
        // The root: the formula && !(); the formula: one && of three.
        let NodeKind::And(top) = ast.node(ast.root()).kind() else { panic!() };
        let NodeKind::And(parts) = ast.node(top[0]).kind() else { panic!() };
        assert_eq!(parts.len(), 3);
    }
}
