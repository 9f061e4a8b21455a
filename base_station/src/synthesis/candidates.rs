//! What a word search does with each word it finds, for both
//! constructions (the explicit one's walk of A_G or of L(A) ∩ L(||A_i^E),
//! and the on-demand search of [`super::search`]): one visitor, one count
//! of candidates, one set of reasons for no plan.
//!
//! A word is a *candidate* when its set of local words (its service plans)
//! is new, its whole trace is in L(A) (given when the construction proves
//! it, checked otherwise), and its meetings can be arranged. The objective
//! compares up to `--candidates` candidates; [`Candidates::compared`]
//! counts them, the same way on both paths.

use std::collections::HashSet;

use super::search::Visit;
use super::{Config, Objective, PlanOut, Quality, better, estimate, local_words, plans};
use crate::automata::Symbol;
use crate::automata::trace::TraceWitness;
use crate::mission::Mission;

/// Whether a word's whole trace is in L(A).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Trace {
    /// Every interleaving the team can produce from its plans is accepted.
    Inside,
    /// This member of the trace is not.
    Leaves(Vec<Symbol>),
    /// The check ran out of its budget.
    Undecided,
}

/// The plans found, and the first ones when the objective chose others.
pub(super) struct Found {
    /// The estimated quality of the chosen plans.
    pub quality: Quality,
    /// The chosen word.
    pub word: Vec<Symbol>,
    /// Its plans.
    pub plans: Vec<PlanOut>,
    /// The first candidate (the paper's arbitrary choice), when another
    /// was chosen.
    pub baseline: Option<(Quality, Vec<Symbol>)>,
}

/// The words a search handed over, judged.
#[derive(Default)]
pub(super) struct Candidates {
    seen: HashSet<Vec<Vec<Symbol>>>,
    best: Option<(Quality, Vec<Symbol>, Vec<PlanOut>)>,
    first: Option<(Quality, Vec<Symbol>)>,
    meeting_failure: Option<String>,
    /// A word whose trace leaves the task, and the member that does.
    refuted: Option<(Vec<Symbol>, Vec<Symbol>)>,
    undecided: usize,
    compared: usize,
    /// Stop at the first plans, whatever the objective.
    pub first_only: bool,
}

impl Candidates {
    /// Judges word `w` (`trace` says whether its whole trace is in L(A);
    /// it is asked only of a word with new service plans): whether the
    /// search should stop, the objective having enough candidates.
    ///
    /// # Errors
    /// What `trace` fails with.
    pub fn judge<E>(
        &mut self,
        mission: &Mission,
        config: &Config,
        w: &[Symbol],
        trace: impl FnOnce(&[Symbol]) -> Result<Trace, E>,
    ) -> Result<Visit, E> {
        if !self.seen.insert(local_words(&mission.distribution, w)) {
            return Ok(Visit::Continue);
        }
        match trace(w)? {
            Trace::Inside => {}
            Trace::Leaves(member) => {
                self.refuted.get_or_insert_with(|| (w.to_vec(), member));
                return Ok(Visit::Continue);
            }
            Trace::Undecided => {
                self.undecided += 1;
                return Ok(Visit::Continue);
            }
        }
        match plans(mission, w) {
            Ok(p) => {
                let q = estimate(mission, w, &p, config);
                self.compared += 1;
                self.first.get_or_insert_with(|| (q, w.to_vec()));
                if self.best.as_ref().is_none_or(|(b, ..)| better(config.objective, &q, b)) {
                    self.best = Some((q, w.to_vec(), p));
                }
                Ok(if self.enough(config) { Visit::Stop } else { Visit::Continue })
            }
            Err(why) => {
                self.meeting_failure = Some(why);
                Ok(Visit::Continue)
            }
        }
    }

    /// Whether the objective has all the candidates it compares.
    pub fn enough(&self, config: &Config) -> bool {
        self.best.is_some()
            && (self.first_only
                || config.objective == Objective::Any
                || self.compared >= config.candidates)
    }

    /// Whether a word's meetings could not be arranged.
    pub fn has_meeting_failure(&self) -> bool {
        self.meeting_failure.is_some()
    }

    /// Whether plans were found.
    pub fn found_any(&self) -> bool {
        self.best.is_some()
    }

    /// The candidates compared.
    pub fn compared(&self) -> usize {
        self.compared
    }

    /// Words whose trace could not be checked within its budget.
    pub fn undecided(&self) -> usize {
        self.undecided
    }

    /// Forgets which service plans were seen (a search that merges fewer
    /// states looks at them again).
    pub fn forget_seen(&mut self) {
        self.seen.clear();
    }

    /// The length of the first candidate's word, 0 without one.
    pub fn first_len(&self) -> usize {
        self.first.as_ref().map_or(0, |(_, w)| w.len())
    }

    /// The chosen plans, if any.
    pub fn found(&mut self) -> Option<Found> {
        let (quality, word, plans) = self.best.take()?;
        let baseline = self.first.take().filter(|(_, fw)| *fw != word);
        Some(Found { quality, word, plans, baseline })
    }

    /// Why no plan came of the words judged, `limit` saying how far the
    /// search went: a meeting that cannot be arranged; else the task's
    /// witness of not being trace-closed (the explicit construction finds
    /// it); else a word the team can carry out whose trace leaves the
    /// task; else that no word of
    /// the task can be carried out (`closed`: the task is trace-closed) or
    /// keeps its independent services' orders inside the task.
    pub fn reason(
        &self,
        mission: &Mission,
        witness: Option<&TraceWitness>,
        closed: bool,
        limit: &str,
    ) -> String {
        let words = |w: &[Symbol]| mission.alphabet.format_word(w);
        match (&self.meeting_failure, &self.refuted, witness) {
            (Some(m), ..) => format!("{m}; no other word works either ({limit})"),
            (None, _, Some(w)) => format!(
                "the task is not trace-closed ({} accepted, {} not) and no trace-closed part of it is \
                 implementable; {limit}",
                words(&w.word),
                words(&w.swapped)
            ),
            (None, Some((w, cex)), None) => format!(
                "the team can carry out words of the task such as {}, but the task rejects {}, the \
                 same services in another order, which the robots cannot rule out (the order of \
                 requests that no robot serves both of is not theirs to keep); {limit}",
                words(w),
                words(cex)
            ),
            (None, None, None) if closed => {
                format!("no word of the task can be carried out by the team; {limit}")
            }
            (None, None, None) => format!(
                "no word of the task that the team can carry out keeps every order of its \
                 independent services inside the task; {limit}"
            ),
        }
    }
}
