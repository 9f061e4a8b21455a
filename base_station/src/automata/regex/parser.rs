//! Lexer and parser of the task language.
//!
//! Grammar, from the loosest operator to the tightest:
//!
//! ```text
//! task    := union
//! union   := shuffle (('+' | '|') shuffle)*      any one of
//! shuffle := concat ('&' concat)*                 all, interleaved in any order
//! concat  := postfix postfix*                     one after the other
//! postfix := atom ('*' | '?')*                    repeat / optional
//! atom    := NAME | 'ε' | '(' ')' | '(' union ')'
//! ```
//!
//! Names are lexed by longest match against the declared requests, so `L4L5`
//! is `L4 L5`. Whitespace separates tokens and `#` starts a comment that runs
//! to the end of the line. The parser keeps an explicit stack of open groups
//! instead of recursing, so nesting depth is bounded by memory only.

use std::fmt;
use std::ops::Range;

use super::ast::{Ast, AstBuilder, NodeId, NodeKind};
use crate::automata::alphabet::{Alphabet, is_name_char};
use crate::automata::ids::Symbol;

/// A syntax error, with the byte range of the offending text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError {
    kind: ParseErrorKind,
    span: Range<usize>,
}

/// What went wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParseErrorKind {
    /// The source holds no expression (only whitespace and comments).
    EmptyTask,
    /// A name that the mission does not declare.
    UnknownName {
        /// The text that could not be lexed as a request.
        name: String,
        /// A declared name that is close to it, if any.
        suggestion: Option<String>,
    },
    /// A character that is neither an operator nor part of a name.
    UnexpectedChar(char),
    /// A `)` with no open `(`.
    UnbalancedClose,
    /// A `(` that is never closed.
    Unclosed,
    /// A binary operator with nothing on one side.
    MissingOperand {
        /// The operator.
        op: char,
        /// `true` when the missing operand is the left one.
        before: bool,
    },
    /// A postfix operator with nothing to apply to.
    NothingToRepeat(char),
}

impl ParseError {
    /// What went wrong.
    pub fn kind(&self) -> &ParseErrorKind {
        &self.kind
    }

    /// The byte range of the offending text.
    pub fn span(&self) -> Range<usize> {
        self.span.clone()
    }

    /// A short label for the caret under the offending text.
    pub fn label(&self) -> &'static str {
        match self.kind {
            ParseErrorKind::EmptyTask => "no expression here",
            ParseErrorKind::UnknownName { .. } => "not a request of the mission",
            ParseErrorKind::UnexpectedChar(_) => "unexpected character",
            ParseErrorKind::UnbalancedClose => "no `(` to close",
            ParseErrorKind::Unclosed => "opened here, never closed",
            ParseErrorKind::MissingOperand { before: true, .. } => "nothing on the left",
            ParseErrorKind::MissingOperand { before: false, .. } => "nothing on the right",
            ParseErrorKind::NothingToRepeat(_) => "nothing to apply this to",
        }
    }

    /// Advice for the user, when there is some.
    pub fn help(&self) -> Option<String> {
        match &self.kind {
            ParseErrorKind::EmptyTask => Some(
                "write a regular expression over the mission's requests, e.g. `L1 (L2 & L3)`"
                    .into(),
            ),
            ParseErrorKind::UnknownName { suggestion: Some(s), .. } => {
                Some(format!("did you mean `{s}`?"))
            }
            ParseErrorKind::UnknownName { suggestion: None, .. } => {
                Some("every name must be declared under [requests] in the mission".into())
            }
            ParseErrorKind::UnexpectedChar(_) => Some(
                "operators are `+` or `|` (union), `&` (shuffle), `*`, `?`, `(`, `)` and `ε`"
                    .into(),
            ),
            ParseErrorKind::MissingOperand { .. } => Some("write `()` for the empty word".into()),
            _ => None,
        }
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            ParseErrorKind::EmptyTask => write!(f, "the task is empty"),
            ParseErrorKind::UnknownName { name, .. } => write!(f, "unknown request `{name}`"),
            ParseErrorKind::UnexpectedChar(c) => write!(f, "unexpected character `{c}`"),
            ParseErrorKind::UnbalancedClose => write!(f, "unbalanced `)`"),
            ParseErrorKind::Unclosed => write!(f, "unclosed `(`"),
            ParseErrorKind::MissingOperand { op, before: true } => {
                write!(f, "missing operand before `{op}`")
            }
            ParseErrorKind::MissingOperand { op, before: false } => {
                write!(f, "missing operand after `{op}`")
            }
            ParseErrorKind::NothingToRepeat(c) => write!(f, "nothing to repeat before `{c}`"),
        }
    }
}

impl std::error::Error for ParseError {}

#[derive(Clone, Debug, PartialEq, Eq)]
enum Tok {
    Name(Symbol),
    Epsilon,
    Open,
    Close,
    Union(char),
    Shuffle,
    Postfix(char),
}

/// Splits `src` into tokens with their byte ranges.
fn lex(src: &str, alphabet: &Alphabet) -> Result<Vec<(Tok, Range<usize>)>, ParseError> {
    let mut toks = Vec::new();
    let mut chars = src.char_indices().peekable();
    while let Some(&(i, c)) = chars.peek() {
        let one = |t: Tok| (t, i..i + c.len_utf8());
        match c {
            c if c.is_whitespace() => {
                chars.next();
            }
            '#' => while chars.next_if(|&(_, c)| c != '\n').is_some() {},
            '(' | ')' | '+' | '|' | '&' | '*' | '?' | 'ε' => {
                toks.push(one(match c {
                    '(' => Tok::Open,
                    ')' => Tok::Close,
                    '+' | '|' => Tok::Union(c),
                    '&' => Tok::Shuffle,
                    '*' | '?' => Tok::Postfix(c),
                    _ => Tok::Epsilon,
                }));
                chars.next();
            }
            c if is_name_char(c) => {
                let run_end = src[i..].find(|c| !is_name_char(c)).map_or(src.len(), |n| i + n);
                let run = &src[i..run_end];
                // Longest declared name that is a prefix of the run.
                let found = run
                    .char_indices()
                    .map(|(k, ch)| k + ch.len_utf8())
                    .rev()
                    .find_map(|len| alphabet.lookup(&run[..len]).map(|s| (s, len)));
                let Some((sym, len)) = found else {
                    return Err(ParseError {
                        kind: ParseErrorKind::UnknownName {
                            name: run.to_owned(),
                            suggestion: suggest(run, alphabet),
                        },
                        span: i..run_end,
                    });
                };
                toks.push((Tok::Name(sym), i..i + len));
                while chars.next_if(|&(j, _)| j < i + len).is_some() {}
            }
            c => {
                return Err(ParseError {
                    kind: ParseErrorKind::UnexpectedChar(c),
                    span: i..i + c.len_utf8(),
                });
            }
        }
    }
    Ok(toks)
}

/// The declared name closest to `text` (edit distance at most 2), if any.
pub(crate) fn suggest(text: &str, alphabet: &Alphabet) -> Option<String> {
    alphabet
        .names()
        .iter()
        .map(|n| (edit_distance(text, n), n))
        .filter(|&(d, _)| d <= 2)
        .min_by_key(|&(d, _)| d)
        .map(|(_, n)| n.clone())
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// One open group: the operands gathered so far at each precedence level.
#[derive(Debug, Default)]
struct Frame {
    open: Option<Range<usize>>,
    alts: Vec<NodeId>,
    shuf: Vec<NodeId>,
    cat: Vec<NodeId>,
    /// The last binary operator, whose right operand is being read.
    pending: Option<(char, Range<usize>)>,
}

impl Frame {
    fn is_blank(&self) -> bool {
        self.alts.is_empty() && self.shuf.is_empty() && self.cat.is_empty()
    }
}

fn join(b: &mut AstBuilder, items: Vec<NodeId>, make: fn(Vec<NodeId>) -> NodeKind) -> NodeId {
    if items.len() == 1 {
        return items[0];
    }
    let span = b.span(items[0]).start..b.span(items[items.len() - 1]).end;
    b.push(make(items), span)
}

/// Closes the current concatenation into the shuffle level.
fn end_cat(b: &mut AstBuilder, f: &mut Frame) {
    let cat = std::mem::take(&mut f.cat);
    let node = join(b, cat, NodeKind::Concat);
    f.shuf.push(node);
}

/// Closes the current shuffle into the union level.
fn end_shuf(b: &mut AstBuilder, f: &mut Frame) {
    let shuf = std::mem::take(&mut f.shuf);
    let node = join(b, shuf, NodeKind::Shuffle);
    f.alts.push(node);
}

/// Closes a frame whose last operand is complete into one node.
fn end_frame(b: &mut AstBuilder, mut f: Frame) -> NodeId {
    end_cat(b, &mut f);
    end_shuf(b, &mut f);
    join(b, f.alts, NodeKind::Union)
}

/// Parses `src`, resolving names against `alphabet`.
///
/// # Errors
/// A [`ParseError`] locating the first problem.
pub fn parse(src: &str, alphabet: &Alphabet) -> Result<Ast, ParseError> {
    let toks = lex(src, alphabet)?;
    let mut b = AstBuilder::default();
    let mut stack: Vec<Frame> = vec![Frame::default()];
    let err = |kind, span| Err(ParseError { kind, span });
    for (tok, span) in toks {
        let top = stack.last_mut().expect("the root frame is never popped");
        match tok {
            Tok::Name(sym) => {
                let id = b.push(NodeKind::Symbol(sym), span);
                top.cat.push(id);
                top.pending = None;
            }
            Tok::Epsilon => {
                let id = b.push(NodeKind::Empty, span);
                top.cat.push(id);
                top.pending = None;
            }
            Tok::Postfix(op) => {
                let Some(last) = top.cat.pop() else {
                    return err(ParseErrorKind::NothingToRepeat(op), span);
                };
                let whole = b.span(last).start..span.end;
                let kind = if op == '*' { NodeKind::Star(last) } else { NodeKind::Optional(last) };
                let id = b.push(kind, whole);
                top.cat.push(id);
            }
            Tok::Union(_) | Tok::Shuffle if top.cat.is_empty() => {
                let op = if let Tok::Union(c) = tok { c } else { '&' };
                return err(ParseErrorKind::MissingOperand { op, before: true }, span);
            }
            Tok::Union(op) => {
                end_cat(&mut b, top);
                end_shuf(&mut b, top);
                top.pending = Some((op, span));
            }
            Tok::Shuffle => {
                end_cat(&mut b, top);
                top.pending = Some(('&', span));
            }
            Tok::Open => stack.push(Frame { open: Some(span), ..Frame::default() }),
            Tok::Close => {
                if stack.len() == 1 {
                    return err(ParseErrorKind::UnbalancedClose, span);
                }
                let frame = stack.pop().expect("checked above");
                let open = frame.open.clone().expect("inner frames have an open paren");
                let node = if frame.is_blank() {
                    b.push(NodeKind::Empty, open.start..span.end)
                } else if frame.cat.is_empty() {
                    let (op, at) = frame.pending.expect("a blank operand follows an operator");
                    return err(ParseErrorKind::MissingOperand { op, before: false }, at);
                } else {
                    let node = end_frame(&mut b, frame);
                    // The group's text includes its parentheses.
                    b.widen(node, open.start..span.end);
                    node
                };
                let top = stack.last_mut().expect("the root frame remains");
                top.cat.push(node);
                top.pending = None;
            }
        }
    }
    if let Some(open) = stack.get(1).and_then(|f| f.open.clone()) {
        // The groups still open are stack[1..]; the first of them is the one
        // whose `(` the user most likely forgot to close.
        return err(ParseErrorKind::Unclosed, open);
    }
    let root = stack.pop().expect("the root frame");
    if root.is_blank() {
        return err(ParseErrorKind::EmptyTask, 0..0);
    }
    if root.cat.is_empty() {
        let (op, at) = root.pending.expect("a blank operand follows an operator");
        return err(ParseErrorKind::MissingOperand { op, before: false }, at);
    }
    let node = end_frame(&mut b, root);
    Ok(b.finish(node))
}

#[cfg(test)]
mod test {
    use super::*;

    fn alpha() -> Alphabet {
        Alphabet::new(["L1", "L2", "L12", "H1"]).unwrap()
    }

    fn kind(src: &str) -> ParseErrorKind {
        parse(src, &alpha()).unwrap_err().kind
    }

    #[test]
    fn longest_match_lexing() {
        let ast = parse("L12L1", &alpha()).unwrap();
        let NodeKind::Concat(items) = ast.node(ast.root()).kind() else { panic!("concat") };
        let syms: Vec<_> = items
            .iter()
            .map(|&i| match ast.node(i).kind() {
                NodeKind::Symbol(s) => s.index(),
                k => panic!("{k:?}"),
            })
            .collect();
        assert_eq!(syms, vec![2, 0]);
    }

    #[test]
    fn precedence_union_below_shuffle_below_concat() {
        let ast = parse("L1 L2 & H1 + L12*", &alpha()).unwrap();
        let NodeKind::Union(alts) = ast.node(ast.root()).kind() else { panic!("union") };
        assert_eq!(alts.len(), 2);
        assert!(matches!(ast.node(alts[0]).kind(), NodeKind::Shuffle(s) if s.len() == 2));
        assert!(matches!(ast.node(alts[1]).kind(), NodeKind::Star(_)));
    }

    #[test]
    fn comments_and_empty_word() {
        let ast = parse("# a task\nL1 () # trailing\n ε", &alpha()).unwrap();
        assert!(matches!(ast.node(ast.root()).kind(), NodeKind::Concat(v) if v.len() == 3));
    }

    #[test]
    fn errors_locate_the_offending_text() {
        let e = parse("L1 L9", &alpha()).unwrap_err();
        assert_eq!(e.span(), 3..5);
        assert!(matches!(e.kind(), ParseErrorKind::UnknownName { name, suggestion: Some(s) }
            if name == "L9" && s == "L1"));
        assert_eq!(parse("(L1", &alpha()).unwrap_err().span(), 0..1);
        assert_eq!(kind("(L1"), ParseErrorKind::Unclosed);
        assert_eq!(parse("L1)", &alpha()).unwrap_err().span(), 2..3);
        assert_eq!(kind("L1)"), ParseErrorKind::UnbalancedClose);
        assert_eq!(kind("L1 +"), ParseErrorKind::MissingOperand { op: '+', before: false });
        assert_eq!(kind("| L1"), ParseErrorKind::MissingOperand { op: '|', before: true });
        assert_eq!(kind("(L1 & )"), ParseErrorKind::MissingOperand { op: '&', before: false });
        assert_eq!(kind("L1 + + L2"), ParseErrorKind::MissingOperand { op: '+', before: true });
        assert_eq!(kind("*L1"), ParseErrorKind::NothingToRepeat('*'));
        assert_eq!(kind("  # nothing\n"), ParseErrorKind::EmptyTask);
        assert_eq!(kind("L1 $"), ParseErrorKind::UnexpectedChar('$'));
    }

    #[test]
    fn unclosed_reports_the_outermost_open_group() {
        let e = parse("L1 ((L2)", &alpha()).unwrap_err();
        assert_eq!(e.kind(), &ParseErrorKind::Unclosed);
        assert_eq!(e.span(), 3..4);
    }

    #[test]
    fn deep_nesting_does_not_recurse() {
        let depth = 100_000;
        let src = format!("{}L1{}", "(".repeat(depth), ")".repeat(depth));
        let ast = parse(&src, &alpha()).unwrap();
        assert_eq!(ast.symbol_count(), 1);
        let src = format!("{}L1 + L2{}*", "(".repeat(depth), ")".repeat(depth));
        assert!(parse(&src, &alpha()).is_ok());
    }
}
