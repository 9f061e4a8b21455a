//! The abstract syntax of tasks, stored in an arena.
//!
//! Nodes live in one vector and refer to their children by [`NodeId`]; every
//! child has a smaller id than its parent. Algorithms walk the arena in index
//! order (children before parents) and dropping an AST frees one vector, so
//! no operation recurses, however deep the nesting.

use std::collections::HashMap;
use std::ops::Range;

use crate::automata::ids::Symbol;

/// The index of a node in its [`Ast`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u32);

impl NodeId {
    /// The node's index in [`Ast::nodes`].
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// The id of the node at `index`.
    pub(crate) fn from_index(index: usize) -> NodeId {
        NodeId(u32::try_from(index).expect("task sources are below 4 GiB"))
    }
}

/// What a node denotes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum NodeKind {
    /// One request.
    Symbol(Symbol),
    /// The empty word, written `()` or `ε`.
    Empty,
    /// Juxtaposition: the operands one after the other (two or more).
    Concat(Vec<NodeId>),
    /// `+` or `|`: any one operand (two or more).
    Union(Vec<NodeId>),
    /// `&`: all operands, interleaved in any order (two or more).
    Shuffle(Vec<NodeId>),
    /// `*`: zero or more repetitions.
    Star(NodeId),
    /// `?`: zero or one occurrence.
    Optional(NodeId),
    /// Every word (Σ*): LTLf's `true`.
    Any,
    /// The words not in the operand's language (complement in Σ*): LTLf's
    /// `!`.
    Not(NodeId),
    /// The words in every operand's language (intersection, two or more):
    /// LTLf's `&&`.
    And(Vec<NodeId>),
    /// LTLf's strong next `X φ` on the suffixes of a word: a request, then
    /// a non-empty word of the operand's language.
    Next(NodeId),
    /// LTLf's `φ U ψ` on the suffixes of a word: some suffix is in `ψ`'s
    /// language and every longer one in `φ`'s.
    Until([NodeId; 2]),
}

impl NodeKind {
    /// The node's operands, in order.
    pub fn children(&self) -> &[NodeId] {
        match self {
            NodeKind::Symbol(_) | NodeKind::Empty | NodeKind::Any => &[],
            NodeKind::Concat(c) | NodeKind::Union(c) | NodeKind::Shuffle(c) | NodeKind::And(c) => c,
            NodeKind::Star(c) | NodeKind::Optional(c) | NodeKind::Not(c) | NodeKind::Next(c) => {
                std::slice::from_ref(c)
            }
            NodeKind::Until(c) => c,
        }
    }

    /// `true` for the operators of temporal logic (complement,
    /// intersection, next, until), which a formula's expression holds and
    /// a regular expression never does.
    pub fn is_logic(&self) -> bool {
        matches!(self, NodeKind::Not(_) | NodeKind::And(_) | NodeKind::Next(_) | NodeKind::Until(_))
    }

    /// The same operator over `children` (as many as `self` has).
    pub(crate) fn with_children(&self, children: &[NodeId]) -> NodeKind {
        match self {
            NodeKind::Symbol(s) => NodeKind::Symbol(*s),
            NodeKind::Empty => NodeKind::Empty,
            NodeKind::Any => NodeKind::Any,
            NodeKind::Concat(_) => NodeKind::Concat(children.to_vec()),
            NodeKind::Union(_) => NodeKind::Union(children.to_vec()),
            NodeKind::Shuffle(_) => NodeKind::Shuffle(children.to_vec()),
            NodeKind::And(_) => NodeKind::And(children.to_vec()),
            NodeKind::Star(_) => NodeKind::Star(children[0]),
            NodeKind::Optional(_) => NodeKind::Optional(children[0]),
            NodeKind::Not(_) => NodeKind::Not(children[0]),
            NodeKind::Next(_) => NodeKind::Next(children[0]),
            NodeKind::Until(_) => NodeKind::Until([children[0], children[1]]),
        }
    }
}

/// A node and the byte range of the source it was parsed from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Node {
    kind: NodeKind,
    span: Range<usize>,
}

impl Node {
    /// What the node denotes.
    pub fn kind(&self) -> &NodeKind {
        &self.kind
    }

    /// The bytes of the source the node covers.
    pub fn span(&self) -> Range<usize> {
        self.span.clone()
    }
}

/// A parsed task: an arena of nodes and the root.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Ast {
    nodes: Vec<Node>,
    root: NodeId,
}

impl Ast {
    /// The expression `()`: the empty word alone.
    pub fn epsilon() -> Ast {
        let mut b = AstBuilder::default();
        let root = b.push(NodeKind::Empty, 0..0);
        b.finish(root)
    }

    /// Every node; children come before their parents.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The root node.
    pub fn root(&self) -> NodeId {
        self.root
    }

    /// The node `id`.
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id.index()]
    }

    /// Every node reachable from the root, children before their parents,
    /// computed without recursion (tasks may nest 100,000 deep).
    pub fn post_order(&self) -> Vec<NodeId> {
        let mut done = vec![false; self.nodes.len()];
        let mut order = Vec::new();
        let mut stack = vec![(self.root, false)];
        while let Some((id, expanded)) = stack.pop() {
            if done[id.index()] {
                continue;
            }
            let children = self.node(id).kind.children();
            if !expanded && children.iter().any(|c| !done[c.index()]) {
                stack.push((id, true));
                stack.extend(children.iter().map(|&c| (c, false)));
                continue;
            }
            done[id.index()] = true;
            order.push(id);
        }
        order
    }

    /// The expression with every request `s` replaced by the union of
    /// `to(s)` (a substitution of letters by sets of letters), where an
    /// empty set is the empty language: a concatenation or shuffle with an
    /// empty operand is empty, a union drops it, and `E*` and `E?` of an
    /// empty `E` are the empty word. `None` when the whole expression
    /// denotes the empty language. Each new node keeps the span of the node
    /// it replaces.
    pub fn substitute(&self, to: impl Fn(Symbol) -> Vec<Symbol>) -> Option<Ast> {
        let mut b = AstBuilder::default();
        // The new node of each old one; `None` for the empty language.
        let mut new: Vec<Option<NodeId>> = vec![None; self.nodes.len()];
        for id in self.post_order() {
            let node = self.node(id);
            let span = node.span();
            let kids: Vec<Option<NodeId>> =
                node.kind.children().iter().map(|c| new[c.index()]).collect();
            let several =
                |b: &mut AstBuilder, v: Vec<NodeId>, join: fn(Vec<NodeId>) -> NodeKind| match v
                    .len()
                {
                    0 => None,
                    1 => Some(v[0]),
                    _ => Some(b.push(join(v), span.clone())),
                };
            new[id.index()] = match &node.kind {
                NodeKind::Symbol(s) => {
                    let leaves: Vec<NodeId> = to(*s)
                        .into_iter()
                        .map(|t| b.push(NodeKind::Symbol(t), span.clone()))
                        .collect();
                    several(&mut b, leaves, NodeKind::Union)
                }
                NodeKind::Empty => Some(b.push(NodeKind::Empty, span.clone())),
                NodeKind::Concat(_) => kids
                    .into_iter()
                    .collect::<Option<Vec<_>>>()
                    .and_then(|v| several(&mut b, v, NodeKind::Concat)),
                NodeKind::Shuffle(_) => kids
                    .into_iter()
                    .collect::<Option<Vec<_>>>()
                    .and_then(|v| several(&mut b, v, NodeKind::Shuffle)),
                NodeKind::Union(_) => {
                    several(&mut b, kids.into_iter().flatten().collect(), NodeKind::Union)
                }
                NodeKind::Star(_) => Some(match kids[0] {
                    Some(k) => b.push(NodeKind::Star(k), span.clone()),
                    None => b.push(NodeKind::Empty, span.clone()),
                }),
                NodeKind::Optional(_) => Some(match kids[0] {
                    Some(k) => b.push(NodeKind::Optional(k), span.clone()),
                    None => b.push(NodeKind::Empty, span.clone()),
                }),
                NodeKind::Any => Some(b.push(NodeKind::Any, span.clone())),
                // The complement of the empty language is every word.
                NodeKind::Not(_) => Some(match kids[0] {
                    Some(k) => b.push(NodeKind::Not(k), span.clone()),
                    None => b.push(NodeKind::Any, span.clone()),
                }),
                NodeKind::And(_) => kids
                    .into_iter()
                    .collect::<Option<Vec<_>>>()
                    .and_then(|v| several(&mut b, v, NodeKind::And)),
                NodeKind::Next(_) => kids[0].map(|k| b.push(NodeKind::Next(k), span.clone())),
                // `φ U ∅` never holds; `∅ U ψ` is `ψ`.
                NodeKind::Until(_) => match (kids[0], kids[1]) {
                    (_, None) => None,
                    (None, Some(k)) => Some(k),
                    (Some(a), Some(k)) => Some(b.push(NodeKind::Until([a, k]), span.clone())),
                },
            };
        }
        new[self.root.index()].map(|root| b.finish(root))
    }

    /// The expression with the operands of unions that `drop(union,
    /// operand)` picks left out (a union left with one operand is that
    /// operand; one left with none keeps its first). Spans unchanged.
    pub fn without_operands(&self, drop: impl Fn(NodeId, NodeId) -> bool) -> Ast {
        let mut b = AstBuilder::default();
        let mut new: Vec<Option<NodeId>> = vec![None; self.nodes.len()];
        for id in self.post_order() {
            let node = self.node(id);
            let map = |c: &NodeId| new[c.index()].expect("children come first");
            let kind = match &node.kind {
                NodeKind::Union(v) => {
                    let mut kept: Vec<NodeId> =
                        v.iter().filter(|&&c| !drop(id, c)).map(map).collect();
                    if kept.is_empty() {
                        kept.push(map(&v[0]));
                    }
                    if kept.len() == 1 {
                        new[id.index()] = Some(kept[0]);
                        continue;
                    }
                    NodeKind::Union(kept)
                }
                other => {
                    let kids: Vec<NodeId> = other.children().iter().map(map).collect();
                    other.with_children(&kids)
                }
            };
            new[id.index()] = Some(b.push(kind, node.span()));
        }
        b.finish(new[self.root.index()].expect("the root is reached"))
    }

    /// The expression as text over `alphabet`, in the task language's
    /// syntax with a pair of parentheses around every operator, without
    /// recursion. Names of copies (`pick@C2`) print as they are.
    pub fn to_text(&self, alphabet: &crate::automata::Alphabet) -> String {
        let mut text: Vec<Option<String>> = vec![None; self.nodes.len()];
        for id in self.post_order() {
            let node = self.node(id);
            let kid =
                |c: &NodeId, text: &[Option<String>]| text[c.index()].clone().unwrap_or_default();
            let join = |v: &[NodeId], sep: &str, text: &[Option<String>]| {
                let parts: Vec<String> = v.iter().map(|c| kid(c, text)).collect();
                format!("({})", parts.join(sep))
            };
            let t = match &node.kind {
                NodeKind::Symbol(s) => alphabet.name(*s).to_owned(),
                NodeKind::Empty => "()".to_owned(),
                NodeKind::Concat(v) => join(v, " ", &text),
                NodeKind::Union(v) => join(v, " + ", &text),
                NodeKind::Shuffle(v) => join(v, " & ", &text),
                NodeKind::Star(c) => format!("({})*", kid(c, &text)),
                NodeKind::Optional(c) => format!("({})?", kid(c, &text)),
                NodeKind::Any => "true".to_owned(),
                NodeKind::Not(c) => format!("!({})", kid(c, &text)),
                NodeKind::And(v) => join(v, " && ", &text),
                NodeKind::Next(c) => format!("X({})", kid(c, &text)),
                NodeKind::Until([a, c]) => format!("({} U {})", kid(a, &text), kid(c, &text)),
            };
            text[id.index()] = Some(t);
        }
        text[self.root.index()].take().unwrap_or_default()
    }

    /// The sub-expression rooted at `id`, as an expression of its own
    /// (spans unchanged).
    pub fn subtree(&self, id: NodeId) -> Ast {
        self.shuffle_of(&[id])
    }

    /// The shuffle of the sub-expressions rooted at `ids` (one or more), as
    /// an expression of its own; with one id, that sub-expression.
    pub fn shuffle_of(&self, ids: &[NodeId]) -> Ast {
        let top = ids.iter().map(|i| i.index()).max().expect("at least one sub-expression");
        // Children have smaller ids than their parents: the reachable
        // nodes in index order come children first.
        let mut reach = vec![false; top + 1];
        for id in ids {
            reach[id.index()] = true;
        }
        for i in (0..=top).rev() {
            if reach[i] {
                for c in self.nodes[i].kind.children() {
                    reach[c.index()] = true;
                }
            }
        }
        let mut b = AstBuilder::default();
        let mut new: HashMap<NodeId, NodeId> = HashMap::new();
        for (i, node) in self.nodes[..=top].iter().enumerate() {
            if !reach[i] {
                continue;
            }
            let kids: Vec<NodeId> = node.kind.children().iter().map(|c| new[c]).collect();
            let kind = node.kind.with_children(&kids);
            new.insert(NodeId(i as u32), b.push(kind, node.span()));
        }
        if let [id] = ids {
            return b.finish(new[id]);
        }
        let start = ids.iter().map(|i| self.node(*i).span().start).min().unwrap_or(0);
        let end = ids.iter().map(|i| self.node(*i).span().end).max().unwrap_or(0);
        let span = start..end;
        let root = b.push(NodeKind::Shuffle(ids.iter().map(|i| new[i]).collect()), span);
        b.finish(root)
    }

    /// `true` when the expression holds an operator of temporal logic
    /// ([`NodeKind::is_logic`]): a formula's, whose constructions go by
    /// derivatives (formula progression) rather than Thompson's.
    pub fn uses_logic(&self) -> bool {
        self.nodes.iter().any(|n| n.kind.is_logic())
    }

    /// `(s1 + s2 + ...)*`: every word over `symbols` (`()` for none).
    pub fn words_over(symbols: &[Symbol]) -> Ast {
        let mut b = AstBuilder::default();
        let leaves: Vec<NodeId> =
            symbols.iter().map(|&s| b.push(NodeKind::Symbol(s), 0..0)).collect();
        let root = match leaves.len() {
            0 => b.push(NodeKind::Empty, 0..0),
            1 => b.push(NodeKind::Star(leaves[0]), 0..0),
            _ => {
                let u = b.push(NodeKind::Union(leaves), 0..0);
                b.push(NodeKind::Star(u), 0..0)
            }
        };
        b.finish(root)
    }

    /// The intersection of two expressions (their nodes side by side).
    pub fn and(&self, other: &Ast) -> Ast {
        let mut b = AstBuilder::default();
        let mut roots = Vec::new();
        for ast in [self, other] {
            let offset = b.nodes.len() as u32;
            for node in &ast.nodes {
                let kids: Vec<NodeId> =
                    node.kind.children().iter().map(|c| NodeId(c.0 + offset)).collect();
                b.push(node.kind.with_children(&kids), node.span());
            }
            roots.push(NodeId(ast.root.0 + offset));
        }
        let span = self.node(self.root).span();
        let root = b.push(NodeKind::And(roots), span);
        b.finish(root)
    }

    /// The number of request occurrences in the task.
    pub fn symbol_count(&self) -> usize {
        self.nodes.iter().filter(|n| matches!(n.kind, NodeKind::Symbol(_))).count()
    }
}

/// Builds an [`Ast`] bottom-up.
#[derive(Debug, Default)]
pub(crate) struct AstBuilder {
    nodes: Vec<Node>,
}

impl AstBuilder {
    pub(crate) fn push(&mut self, kind: NodeKind, span: Range<usize>) -> NodeId {
        let id = NodeId(u32::try_from(self.nodes.len()).expect("task sources are below 4 GiB"));
        self.nodes.push(Node { kind, span });
        id
    }

    pub(crate) fn kind(&self, id: NodeId) -> &NodeKind {
        &self.nodes[id.index()].kind
    }

    pub(crate) fn span(&self, id: NodeId) -> Range<usize> {
        self.nodes[id.index()].span.clone()
    }

    /// Makes the span of `id` cover `span` too (a group's parentheses).
    pub(crate) fn widen(&mut self, id: NodeId, span: Range<usize>) {
        let s = &mut self.nodes[id.index()].span;
        *s = s.start.min(span.start)..s.end.max(span.end);
    }

    pub(crate) fn finish(self, root: NodeId) -> Ast {
        Ast { nodes: self.nodes, root }
    }
}
