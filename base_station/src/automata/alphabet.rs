//! The global alphabet Sigma of service requests, sub-alphabets Sigma_i, and
//! distributions Delta = {Sigma_i} (paper, Sec. 2).
//!
//! Every automaton reads a [`SymbolSet`], a sub-alphabet of one global
//! [`Alphabet`]. A set also fixes the automaton's columns: the dense
//! transition tables have one column per symbol of the set, in symbol order,
//! like regex-automata's byte classes.

use std::collections::HashMap;
use std::fmt;

use super::ids::Symbol;

/// The characters a request name may contain besides letters and digits.
pub const NAME_PUNCTUATION: &[char] = &['_', '.', '\'', '-'];

/// `true` when `c` may appear in a request name.
pub fn is_name_char(c: char) -> bool {
    (c.is_alphanumeric() && c != 'ε') || NAME_PUNCTUATION.contains(&c)
}

/// Why a name cannot be a request name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AlphabetError {
    /// The name is empty.
    #[error("a request name cannot be empty")]
    Empty,
    /// The name holds a character that the task language reserves.
    #[error(
        "request name `{name}` contains `{ch}`; names are made of letters, digits and `_ . ' -`"
    )]
    BadChar {
        /// The offending name.
        name: String,
        /// The first character that is not allowed.
        ch: char,
    },
    /// The name was declared twice.
    #[error("request `{0}` is declared twice")]
    Duplicate(String),
    /// More names than [`Symbol::LIMIT`].
    #[error("too many requests (the limit is {})", Symbol::LIMIT)]
    TooMany,
}

/// The global alphabet: request names in declaration order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Alphabet {
    names: Vec<String>,
    index: HashMap<String, Symbol>,
}

impl Alphabet {
    /// Builds an alphabet from names in declaration order.
    ///
    /// # Errors
    /// A name that is empty, contains a character outside letters, digits and
    /// [`NAME_PUNCTUATION`], or repeats an earlier name.
    pub fn new<I, S>(names: I) -> Result<Self, AlphabetError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut alphabet = Alphabet::default();
        for name in names {
            alphabet.push(name.into())?;
        }
        Ok(alphabet)
    }

    /// Appends one name and returns its symbol.
    ///
    /// # Errors
    /// As for [`Alphabet::new`].
    pub fn push(&mut self, name: String) -> Result<Symbol, AlphabetError> {
        if name.is_empty() {
            return Err(AlphabetError::Empty);
        }
        if let Some(ch) = name.chars().find(|&c| !is_name_char(c)) {
            return Err(AlphabetError::BadChar { name, ch });
        }
        self.push_copy(name)
    }

    /// Appends the name of a robots' own copy of a request that any
    /// capable robots may serve (`pick@C2`, `lift@C1+C3`, see
    /// `mission::Requests`). Such names hold `@` and `+`, which no request
    /// name can, so a copy never collides with a declared request and the
    /// task language cannot spell it.
    ///
    /// # Errors
    /// The name repeats an earlier one, or the alphabet is full.
    pub(crate) fn push_copy(&mut self, name: String) -> Result<Symbol, AlphabetError> {
        if self.index.contains_key(&name) {
            return Err(AlphabetError::Duplicate(name));
        }
        let sym = Symbol::new(self.names.len()).ok_or(AlphabetError::TooMany)?;
        self.index.insert(name.clone(), sym);
        self.names.push(name);
        Ok(sym)
    }

    /// The number of requests.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// `true` when no request is declared.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The symbol named `name`.
    pub fn lookup(&self, name: &str) -> Option<Symbol> {
        self.index.get(name).copied()
    }

    /// The name of `sym`. Symbols of another alphabet print as `#index`.
    pub fn name(&self, sym: Symbol) -> &str {
        self.names.get(sym.index()).map_or("#?", String::as_str)
    }

    /// Every symbol, in declaration order.
    pub fn symbols(&self) -> impl ExactSizeIterator<Item = Symbol> + '_ {
        (0..self.names.len()).map(|i| Symbol::new(i).expect("alphabet size is checked on push"))
    }

    /// Every name, in declaration order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The set of all symbols: Sigma itself.
    pub fn full_set(&self) -> SymbolSet {
        SymbolSet::full(self.len())
    }

    /// Names of `word`, for messages.
    pub fn word_names(&self, word: &[Symbol]) -> Vec<String> {
        word.iter().map(|&s| self.name(s).to_owned()).collect()
    }

    /// `word` as space-separated names (`ε` for the empty word).
    pub fn format_word(&self, word: &[Symbol]) -> String {
        if word.is_empty() { "ε".to_owned() } else { self.word_names(word).join(" ") }
    }
}

/// A sub-alphabet of a global alphabet of `universe` symbols. It also fixes the
/// columns of the automata that read it: column `c` is the `c`-th symbol of
/// the set in symbol order.
#[derive(Clone, PartialEq, Eq, Hash)]
pub struct SymbolSet {
    symbols: Vec<Symbol>,
    column_of: Vec<u32>,
}

const NO_COLUMN: u32 = u32::MAX;

impl SymbolSet {
    /// The set of `symbols` (any order, duplicates allowed) within a universe of
    /// `universe` symbols. Symbols outside the universe are dropped.
    pub fn new(universe: usize, symbols: impl IntoIterator<Item = Symbol>) -> Self {
        let mut member = vec![false; universe];
        for s in symbols {
            if let Some(m) = member.get_mut(s.index()) {
                *m = true;
            }
        }
        let mut set = SymbolSet { symbols: Vec::new(), column_of: vec![NO_COLUMN; universe] };
        for (i, m) in member.into_iter().enumerate() {
            if m {
                set.column_of[i] = set.symbols.len() as u32;
                set.symbols.push(Symbol::new(i).expect("universe is bounded by Symbol::LIMIT"));
            }
        }
        set
    }

    /// All `universe` symbols.
    pub fn full(universe: usize) -> Self {
        Self::new(universe, (0..universe).filter_map(Symbol::new))
    }

    /// The size of the global alphabet this set is part of.
    pub fn universe(&self) -> usize {
        self.column_of.len()
    }

    /// The number of symbols in the set (the automaton's stride).
    pub fn len(&self) -> usize {
        self.symbols.len()
    }

    /// `true` for the empty set.
    pub fn is_empty(&self) -> bool {
        self.symbols.is_empty()
    }

    /// The symbols in symbol order; index `c` is column `c`.
    pub fn symbols(&self) -> &[Symbol] {
        &self.symbols
    }

    /// `true` when `sym` is in the set.
    pub fn contains(&self, sym: Symbol) -> bool {
        self.column(sym).is_some()
    }

    /// The column of `sym`, if it is in the set.
    pub fn column(&self, sym: Symbol) -> Option<usize> {
        match self.column_of.get(sym.index()) {
            Some(&c) if c != NO_COLUMN => Some(c as usize),
            _ => None,
        }
    }

    /// The union of two sets of the same universe.
    pub fn union(&self, other: &SymbolSet) -> SymbolSet {
        let universe = self.universe().max(other.universe());
        SymbolSet::new(universe, self.symbols.iter().chain(&other.symbols).copied())
    }

    /// The intersection of two sets.
    pub fn intersection(&self, other: &SymbolSet) -> SymbolSet {
        SymbolSet::new(self.universe(), self.symbols.iter().copied().filter(|&s| other.contains(s)))
    }

    /// `true` when every symbol of `self` is in `other`.
    pub fn is_subset(&self, other: &SymbolSet) -> bool {
        self.symbols.iter().all(|&s| other.contains(s))
    }
}

impl fmt::Debug for SymbolSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.symbols.iter().map(|s| s.index())).finish()
    }
}

/// Why sub-alphabets do not form a distribution.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DistributionError {
    /// Some symbol belongs to no part (the parts do not cover Sigma).
    #[error("symbol {0} belongs to no robot's alphabet")]
    Uncovered(Symbol),
    /// A part belongs to another universe.
    #[error("part {part} is over {found} symbols, the alphabet has {expected}")]
    Universe {
        /// The index of the part.
        part: usize,
        /// The universe of the part.
        found: usize,
        /// The universe of the distribution.
        expected: usize,
    },
}

/// A distribution Delta = {Sigma_i, i in I} over Sigma: the requests each robot
/// can serve. Requests `a` and `b` are *independent* when no robot owns both.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Distribution {
    parts: Vec<SymbolSet>,
    /// `owners[s]` lists the parts that contain symbol `s` (I_sigma).
    owners: Vec<Vec<usize>>,
}

impl Distribution {
    /// A distribution of `parts` over a universe of `universe` symbols.
    ///
    /// # Errors
    /// A part over another universe, or a symbol that no part covers.
    pub fn new(universe: usize, parts: Vec<SymbolSet>) -> Result<Self, DistributionError> {
        let mut owners = vec![Vec::new(); universe];
        for (i, part) in parts.iter().enumerate() {
            if part.universe() != universe {
                return Err(DistributionError::Universe {
                    part: i,
                    found: part.universe(),
                    expected: universe,
                });
            }
            for &s in part.symbols() {
                owners[s.index()].push(i);
            }
        }
        if let Some(s) = owners.iter().position(Vec::is_empty) {
            return Err(DistributionError::Uncovered(Symbol::new(s).expect("in universe")));
        }
        Ok(Distribution { parts, owners })
    }

    /// The size of Sigma.
    pub fn universe(&self) -> usize {
        self.owners.len()
    }

    /// The sub-alphabets, one per robot.
    pub fn parts(&self) -> &[SymbolSet] {
        &self.parts
    }

    /// The robots that own `sym` (I_sigma).
    pub fn owners(&self, sym: Symbol) -> &[usize] {
        self.owners.get(sym.index()).map_or(&[], Vec::as_slice)
    }

    /// `true` when `a` and `b` are independent: distinct, and no robot owns both.
    pub fn independent(&self, a: Symbol, b: Symbol) -> bool {
        a != b && !self.owners(a).iter().any(|i| self.owners(b).contains(i))
    }

    /// `true` when the request is shared by several robots (wait-and-leave).
    pub fn is_shared(&self, sym: Symbol) -> bool {
        self.owners(sym).len() > 1
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn sym(i: usize) -> Symbol {
        Symbol::new(i).unwrap()
    }

    #[test]
    fn alphabet_rejects_bad_names() {
        assert_eq!(Alphabet::new([""]).unwrap_err(), AlphabetError::Empty);
        assert!(matches!(
            Alphabet::new(["L1", "a+b"]).unwrap_err(),
            AlphabetError::BadChar { ch: '+', .. }
        ));
        assert!(matches!(Alphabet::new(["ε"]).unwrap_err(), AlphabetError::BadChar { .. }));
        assert_eq!(Alphabet::new(["L1", "L1"]).unwrap_err(), AlphabetError::Duplicate("L1".into()));
        let a = Alphabet::new(["L1", "H_2"]).unwrap();
        assert_eq!(a.lookup("H_2"), Some(sym(1)));
        assert_eq!(a.name(sym(0)), "L1");
        assert_eq!(a.format_word(&[sym(1), sym(0)]), "H_2 L1");
    }

    #[test]
    fn symbol_set_columns_follow_symbol_order() {
        let set = SymbolSet::new(5, [sym(4), sym(1), sym(4)]);
        assert_eq!(set.len(), 2);
        assert_eq!(set.column(sym(1)), Some(0));
        assert_eq!(set.column(sym(4)), Some(1));
        assert_eq!(set.column(sym(2)), None);
        let other = SymbolSet::new(5, [sym(2), sym(1)]);
        assert_eq!(set.union(&other).symbols(), &[sym(1), sym(2), sym(4)]);
        assert_eq!(set.intersection(&other).symbols(), &[sym(1)]);
        assert!(SymbolSet::new(5, [sym(1)]).is_subset(&set));
    }

    #[test]
    fn distribution_independence() {
        // The paper: Sigma_1 = {L1, L4, H1}, Sigma_2 = {L2, H1}.
        let (l1, l4, h1, l2) = (sym(0), sym(1), sym(2), sym(3));
        let d = Distribution::new(
            4,
            vec![SymbolSet::new(4, [l1, l4, h1]), SymbolSet::new(4, [l2, h1])],
        )
        .unwrap();
        assert!(d.independent(l1, l2));
        assert!(!d.independent(l1, l4));
        assert!(!d.independent(h1, l2));
        assert!(!d.independent(l1, l1));
        assert!(d.is_shared(h1));
        assert_eq!(
            Distribution::new(4, vec![SymbolSet::new(4, [l1])]).unwrap_err(),
            DistributionError::Uncovered(l4)
        );
    }
}
