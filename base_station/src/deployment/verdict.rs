//! The verdict of a run, sans-IO: the one machine that says what a run of
//! the team did against its task, for every run the product judges (a
//! simulated run, `crate::simulation::judge`; a deployed one, the
//! station's [`Judge`](super::Judge); its live view and its replan report
//! read what this machine holds).
//!
//! Input: each car's events in its own order (`robot`, `seq`, `at_us`,
//! [`EventKind`], as a car says them and the simulator logs them) and the
//! periods a car was down. Output: the team's word ([`Letter`]s), the
//! task's state after each letter ([`TaskTrack`]), typed safety
//! [`Violation`]s and, once it can be said, a [`Finding`] and its
//! [`Verdict`].
//!
//! The rules, once:
//! - A service starts a letter of the word; a shared request's occurrence
//!   is one letter, at its first owner's start. Letters are ordered by
//!   their start (then by robot).
//! - A shared service is safe when every owner had reached its meeting
//!   step for that occurrence at or before the service began, and no
//!   owner was down then (unless it began its own part of the service in
//!   that time: it was cut off from the station, not down).
//! - The word is judged by derivatives of the task as letters settle: it
//!   has left the task when no continuation can be accepted.
//! - When every car is done and nothing is pending, the task accepts the
//!   word or rejects it.
//!
//! When letters settle is the caller's: a simulator knows every event at
//! the end ([`Ripe::All`]); a station over a network holds a letter back
//! until its owners' reports had time to come ([`Ripe::After`]).

use std::hash::{Hash, Hasher};

use shared_proto::deploy::EventKind;
use shared_proto::table::{Action, Step};

use crate::automata::Symbol;
use crate::automata::derive::{TermId, Terms};
use crate::automata::regex::Ast;
use crate::mission::Mission;

/// The judgement of a run, simulated or deployed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every car finished, no shared request was serviced unsafely, and
    /// the task accepts the team's word.
    Satisfied,
    /// A shared request was serviced before all its owners were there or
    /// while one was down, the word left the task's language, or every car
    /// finished and the task rejects the word.
    Violated,
    /// The team stopped making progress.
    Deadlock,
    /// The time limit passed.
    Timeout,
    /// The station aborted a deployed run (a car restarted where the plan
    /// cannot be resumed, or refused its re-flash).
    Aborted,
}

impl Verdict {
    /// The verdict's name, as the JSON and every summary spell it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Satisfied => "satisfied",
            Verdict::Violated => "violated",
            Verdict::Deadlock => "deadlock",
            Verdict::Timeout => "timeout",
            Verdict::Aborted => "aborted",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a run is judged against: the mission (its requests' owners, its
/// names), the task, and each robot's table steps (where it meets).
#[derive(Clone, Copy, Debug)]
pub struct Rules<'a> {
    /// The mission.
    pub mission: &'a Mission,
    /// The task.
    pub task: &'a Ast,
    /// Each robot's strategy table, step by step.
    pub steps: &'a [Vec<Step>],
}

impl<'a> Rules<'a> {
    /// The step of robot `robot`'s table where it meets for `occurrence`
    /// of shared request `request`.
    pub fn meeting_step(&self, robot: usize, request: u16, occurrence: u16) -> Option<usize> {
        self.steps.get(robot)?.iter().position(|st| {
            matches!(st.action, Action::WaitAndLeave { request: r, occurrence: o, .. }
                if r == request && o == occurrence)
        })
    }

    /// Whether everything robot `robot`'s event names exists: its step in
    /// the robot's table (a start or a give-up may name the end of it),
    /// its vertex in the city, its request in the mission. Checked at the
    /// boundary: a car (a broken one, or a stolen one that signs what it
    /// likes) cannot make the station index past what it holds.
    pub fn fits(&self, robot: usize, kind: &EventKind) -> bool {
        let steps = self.steps.get(robot).map_or(0, Vec::len);
        let step = |s: u16| usize::from(s) < steps;
        let vertex = |v: u16| usize::from(v) < self.mission.city.len();
        let request = |r: u16| usize::from(r) < self.mission.alphabet.len();
        match *kind {
            EventKind::Started { step: s } | EventKind::GaveUp { step: s } => {
                usize::from(s) <= steps
            }
            EventKind::Reached { step: s, vertex: v }
            | EventKind::StepTimeout { step: s, vertex: v } => step(s) && vertex(v),
            EventKind::ServiceStart { request: r, .. } | EventKind::ServiceEnd { request: r } => {
                request(r)
            }
            EventKind::Done | EventKind::Aborted => true,
        }
    }

    /// Robot `robot`'s name (`?` past the team).
    pub fn name(&self, robot: usize) -> &'a str {
        self.mission.robots.get(robot).map_or("?", |r| r.name.as_str())
    }

    /// Request `r`'s name (`?` past the alphabet).
    pub fn request_name(&self, r: u16) -> &'a str {
        self.mission.alphabet.names().get(usize::from(r)).map_or("?", String::as_str)
    }

    /// The owners of request `r` (none past the alphabet).
    fn owners(&self, r: u16) -> &'a [usize] {
        Symbol::new(usize::from(r)).map_or(&[], |s| self.mission.distribution.owners(s))
    }
}

/// One service begun, a letter of the team's word once it settles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Letter {
    /// When it began (the car's clock, µs).
    pub at_us: u64,
    /// The robot that began it.
    pub robot: usize,
    /// Its step in the robot's table (the last one reached).
    pub step: u16,
    /// Where: the vertex of that step (the robot's start before any).
    pub vertex: u16,
    /// The request.
    pub request: u16,
    /// For a shared request, its occurrence (from 0).
    pub occurrence: Option<u16>,
    /// The number of the robot's event that began it.
    pub seq: u32,
}

impl Letter {
    /// `C1 serviced H1 (occurrence 1)`, or `C1 serviced L4`.
    fn served(&self, rules: &Rules<'_>) -> String {
        let (who, what) = (rules.name(self.robot), rules.request_name(self.request));
        match self.occurrence {
            Some(k) => format!("{who} serviced {what} (occurrence {})", k + 1),
            None => format!("{who} serviced {what}"),
        }
    }

    /// `event #5 of C1`.
    fn event(&self, rules: &Rules<'_>) -> String {
        format!("event #{} of {}", self.seq, rules.name(self.robot))
    }
}

/// Why a shared service was unsafe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Violation {
    /// It began before owner `absent` had reached its meeting step.
    Early {
        /// The service.
        letter: Letter,
        /// The owner that was not there.
        absent: usize,
    },
    /// It began while owner `down` was down (its liveliness gone, and not
    /// serving its part).
    WhileDown {
        /// The service.
        letter: Letter,
        /// The owner that was down.
        down: usize,
    },
}

impl Violation {
    /// The service that was unsafe.
    pub fn letter(&self) -> &Letter {
        match self {
            Violation::Early { letter, .. } | Violation::WhileDown { letter, .. } => letter,
        }
    }

    /// The violation in words: `C1 serviced H1 (occurrence 1) before C2
    /// was there (event #5 of C1)`.
    pub fn text(&self, rules: &Rules<'_>) -> String {
        let l = self.letter();
        let why = match *self {
            Violation::Early { absent, .. } => format!("before {} was there", rules.name(absent)),
            Violation::WhileDown { down, .. } => format!("while {} was down", rules.name(down)),
        };
        format!("{} {why} ({})", l.served(rules), l.event(rules))
    }
}

/// What the machine found of a run, once it can be said.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Finding {
    /// A shared service was unsafe (the first one found).
    Unsafe(Violation),
    /// The word left the task's language at this letter: no continuation
    /// is accepted.
    LeftTask(Letter),
    /// Every car finished and the task accepts the word.
    Accepted,
    /// Every car finished and the task rejects the word.
    Rejected,
}

impl Finding {
    /// The verdict it gives.
    pub fn verdict(&self) -> Verdict {
        match self {
            Finding::Accepted => Verdict::Satisfied,
            _ => Verdict::Violated,
        }
    }

    /// The finding in words, for `referee`'s run.
    pub fn text(&self, referee: &Referee<'_>) -> String {
        let rules = &referee.rules;
        match self {
            Finding::Unsafe(v) => v.text(rules),
            Finding::LeftTask(l) => {
                let names: Vec<&str> =
                    referee.word.iter().map(|s| rules.request_name(s.request)).collect();
                format!(
                    "the team's word {} left the task's language ({} serving {}, {})",
                    names.join(" "),
                    rules.name(l.robot),
                    rules.request_name(l.request),
                    l.event(rules)
                )
            }
            Finding::Accepted => "every car finished and the task accepts the word".to_owned(),
            Finding::Rejected => "every car finished but the task rejects the word".to_owned(),
        }
    }
}

/// The task's state along a word, by derivatives of the task: the state
/// after each prefix, the empty one first.
#[derive(Clone, Debug)]
pub struct TaskTrack {
    terms: Terms,
    states: Vec<TermId>,
}

impl TaskTrack {
    /// The task's start, no letter yet.
    pub fn new(task: &Ast) -> TaskTrack {
        let (terms, q) = crate::synthesis::task_automaton::terms_of(task);
        TaskTrack { terms, states: vec![q] }
    }

    /// `true` when the task accepts `word` (by derivatives).
    pub fn accepts(task: &Ast, word: &[Symbol]) -> bool {
        let (mut terms, q) = crate::synthesis::task_automaton::terms_of(task);
        terms.accepts(q, word)
    }

    /// The state after one more letter.
    pub fn push(&mut self, a: Symbol) {
        let q = self.terms.derive(self.state(), a);
        self.states.push(q);
    }

    /// Back to the start (the word is judged again).
    fn restart(&mut self) {
        self.states.truncate(1);
    }

    /// Letters taken.
    pub fn len(&self) -> usize {
        self.states.len() - 1
    }

    /// `true` before the first letter.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn state(&self) -> TermId {
        self.states[self.states.len() - 1]
    }

    /// Whether the task accepts the word so far.
    pub fn accepting(&self) -> bool {
        self.terms.nullable(self.state())
    }

    /// Whether no continuation of the word is accepted.
    pub fn dead(&self) -> bool {
        self.terms.is_empty_language(self.state())
    }

    /// The state after the first `k` letters, named by what is left of the
    /// task (`L5 & H1`; `()` once it is done, `∅` once it cannot be), and
    /// whether it accepts.
    pub fn state_after(&self, k: usize, alphabet: &crate::automata::Alphabet) -> (String, bool) {
        let q = self.states[k.min(self.states.len() - 1)];
        let text = crate::synthesis::task_automaton::residual_text(&self.terms, q, alphabet);
        (text, self.terms.nullable(q))
    }
}

/// When pending letters settle ([`Referee::settle`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ripe {
    /// Every event of the run is in: every letter settles.
    All,
    /// Events travel over a network: a letter settles at `now_us` once it
    /// is `hold_us` old and every other owner's own events have caught up
    /// with it, or once it is `patience_us` old; every letter settles once
    /// every car is done.
    After {
        /// The time now (µs).
        now_us: u64,
        /// How long a letter is held back at least.
        hold_us: u64,
        /// How long at most.
        patience_us: u64,
    },
}

/// What the machine knows of one robot.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
struct Record {
    /// The last step reached, and its vertex (kept across restarts: the
    /// resume point of any number of crashes).
    reached: Option<(u16, u16)>,
    /// A service ended after `reached`.
    ended: bool,
    /// Its plan is done (or it has no part in the run).
    done: bool,
    /// When it was down, from and to (µs, `u64::MAX` while it still is).
    down: Vec<(u64, u64)>,
}

/// The verdict machine of one run. See the module's documentation. It
/// clones, and hashes what it believes (not its rules), for model
/// checking.
#[derive(Clone, Debug)]
pub struct Referee<'a> {
    rules: Rules<'a>,
    cars: Vec<Record>,
    /// Every event taken: robot, time, what.
    events: Vec<(usize, u64, EventKind)>,
    /// Services begun, not yet settled.
    pending: Vec<Letter>,
    /// The word settled so far.
    word: Vec<Letter>,
    violations: Vec<Violation>,
    /// The task's state along `word` (derived as far as it was judged).
    task: TaskTrack,
}

impl Hash for Referee<'_> {
    fn hash<H: Hasher>(&self, h: &mut H) {
        (&self.cars, &self.events, &self.pending, &self.word, &self.violations).hash(h);
        // The derivatives follow from the word judged so far.
        self.task.len().hash(h);
    }
}

impl<'a> Referee<'a> {
    /// The machine of a run under `rules`, nothing seen yet.
    pub fn new(rules: Rules<'a>) -> Referee<'a> {
        Referee {
            cars: vec![Record::default(); rules.mission.robots.len()],
            events: Vec::new(),
            pending: Vec::new(),
            word: Vec::new(),
            violations: Vec::new(),
            task: TaskTrack::new(rules.task),
            rules,
        }
    }

    /// What it judges by.
    pub fn rules(&self) -> &Rules<'a> {
        &self.rules
    }

    /// Robot `robot` has no part in the run (lost before it): it counts as
    /// done.
    pub fn excuse(&mut self, robot: usize) {
        if let Some(c) = self.cars.get_mut(robot) {
            c.done = true;
        }
    }

    /// Takes robot `robot`'s event number `seq`, of its time `at_us`, in
    /// the robot's order. An event that does not [fit](Rules::fits) the
    /// rules is not taken: `false`.
    pub fn take(&mut self, robot: usize, seq: u32, at_us: u64, kind: EventKind) -> bool {
        if robot >= self.cars.len() || !self.rules.fits(robot, &kind) {
            return false;
        }
        self.events.push((robot, at_us, kind));
        let c = &mut self.cars[robot];
        match kind {
            EventKind::Reached { step, vertex } => {
                c.reached = Some((step, vertex));
                c.ended = false;
            }
            EventKind::ServiceStart { request, occurrence } => {
                let start = self.rules.mission.robots[robot].start.to_u16();
                let (step, vertex) = c.reached.unwrap_or((0, start));
                self.pending.push(Letter { at_us, robot, step, vertex, request, occurrence, seq });
            }
            EventKind::ServiceEnd { .. } => c.ended = true,
            EventKind::Done => c.done = true,
            EventKind::Started { .. }
            | EventKind::StepTimeout { .. }
            | EventKind::GaveUp { .. }
            | EventKind::Aborted => {}
        }
        true
    }

    /// Robot `robot` went down at `at_us` (its liveliness gone).
    pub fn went_down(&mut self, robot: usize, at_us: u64) {
        if let Some(c) = self.cars.get_mut(robot).filter(|c| !is_down(c)) {
            c.down.push((at_us, u64::MAX));
        }
    }

    /// Robot `robot` came back at `at_us`.
    pub fn came_up(&mut self, robot: usize, at_us: u64) {
        if let Some(last) = self.cars.get_mut(robot).and_then(|c| c.down.last_mut()) {
            if last.1 == u64::MAX {
                last.1 = at_us;
            }
        }
    }

    /// Whether robot `robot` is down now.
    pub fn is_down(&self, robot: usize) -> bool {
        self.cars.get(robot).is_some_and(is_down)
    }

    /// Since when robot `robot` is down, if it is.
    pub fn down_since(&self, robot: usize) -> Option<u64> {
        let c = self.cars.get(robot)?;
        c.down.last().filter(|p| p.1 == u64::MAX).map(|p| p.0)
    }

    /// Each robot's down periods, from and to (µs, `u64::MAX` while it
    /// still is), in order.
    pub fn down(&self) -> Vec<Vec<(u64, u64)>> {
        self.cars.iter().map(|c| c.down.clone()).collect()
    }

    /// Whether robot `robot`'s plan is done (or it has no part).
    pub fn done(&self, robot: usize) -> bool {
        self.cars.get(robot).is_some_and(|c| c.done)
    }

    /// Whether every robot's plan is done.
    pub fn everyone_done(&self) -> bool {
        self.cars.iter().all(|c| c.done)
    }

    /// The last step robot `robot` reached, and its vertex.
    pub fn reached(&self, robot: usize) -> Option<(u16, u16)> {
        self.cars.get(robot)?.reached
    }

    /// Whether robot `robot` ended a service after the step it reached.
    pub fn ended(&self, robot: usize) -> bool {
        self.cars.get(robot).is_some_and(|c| c.ended)
    }

    /// Every event taken, in the order taken: robot, time, what.
    pub fn events(&self) -> &[(usize, u64, EventKind)] {
        &self.events
    }

    /// The word settled so far.
    pub fn word(&self) -> &[Letter] {
        &self.word
    }

    /// The word's requests, by name.
    pub fn word_names(&self) -> Vec<String> {
        self.word.iter().map(|l| self.rules.request_name(l.request).to_owned()).collect()
    }

    /// The unsafe services found.
    pub fn violations(&self) -> &[Violation] {
        &self.violations
    }

    /// The unsafe services found, in words.
    pub fn violation_texts(&self) -> Vec<String> {
        self.violations.iter().map(|v| v.text(&self.rules)).collect()
    }

    /// Whether the task accepts the word settled so far.
    pub fn accepted(&mut self) -> bool {
        self.derive_word();
        self.task.accepting()
    }

    /// How many letters of the word the task's state was followed along
    /// (each [`settle`](Referee::settle) follows every settled letter).
    pub fn judged(&self) -> usize {
        self.task.len()
    }

    /// The task's state after the first `k` letters of the word, `k` at
    /// most [`judged`](Referee::judged) (see [`TaskTrack::state_after`]).
    pub fn state_after(&self, k: usize) -> (String, bool) {
        self.task.state_after(k, &self.rules.mission.alphabet)
    }

    /// Robot `robot` restarted inside its private service at step `step`:
    /// the service is done again from its start, so it leaves the word,
    /// which is judged again.
    pub fn redo_service(&mut self, robot: usize, step: u16) {
        self.pending.retain(|s| !(s.robot == robot && s.step == step));
        self.word.retain(|s| !(s.robot == robot && s.step == step));
        self.task.restart();
    }

    /// The robots that began their part of `occurrence` of shared request
    /// `request`.
    pub fn begun(&self, request: u16, occurrence: u16) -> Vec<usize> {
        self.pending
            .iter()
            .chain(&self.word)
            .filter(|s| s.request == request && s.occurrence == Some(occurrence))
            .map(|s| s.robot)
            .collect()
    }

    /// Whether a service has begun that has not settled.
    pub fn has_pending(&self) -> bool {
        !self.pending.is_empty()
    }

    /// When the first pending letter may next ripen under
    /// [`Ripe::After`] with `hold_us` and `patience_us`, at `now_us`: its
    /// hold's end, or past it its patience's (other owners' events that
    /// let it ripen sooner are inputs, not time). `None` with nothing
    /// pending.
    pub fn ripens_at(&self, now_us: u64, hold_us: u64, patience_us: u64) -> Option<u64> {
        let first = self.pending.iter().min()?;
        let hold = first.at_us.saturating_add(hold_us);
        Some(if hold > now_us { hold } else { first.at_us.saturating_add(patience_us) })
    }

    /// Settles the letters that are ripe, in order of their start: each
    /// shared one is checked for safety (its violations kept), each joins
    /// the word once (a shared occurrence at its first owner's start). The
    /// violations found now, first first.
    pub fn settle(&mut self, ripe: Ripe) -> Vec<Violation> {
        let everyone_done = self.everyone_done();
        self.pending.sort();
        let n = match ripe {
            Ripe::All => self.pending.len(),
            Ripe::After { now_us, hold_us, patience_us } => self
                .pending
                .iter()
                .take_while(|s| {
                    everyone_done
                        || (s.at_us.saturating_add(hold_us) <= now_us && self.caught_up(s))
                        || s.at_us.saturating_add(patience_us) <= now_us
                })
                .count(),
        };
        let mut found = Vec::new();
        for s in self.pending.drain(..n).collect::<Vec<_>>() {
            found.extend(self.unsafe_service(&s));
            let dup = s.occurrence.is_some()
                && self.word.iter().any(|w| w.request == s.request && w.occurrence == s.occurrence);
            if !dup {
                self.word.push(s);
            }
        }
        self.violations.extend(&found);
        self.derive_word();
        found
    }

    /// What can be said of the run so far: the first unsafe service; else
    /// the word left the task; else, once every car is done and nothing is
    /// pending, whether the task accepts the word. `None` while the run
    /// can still go either way.
    pub fn finding(&mut self) -> Option<Finding> {
        if let Some(&v) = self.violations.first() {
            return Some(Finding::Unsafe(v));
        }
        self.derive_word();
        if self.task.dead() {
            if let Some(&l) = self.word.last() {
                return Some(Finding::LeftTask(l));
            }
        }
        if self.everyone_done() && self.pending.is_empty() {
            return Some(if self.task.accepting() { Finding::Accepted } else { Finding::Rejected });
        }
        None
    }

    /// The services done so far, in the order they began: a robot's
    /// service is done when it ended it or moved past its step, and a
    /// shared one when every owner's part is done (one under way when the
    /// team stopped, or with a robot that was lost, is not).
    pub fn served_so_far(&self) -> Vec<Symbol> {
        let rules = &self.rules;
        let part_done = |robot: usize, step: usize| {
            let c = &self.cars[robot];
            c.reached
                .is_some_and(|(k, _)| usize::from(k) > step || (usize::from(k) == step && c.ended))
        };
        let mut all: Vec<Letter> = self.word.iter().chain(&self.pending).copied().collect();
        all.sort();
        let mut seen: Vec<(u16, u16)> = Vec::new();
        let mut out = Vec::new();
        for s in all {
            let Some(sym) = Symbol::new(usize::from(s.request)) else { continue };
            let done = match s.occurrence {
                None => part_done(s.robot, usize::from(s.step)),
                Some(occ) => {
                    if seen.contains(&(s.request, occ)) {
                        continue;
                    }
                    seen.push((s.request, occ));
                    rules.owners(s.request).iter().all(|&o| {
                        rules.meeting_step(o, s.request, occ).is_some_and(|k| part_done(o, k))
                    })
                }
            };
            if done {
                out.push(sym);
            }
        }
        out
    }

    /// The task's state along the word, as far as it settled.
    fn derive_word(&mut self) {
        for k in self.task.len()..self.word.len() {
            if let Some(a) = Symbol::new(usize::from(self.word[k].request)) {
                self.task.push(a);
            }
        }
    }

    /// Whether every other owner of shared service `s` has said what it
    /// did up to `s`: its own start of that occurrence, or any event
    /// stamped later (a car's events arrive in order), or it is done or
    /// down. A private service has nobody to wait for.
    fn caught_up(&self, s: &Letter) -> bool {
        let Some(occ) = s.occurrence else { return true };
        self.rules.owners(s.request).iter().all(|&o| {
            o == s.robot
                || self.cars[o].done
                || is_down(&self.cars[o])
                || self.events.iter().any(|&(r, at, e)| {
                    r == o
                        && (at > s.at_us
                            || matches!(e, EventKind::ServiceStart { request, occurrence }
                                if request == s.request && occurrence == Some(occ)))
                })
        })
    }

    /// Why shared service `s` was unsafe: an owner had not reached its
    /// meeting step for that occurrence when it began, or was down. Empty
    /// when safe (and for a private service).
    fn unsafe_service(&self, s: &Letter) -> Vec<Violation> {
        let Some(occ) = s.occurrence else { return Vec::new() };
        let mut out = Vec::new();
        for &o in self.rules.owners(s.request) {
            let Some(k) = self.rules.meeting_step(o, s.request, occ) else { continue };
            let there = self.events.iter().any(|&(r, at, e)| {
                r == o
                    && at <= s.at_us
                    && matches!(e, EventKind::Reached { step, .. } if usize::from(step) == k)
            });
            if !there {
                out.push(Violation::Early { letter: *s, absent: o });
            }
            // Down as the station saw it (its token gone), unless it began
            // its part of this service in that time: then it was only cut
            // off from the station (a crashed or frozen process says
            // nothing while it is down).
            let serving_then = |from: u64, to: u64| {
                self.events.iter().any(|&(r, at, e)| {
                    r == o
                        && from <= at
                        && at < to
                        && matches!(e, EventKind::ServiceStart { request, occurrence }
                            if request == s.request && occurrence == Some(occ))
                })
            };
            if self.cars[o]
                .down
                .iter()
                .any(|&(from, to)| from <= s.at_us && s.at_us < to && !serving_then(from, to))
            {
                out.push(Violation::WhileDown { letter: *s, down: o });
            }
        }
        out
    }
}

fn is_down(c: &Record) -> bool {
    c.down.last().is_some_and(|p| p.1 == u64::MAX)
}

#[cfg(test)]
pub(crate) mod tests {
    //! The verdict machine on the paper's case: its tables' events made by
    //! a small scheduler of their own (a meeting starts when every owner
    //! is there), then faults put where a case needs them.

    use std::collections::HashMap;
    use std::path::Path;

    use shared_proto::deploy::EventKind;
    use shared_proto::table::{Action, Step};

    use super::{Finding, Referee, Ripe, Rules, Verdict, Violation};
    use crate::automata::regex::Ast;
    use crate::mission::Mission;
    use crate::task::Task;

    /// Every car's events of running `steps` from `start` (µs): steps a
    /// second apart, services half a second, a meeting when its last owner
    /// arrives; each robot's own events in order, all sorted by time.
    pub(crate) fn schedule(steps: &[Vec<Step>], start: u64) -> Vec<(usize, u64, EventKind)> {
        let n = steps.len();
        let mut t = vec![start; n];
        let mut k = vec![0usize; n];
        let mut waiting = vec![false; n];
        let mut arrived: HashMap<(u16, u16), Vec<(usize, u64)>> = HashMap::new();
        let mut out: Vec<(usize, u64, EventKind)> =
            (0..n).map(|i| (i, start, EventKind::Started { step: 0 })).collect();
        while let Some(i) =
            (0..n).filter(|&i| k[i] < steps[i].len() && !waiting[i]).min_by_key(|&i| t[i])
        {
            let st = steps[i][k[i]];
            t[i] += 1_000_000;
            out.push((i, t[i], EventKind::Reached { step: k[i] as u16, vertex: st.vertex }));
            match st.action {
                Action::None => k[i] += 1,
                Action::Serve { request } => {
                    out.push((i, t[i], EventKind::ServiceStart { request, occurrence: None }));
                    t[i] += 500_000;
                    out.push((i, t[i], EventKind::ServiceEnd { request }));
                    k[i] += 1;
                }
                Action::WaitAndLeave { request, occurrence, peers } => {
                    let here = arrived.entry((request, occurrence)).or_default();
                    here.push((i, t[i]));
                    waiting[i] = true;
                    if here.len() == (0..n).filter(|&r| peers.contains(r)).count() + 1 {
                        let at = here.iter().map(|h| h.1).max().unwrap_or(0);
                        for &(r, _) in here.iter() {
                            let occurrence = Some(occurrence);
                            out.push((r, at, EventKind::ServiceStart { request, occurrence }));
                            out.push((r, at + 500_000, EventKind::ServiceEnd { request }));
                            t[r] = at + 500_000;
                            k[r] += 1;
                            waiting[r] = false;
                        }
                    }
                }
            }
        }
        assert!(!waiting.contains(&true), "the plans deadlock in the schedule");
        out.extend((0..n).map(|i| (i, t[i], EventKind::Done)));
        out.sort_by_key(|e| e.1);
        out
    }

    /// The paper's case (`examples/rule_city`): its mission, task and
    /// plans.
    pub(crate) fn paper_case() -> (Mission, Task, crate::synthesis::Synthesis) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city");
        let mission = Mission::load(&dir.join("mission.toml")).expect("mission");
        let path = dir.join("task.re");
        let task = Task::for_mission(&path, Task::read(&path).expect("task"), &mission)
            .expect("task parses");
        let s = crate::synthesis::synthesize(&mission, &task, &Default::default()).expect("plans");
        (mission, task, s)
    }

    /// The paper's mission, its task and its tables' steps.
    fn paper() -> (Mission, Ast, Vec<Vec<Step>>) {
        let (mission, task, s) = paper_case();
        let steps = s.robots.iter().map(|p| p.steps.clone()).collect();
        (mission, task.ast, steps)
    }

    /// Feeds `events` (each robot's numbered in its order) to `r`.
    fn feed(r: &mut Referee<'_>, events: &[(usize, u64, EventKind)]) {
        let mut seq = vec![0u32; r.rules().mission.robots.len()];
        for &(i, at, kind) in events {
            assert!(r.take(i, seq[i], at, kind), "{kind:?} fits");
            seq[i] += 1;
        }
    }

    fn names(r: &Referee<'_>) -> String {
        r.word_names().join(" ")
    }

    #[test]
    fn a_run_as_planned_is_accepted_with_the_paper_s_word() {
        let (mission, task, steps) = paper();
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        feed(&mut r, &schedule(&steps, 0));
        assert!(r.settle(Ripe::All).is_empty());
        assert_eq!(r.finding(), Some(Finding::Accepted));
        assert_eq!(r.finding().map(|f| f.verdict()), Some(Verdict::Satisfied));
        // H1 once for its meeting, first of all; H2 once.
        let word = names(&r);
        assert!(word.starts_with("H1 "), "{word}");
        assert_eq!(word.matches("H1").count(), 1, "{word}");
        assert_eq!(word.matches("H2").count(), 1, "{word}");
        assert_eq!(r.word().len(), 6, "{word}");
        assert!(r.accepted());
        // The task's state along it: what is left, then done.
        assert_eq!(r.judged(), 6);
        assert!(!r.state_after(0).1);
        assert_eq!(r.state_after(6), ("()".to_owned(), true));
    }

    /// Whether `k` starts the first meeting for H1.
    fn starts_h1(mission: &Mission, k: EventKind) -> bool {
        let h1 = mission.alphabet.lookup("H1").expect("H1").index() as u16;
        matches!(k, EventKind::ServiceStart { request, occurrence: Some(0) } if request == h1)
    }

    /// The events of the paper's run with C1 starting its part of H1 (its
    /// meeting) 0.1 s before C2 arrived.
    fn early_h1(mission: &Mission, steps: &[Vec<Step>]) -> Vec<(usize, u64, EventKind)> {
        let mut ev = schedule(steps, 0);
        let c2_there = ev
            .iter()
            .find(|e| {
                e.0 == 1
                    && matches!(e.2, EventKind::Reached { step, .. }
                if matches!(steps[1][usize::from(step)].action, Action::WaitAndLeave { .. }))
            })
            .map(|e| e.1)
            .expect("C2 meets");
        for e in ev.iter_mut().filter(|e| e.0 == 0) {
            if starts_h1(mission, e.2) {
                e.1 = c2_there - 100_000;
            }
        }
        ev.sort_by_key(|e| e.1);
        ev
    }

    #[test]
    fn a_meeting_served_before_an_owner_arrived_is_unsafe_naming_both() {
        let (mission, task, steps) = paper();
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        feed(&mut r, &early_h1(&mission, &steps));
        let found = r.settle(Ripe::All);
        assert!(
            matches!(found.as_slice(), [Violation::Early { letter, absent: 1 }] if letter.robot == 0),
            "{found:?}"
        );
        let text = found[0].text(r.rules());
        assert!(text.starts_with("C1 serviced H1 (occurrence 1) before C2 was there (event #"));
        // The service happened: its letter is in the word, once.
        assert!(names(&r).starts_with("H1 "));
        assert_eq!(r.finding(), Some(Finding::Unsafe(found[0])));
        assert_eq!(r.violation_texts(), [text]);
    }

    #[test]
    fn a_meeting_served_while_an_owner_was_down_is_unsafe_unless_it_served_its_part() {
        let (mission, task, steps) = paper();
        let events = schedule(&steps, 0);
        let h1 =
            events.iter().find(|e| starts_h1(&mission, e.2)).map(|e| e.1).expect("H1 is served");
        // C2 down around the start of H1, its own start of it said after.
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        r.went_down(1, h1 - 1);
        r.came_up(1, h1 + 1);
        feed(&mut r, &events);
        let found = r.settle(Ripe::All);
        // C2 started its part in that time: cut off from the station, not
        // down; C1's start is the one the machine has doubts about only if
        // C2 said nothing then, which it did.
        assert!(found.is_empty(), "{found:?}");
        // Down from before H1 to after it, its own part begun after it
        // was back: C1's start of H1 was while C2 was down.
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        let mut moved = events.clone();
        for e in moved.iter_mut().filter(|e| e.0 == 1) {
            if starts_h1(&mission, e.2) {
                e.1 = h1 + 2;
            }
        }
        moved.sort_by_key(|e| e.1);
        r.went_down(1, h1 - 1);
        r.came_up(1, h1 + 1);
        feed(&mut r, &moved);
        let found = r.settle(Ripe::All);
        assert!(
            matches!(found.as_slice(), [Violation::WhileDown { letter, down: 1 }] if letter.robot == 0),
            "{found:?}"
        );
        assert!(found[0].text(r.rules()).contains("while C2 was down"));
        assert!(!r.is_down(1));
        r.went_down(1, h1 + 9);
        assert!(r.is_down(1));
        assert_eq!(r.down_since(1), Some(h1 + 9));
        assert_eq!(r.down()[1], [(h1 - 1, h1 + 1), (h1 + 9, u64::MAX)]);
    }

    #[test]
    fn a_word_that_leaves_the_task_is_found_at_its_letter() {
        let (mission, task, steps) = paper();
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        // C1 serves L1 first: the task begins with H1 or L4.
        let l1 = mission.alphabet.lookup("L1").expect("L1").index() as u16;
        assert!(r.take(0, 0, 0, EventKind::Started { step: 0 }));
        assert!(r.take(0, 1, 5, EventKind::ServiceStart { request: l1, occurrence: None }));
        assert!(r.settle(Ripe::All).is_empty());
        match r.finding() {
            Some(f @ Finding::LeftTask(l)) => {
                assert_eq!((l.robot, l.request, l.seq), (0, l1, 1));
                assert_eq!(f.verdict(), Verdict::Violated);
                let text = f.text(&r);
                assert_eq!(
                    text,
                    "the team's word L1 left the task's language (C1 serving L1, event #1 of C1)"
                );
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(r.state_after(1).0, "∅");
    }

    #[test]
    fn letters_held_back_settle_when_ripe_and_every_letter_once_all_are_done() {
        let (mission, task, steps) = paper();
        let events = schedule(&steps, 0);
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        // Only C1's events: its part of H1 waits for C2's to catch up.
        let c1: Vec<_> = events.iter().filter(|e| e.0 == 0).copied().collect();
        feed(&mut r, &c1);
        let h1 = c1.iter().find(|e| starts_h1(&mission, e.2)).map(|e| e.1).expect("C1 serves H1");
        let held = |now_us| Ripe::After { now_us, hold_us: 1_000, patience_us: 10_000_000 };
        r.settle(held(h1 + 2_000));
        assert!(r.word().is_empty(), "H1 waits for C2's events: {:?}", r.word());
        assert!(r.has_pending());
        // Past the patience it settles, what is missing being missing: C2
        // never said it was there.
        let found = r.settle(held(h1 + 10_000_000));
        assert!(names(&r).starts_with("H1"), "{}", names(&r));
        assert!(matches!(found.first(), Some(Violation::Early { absent: 1, .. })), "{found:?}");
        assert_eq!(r.finding(), Some(Finding::Unsafe(found[0])));
    }

    #[test]
    fn a_private_service_redone_after_a_restart_leaves_the_word_until_done_again() {
        let (mission, task, steps) = paper();
        let events = schedule(&steps, 0);
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        // Up to C1's first private service, begun.
        let cut = events
            .iter()
            .position(|e| {
                e.0 == 0 && matches!(e.2, EventKind::ServiceStart { occurrence: None, .. })
            })
            .expect("C1 serves alone")
            + 1;
        feed(&mut r, &events[..cut]);
        r.settle(Ripe::All);
        let before = r.word().len();
        let (step, _) = r.reached(0).expect("C1 moved");
        assert!(!r.ended(0));
        r.redo_service(0, step);
        assert_eq!(r.word().len(), before - 1);
        assert_eq!(r.judged(), 0, "the word is judged again from its start");
        assert_eq!(r.settle(Ripe::All), []);
        assert_eq!(r.judged(), before - 1);
    }

    #[test]
    fn an_event_naming_what_the_mission_does_not_hold_is_not_taken() {
        let (mission, task, steps) = paper();
        let mut r = Referee::new(Rules { mission: &mission, task: &task, steps: &steps });
        let past = steps[0].len() as u16;
        assert!(!r.take(0, 0, 0, EventKind::Reached { step: past, vertex: 0 }));
        assert!(!r.take(0, 0, 0, EventKind::Reached { step: 0, vertex: u16::MAX }));
        assert!(!r.take(0, 0, 0, EventKind::ServiceEnd { request: u16::MAX }));
        assert!(!r.take(9, 0, 0, EventKind::Done));
        assert!(r.take(0, 0, 0, EventKind::Started { step: past }));
        assert_eq!(r.events().len(), 1);
    }
}
