//! The abstract syntax of tasks, stored in an arena.
//!
//! Nodes live in one vector and refer to their children by [`NodeId`]; every
//! child has a smaller id than its parent. Algorithms walk the arena in index
//! order (children before parents) and dropping an AST frees one vector, so
//! no operation recurses, however deep the nesting.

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
}

impl NodeKind {
    /// The node's operands, in order.
    pub fn children(&self) -> &[NodeId] {
        match self {
            NodeKind::Symbol(_) | NodeKind::Empty => &[],
            NodeKind::Concat(c) | NodeKind::Union(c) | NodeKind::Shuffle(c) => c,
            NodeKind::Star(c) | NodeKind::Optional(c) => std::slice::from_ref(c),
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
