//! The LTLf translation against an independent translator of the field:
//! `ltlf2dfa` (PyPI) over MONA (Debian's `mona`), on Dwyer's specification
//! patterns with their scopes and a few more (`testdata/ltlf/patterns.ltl`).
//! Under the one-request-per-step semantics (exactly one proposition holds
//! at each position), MONA's automaton read on one-hot letters must accept
//! the same non-empty runs as ours, and its minimal automaton (on runs,
//! which are never empty here) must have as many states as ours.
//!
//! Needs `python3` with `ltlf2dfa` and `mona` on PATH, which `.ci/run`
//! installs; run with `--features ltlf2dfa`.
#![cfg(feature = "ltlf2dfa")]

use std::collections::{HashMap, HashSet, VecDeque};
use std::path::Path;
use std::process::Command;

use rule_station::automata::{Alphabet, Dfa, Symbol};

const NAMES: [&str; 4] = ["p", "q", "r", "s"];

/// MONA's DFA: its free variables, accepting states and transitions with
/// their bit patterns (one character per variable, `X` for either).
struct Mona {
    vars: Vec<String>,
    accepting: HashSet<usize>,
    moves: Vec<(usize, String, usize)>,
}

impl Mona {
    fn parse(text: &str) -> Mona {
        let mut m = Mona { vars: Vec::new(), accepting: HashSet::new(), moves: Vec::new() };
        for line in text.lines() {
            if let Some(v) = line.strip_prefix("DFA for formula with free variables:") {
                m.vars = v.split_whitespace().map(str::to_lowercase).collect();
            } else if let Some(a) = line.strip_prefix("Accepting states:") {
                m.accepting = a.split_whitespace().map(|s| s.parse().unwrap()).collect();
            } else if let Some(t) = line.strip_prefix("State ") {
                // "State 1: 0X -> state 2"
                let (from, rest) = t.split_once(':').unwrap();
                let (bits, to) = rest.split_once("-> state").unwrap();
                m.moves.push((
                    from.trim().parse().unwrap(),
                    bits.trim().to_owned(),
                    to.trim().parse().unwrap(),
                ));
            }
        }
        assert!(!m.moves.is_empty(), "no transitions in MONA's output:\n{text}");
        m
    }

    /// The state after `state` on the letter where only request `name`
    /// holds (every variable 0 when the formula does not mention it).
    fn next(&self, state: usize, name: &str) -> usize {
        let bits: Vec<char> = self.vars.iter().map(|v| if v == name { '1' } else { '0' }).collect();
        let fits = |pat: &str| {
            pat.len() == bits.len() && pat.chars().zip(&bits).all(|(p, b)| p == 'X' || p == *b)
        };
        self.moves
            .iter()
            .find(|(f, pat, _)| *f == state && (self.vars.is_empty() || fits(pat)))
            .map(|m| m.2)
            .unwrap_or_else(|| panic!("MONA state {state} has no move for {name}"))
    }

    /// ltlf2dfa's initial state: MONA's state 0 moves to it on anything.
    fn start(&self) -> usize {
        self.moves.iter().find(|m| m.0 == 0).map(|m| m.2).unwrap()
    }
}

/// The number of states of the minimal DFA of MONA's language on one-hot
/// letters, without the empty run, dead state not counted (Moore's
/// partition refinement on the reachable states).
fn mona_minimal_states(m: &Mona) -> usize {
    // States: MONA's reachable states, plus a copy of the start that
    // rejects (runs are never empty).
    let start = usize::MAX;
    let of = |q: usize| if q == start { m.start() } else { q };
    let mut reach = vec![start];
    let mut seen: HashSet<usize> = reach.iter().copied().collect();
    let mut queue: VecDeque<usize> = reach.iter().copied().collect();
    while let Some(q) = queue.pop_front() {
        for n in NAMES {
            let r = m.next(of(q), n);
            if seen.insert(r) {
                reach.push(r);
                queue.push_back(r);
            }
        }
    }
    let accepting = |q: usize| q != start && m.accepting.contains(&q);
    let mut class: HashMap<usize, usize> =
        reach.iter().map(|&q| (q, usize::from(accepting(q)))).collect();
    loop {
        let mut sig: HashMap<(usize, Vec<usize>), usize> = HashMap::new();
        let mut next: HashMap<usize, usize> = HashMap::new();
        for &q in &reach {
            let key = (class[&q], NAMES.iter().map(|n| class[&m.next(of(q), n)]).collect());
            let len = sig.len();
            next.insert(q, *sig.entry(key).or_insert(len));
        }
        let stable = sig.len() == class.values().collect::<HashSet<_>>().len();
        class = next;
        if stable {
            break;
        }
    }
    // A class from which no accepting state is reachable is the dead one.
    let classes: HashSet<usize> = class.values().copied().collect();
    let live: HashSet<usize> = {
        let mut live: HashSet<usize> =
            reach.iter().filter(|&&q| accepting(q)).map(|q| class[q]).collect();
        loop {
            let before = live.len();
            for &q in &reach {
                if NAMES.iter().any(|n| live.contains(&class[&m.next(of(q), n)])) {
                    live.insert(class[&q]);
                }
            }
            if live.len() == before {
                break live;
            }
        }
    };
    if live.is_empty() { 1 } else { classes.iter().filter(|c| live.contains(c)).count() }
}

/// Our DFA and MONA's read the same non-empty runs: a walk of their
/// product. Returns whether MONA accepts the empty run.
fn same_runs(text: &str, ours: &Dfa, m: &Mona, alpha: &Alphabet) -> bool {
    let start = (ours.start(), m.start());
    let mut seen = HashSet::from([start]);
    let mut queue = VecDeque::from([(start, Vec::<&str>::new())]);
    while let Some(((q, r), word)) = queue.pop_front() {
        if !word.is_empty() {
            assert_eq!(
                ours.is_accepting(q),
                m.accepting.contains(&r),
                "`{text}` on {word:?}: rule-station and ltlf2dfa disagree"
            );
        }
        for n in NAMES {
            let s: Symbol = alpha.lookup(n).unwrap();
            let pair = (ours.next(q, s).unwrap(), m.next(r, n));
            if seen.insert(pair) {
                let mut w = word.clone();
                w.push(n);
                queue.push_back((pair, w));
            }
        }
    }
    m.accepting.contains(&m.start())
}

#[test]
fn the_patterns_translate_as_ltlf2dfa_and_mona_translate_them() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/ltlf");
    let patterns = dir.join("patterns.ltl");
    let out = Command::new("timeout")
        .arg("300")
        .arg("python3")
        .arg(dir.join("ltlf2dfa_mona.py"))
        .arg(&patterns)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "ltlf2dfa failed: {}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    let source = std::fs::read_to_string(&patterns).unwrap();
    let lines: Vec<&str> = source.lines().collect();
    let alpha = Alphabet::new(NAMES).unwrap();
    let mut compared = 0;
    let mut eps = Vec::new();
    for block in stdout.split("=== ").filter(|b| !b.trim().is_empty()) {
        let (number, dfa_text) = block.split_once('\n').unwrap();
        let number: usize = number.trim().parse().unwrap();
        let text = lines[number - 1].split('#').next().unwrap().trim();
        let ast = rule_station::automata::ltlf::parse(text, &alpha)
            .unwrap_or_else(|e| panic!("line {number}: `{text}`: {e}"));
        let ours = rule_station::automata::compile::min_dfa(&ast, &alpha).unwrap();
        let mona = Mona::parse(dfa_text);
        if same_runs(text, &ours, &mona, &alpha) {
            eps.push(number);
        }
        assert_eq!(
            ours.live_state_count(),
            mona_minimal_states(&mona),
            "line {number}: `{text}`: minimal DFA sizes differ"
        );
        compared += 1;
    }
    assert!(compared >= 30, "only {compared} formulas compared");
    // ltlf2dfa also answers for the empty run, which is no run here: a
    // pattern that holds vacuously (G !p) accepts it there.
    assert!(!eps.is_empty(), "ltlf2dfa accepted the empty run for none of them");
}
