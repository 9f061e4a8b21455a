//! Replanning: what is left of a task after part of it was served, and
//! plans for the robots that are left.
//!
//! Given the services done so far (the served word, in the order the
//! station judged them), where each robot stands (or the vertex it is
//! driving to) and which robots are lost for good:
//!
//! 1. the residual task is the derivative of the task by the served word
//!    (`automata::derive`): exactly the words `w` with `served w` in L(A);
//! 2. the lost robots' symbols are erased from it (substituted by the empty
//!    language): their fixed requests, and the copies of capability
//!    requests whose team holds a lost robot, so what they would have
//!    served goes to other capable teams where the mission allows;
//! 3. what is left is synthesized by the usual pipeline for the same team,
//!    each robot starting where it stands. A lost robot serves nothing in
//!    the residual task, so its plan is empty and it is not flashed;
//! 4. the tables' wait-and-leave occurrences continue after those already
//!    served, and their plan hash is the residual's, so a new plan never
//!    passes for the old one.
//!
//! Every plan passes Theorem 1 against the residual task, so the served
//! word followed by any word of the team is a word of the task.
//! When the erasure leaves nothing, no plan can finish the task, and the
//! answer names the requests that only the lost robots could serve.

use std::path::Path;

use indexmap::IndexMap;
use serde::Deserialize;

use super::motion::MsEntry;
use super::*;
use crate::automata::derive::Terms;
use crate::diagnostic::InputError;
use shared_proto::table::Action;

/// What happened so far in a run: the input of a replan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    /// The services done, in order (symbols of [`Mission::alphabet`]).
    pub served: Vec<Symbol>,
    /// Per robot, where it stands or the vertex it is driving to (`None`:
    /// its start).
    pub at: Vec<Option<Vertex>>,
    /// Per robot, `true` when it is lost for good.
    pub lost: Vec<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProgress {
    #[serde(default)]
    served: Vec<String>,
    #[serde(default)]
    at: IndexMap<String, String>,
    #[serde(default)]
    lost: Vec<String>,
}

impl Progress {
    /// Nothing served, every robot at its start, none lost.
    pub fn start(mission: &Mission) -> Progress {
        let n = mission.robots.len();
        Progress { served: Vec::new(), at: vec![None; n], lost: vec![false; n] }
    }

    /// Reads a progress file (`compile --progress P.json`):
    /// `{"served": ["H1", "H3@C1+C2+C4"], "at": {"C1": "P2"}, "lost": ["C5"]}`.
    /// A served request is named as the station and `compile` name it: a
    /// request of fixed owners by its name, a capability request by its
    /// copy (`name@team`).
    ///
    /// # Errors
    /// Unreadable or malformed JSON, an unknown request, robot or vertex,
    /// a capability request named without its team (exit 2, located).
    pub fn load(path: &Path, mission: &Mission) -> Result<Progress, InputError> {
        let src = crate::diagnostic::read_text(path)?;
        Progress::parse(path, &src, mission)
    }

    /// Parses the progress text `src`, read from `path`.
    ///
    /// # Errors
    /// As for [`Progress::load`].
    pub fn parse(path: &Path, src: &str, mission: &Mission) -> Result<Progress, InputError> {
        let raw: RawProgress = serde_json::from_str(src).map_err(|e| {
            let offset = src
                .split_inclusive('\n')
                .take(e.line().saturating_sub(1))
                .map(str::len)
                .sum::<usize>()
                + e.column().saturating_sub(1);
            InputError::at(
                path,
                src,
                offset..offset,
                format!("invalid progress: {e}"),
                "here",
                None,
            )
        })?;
        // The place of a name in the file, for errors.
        let at_name = |name: &str, msg: String, label: &str| {
            let quoted = format!("\"{name}\"");
            let span = src.find(&quoted).map_or(0..0, |p| p..p + quoted.len());
            InputError::at(path, src, span, msg, label, None)
        };
        let robot = |name: &str| {
            mission.robot(name).ok_or_else(|| {
                at_name(name, format!("unknown robot `{name}`"), "not a robot of the mission")
            })
        };
        let mut p = Progress::start(mission);
        for name in &raw.served {
            let sym = match mission.alphabet.lookup(name) {
                Some(s) => s,
                None => {
                    let declared = mission.requests.names.lookup(name);
                    let by = declared
                        .and_then(|d| mission.requests.by[d.index()].as_ref().map(|c| (d, c)));
                    let msg = match by {
                        Some((d, c)) => format!(
                            "`{name}` is served by any {} robot(s) that can `{}`: name the team that served it, e.g. `{}`",
                            c.count,
                            c.name,
                            mission.alphabet.name(mission.requests.copies[d.index()][0])
                        ),
                        None => format!("unknown request `{name}`"),
                    };
                    return Err(at_name(name, msg, "not a request of the mission"));
                }
            };
            p.served.push(sym);
        }
        for (r, v) in &raw.at {
            let i = robot(r)?;
            let vertex = mission.city.lookup(v).ok_or_else(|| {
                at_name(v, format!("robot `{r}` is at unknown vertex `{v}`"), "not a vertex")
            })?;
            if !mission.robots[i].may_enter(vertex) {
                return Err(at_name(
                    v,
                    format!("robot `{r}` is at `{v}`, which its avoid list forbids"),
                    "here",
                ));
            }
            p.at[i] = Some(vertex);
        }
        for r in &raw.lost {
            p.lost[robot(r)?] = true;
        }
        if p.lost.iter().all(|&l| l) {
            return Err(InputError::file(path, "every robot is lost: nobody is left to plan for"));
        }
        Ok(p)
    }

    /// The names of the robots lost for good, in team order.
    pub fn lost_names<'m>(&self, mission: &'m Mission) -> Vec<&'m str> {
        mission
            .robots
            .iter()
            .zip(&self.lost)
            .filter(|(_, l)| **l)
            .map(|(r, _)| r.name.as_str())
            .collect()
    }

    /// `mission` with every robot starting where it stands.
    pub fn placed(&self, mission: &Mission) -> Mission {
        let mut m = mission.clone();
        for (r, at) in m.robots.iter_mut().zip(&self.at) {
            if let Some(v) = at {
                r.start = *v;
            }
        }
        m
    }
}

/// `# at: C1=P2 C2=R3l ...`, where the robots of `m` start, for a plan's
/// source (and so its hash).
fn positions_line(m: &Mission) -> String {
    let mut line = String::from("# at:");
    for r in &m.robots {
        line.push_str(&format!(" {}={}", r.name, m.city.name(r.start)));
    }
    line.push('\n');
    line
}

/// Why there is no residual task.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ResidualError {
    /// The served word is not the beginning of any word of the task.
    #[error("the served word leaves the task at `{request}` (service {position} of the word)")]
    NotAPrefix {
        /// The request that left the task.
        request: String,
        /// Its position in the served word (1-based).
        position: usize,
    },
    /// What is left, written as an expression, passed the state bound.
    #[error(
        "what is left of the task, as an expression, has more than {0} nodes (raise --max-states)"
    )]
    TooLarge(usize),
}

/// What is left of a task: the same team with new starts, and the task
/// that remains for it.
#[derive(Clone, Debug)]
pub struct Residual {
    /// The mission with every robot starting where it stands.
    pub mission: Mission,
    /// The residual task, over `mission.alphabet`.
    pub task: Task,
}

/// The outcome of [`residual`].
#[derive(Clone, Debug)]
pub enum Left {
    /// A residual task to plan.
    Task(Box<Residual>),
    /// No word is left once the lost robots' requests are gone: these
    /// requests (symbols of the alphabet, each needed by every way the task
    /// could still be finished, or together when none is alone) only lost
    /// robots could serve.
    Impossible(Vec<Symbol>),
}

/// What is left of `task` after `progress`: the derivative by the served
/// word, without the lost robots' requests, for the team standing where it
/// stands.
///
/// # Errors
/// The served word leaves the task, or what is left of it, as an
/// expression, has more than `limit` nodes.
pub fn residual(
    mission: &Mission,
    task: &Task,
    progress: &Progress,
    limit: usize,
) -> Result<Left, ResidualError> {
    let mut terms = Terms::new();
    let (mut t, _) = terms.from_ast(&task.ast);
    for (k, &s) in progress.served.iter().enumerate() {
        t = terms.derive(t, s);
        if terms.is_empty_language(t) {
            return Err(ResidualError::NotAPrefix {
                request: mission.alphabet.name(s).to_owned(),
                position: k + 1,
            });
        }
    }
    let rest = terms
        .to_ast(t, limit)
        .map_err(|e| ResidualError::TooLarge(e.0))?
        .expect("a non-empty derivative");
    let gone = |s: Symbol| mission.distribution.owners(s).iter().any(|&i| progress.lost[i]);
    let erase = |ast: &crate::automata::regex::Ast, drop: &dyn Fn(Symbol) -> bool| {
        if !ast.uses_logic() {
            return ast.substitute(|s| if drop(s) { vec![] } else { vec![s] });
        }
        // A formula's words without the dropped requests: substituting ∅
        // under a complement would add words, so intersect instead, and
        // look for a word (within a bound; past it, the synthesis judges).
        let keep: Vec<Symbol> = mission.alphabet.symbols().filter(|&s| !drop(s)).collect();
        let left = ast.and(&crate::automata::regex::Ast::words_over(&keep));
        let (mut terms, t) = super::task_automaton::terms_of(&left);
        (!super::task_automaton::certainly_empty(&left, &mut terms, t, &keep)).then_some(left)
    };
    let Some(left) = erase(&rest, &gone) else {
        // Which of the lost robots' requests every remaining way needs.
        let mut theirs: Vec<Symbol> = rest
            .nodes()
            .iter()
            .filter_map(|n| match n.kind() {
                crate::automata::regex::NodeKind::Symbol(s) if gone(*s) => Some(*s),
                _ => None,
            })
            .collect();
        theirs.sort_unstable();
        theirs.dedup();
        let alone: Vec<Symbol> =
            theirs.iter().copied().filter(|&x| erase(&rest, &|s| s == x).is_none()).collect();
        return Ok(Left::Impossible(if alone.is_empty() { theirs } else { alone }));
    };
    let m = progress.placed(mission);
    let mut source = task.source.clone();
    source.push_str("\n# replanned after: ");
    source.push_str(&mission.alphabet.format_word(&progress.served));
    source.push_str(&format!("\n# lost: {}\n", progress.lost_names(mission).join(" ")));
    source.push_str(&positions_line(&m));
    Ok(Left::Task(Box::new(Residual { mission: m, task: Task { source, ast: left } })))
}

/// A replan: the residual synthesis, with tables that continue the run.
#[derive(Clone, Debug)]
pub struct Replan {
    /// The residual mission and task, when something is left to plan.
    pub residual: Option<Residual>,
    /// The synthesis of the residual task (status, plans, tables). Its
    /// plans are for every robot of the team; a lost robot's is empty.
    pub synthesis: Synthesis,
}

/// Plans what is left of `task` after `progress` ([`residual`]), for the
/// robots that are left, with every wait-and-leave occurrence numbered
/// after the occurrences already served.
///
/// # Errors
/// As for [`synthesize`]. A served word that leaves the task is bad input,
/// not a failure of the synthesis: it is the inner `Err`.
pub fn replan(
    mission: &Mission,
    task: &Task,
    progress: &Progress,
    config: &Config,
) -> Result<Result<Replan, ResidualError>, SynthesisError> {
    let left = match residual(mission, task, progress, config.max_states) {
        Ok(l) => l,
        Err(ResidualError::TooLarge(n)) => {
            return Err(SynthesisError::Residual(ResidualError::TooLarge(n)));
        }
        Err(e) => return Ok(Err(e)),
    };
    let r = match left {
        Left::Impossible(needs) => {
            let hash = strategy::plan_hash(&mission.source, &task.source);
            // Certain: a request only the lost robots could serve is left.
            let status = Status::NoSolutionExists;
            let mut s =
                Synthesis::unsolved(status, empty_automata(mission), hash, config.objective);
            s.reason = Some(unservable(mission, progress, &needs));
            return Ok(Ok(Replan { residual: None, synthesis: s }));
        }
        Left::Task(r) => *r,
    };
    let mut s = synthesize(&r.mission, &r.task, config)?;
    if s.status == Status::Ok {
        let mut done = vec![0u16; mission.alphabet.len()];
        for &x in &progress.served {
            done[x.index()] = done[x.index()].saturating_add(1);
        }
        let hash = s.plan_hash;
        for (i, p) in s.robots.iter_mut().enumerate() {
            for step in &mut p.steps {
                if let Action::WaitAndLeave { request, occurrence, .. } = &mut step.action {
                    *occurrence = occurrence.saturating_add(done[usize::from(*request)]);
                }
            }
            p.table = encode_table(&r.mission, hash, i, &p.steps)?;
        }
    }
    Ok(Ok(Replan { residual: Some(r), synthesis: s }))
}

/// Where the team goes when nothing that is left can be done: every robot
/// that is not lost drives from where it stands to the nearest parking lot
/// it may enter (it stays where it is when it is in one, or when none is
/// reachable), serving nothing. The mission with those starts, the task
/// `()` (so a run of these tables is judged done when every car parked),
/// and one table per robot, all under one plan hash of their own.
///
/// # Errors
/// A table that does not fit the format.
pub fn park(
    mission: &Mission,
    progress: &Progress,
) -> Result<(Mission, Task, Vec<Vec<u8>>), SynthesisError> {
    let m = progress.placed(mission);
    let source =
        format!("# park: nothing that is left of the task can be done\n{}", positions_line(&m));
    let task = Task { source, ast: crate::automata::regex::Ast::epsilon() };
    let hash = strategy::plan_hash(&m.source, &task.source);
    let mut tables = Vec::new();
    for i in 0..m.robots.len() {
        let plan: Vec<MsEntry> = if progress.lost.get(i).copied().unwrap_or(false) {
            vec![MsEntry::Visit(m.robots[i].start)]
        } else {
            nearest_lot(&m, i).into_iter().map(MsEntry::Visit).collect()
        };
        let steps = strategy::steps(&m, &m.distribution, i, &plan, &[]);
        tables.push(encode_table(&m, hash, i, &steps)?);
    }
    Ok((m, task, tables))
}

/// The shortest path (by edge length) from robot `i`'s start to the
/// nearest parking lot it may enter; just its start when it is in one or
/// none is reachable. Among lots equally near, the lowest vertex id.
fn nearest_lot(m: &Mission, i: usize) -> Vec<Vertex> {
    let r = &m.robots[i];
    let city = &m.city;
    let (dist, prev) = super::motion::distances(m, r.start, |v| r.may_enter(v));
    let lot = |v: &Vertex| city.kind(*v) == crate::mission::VertexKind::Lot;
    let goal = if lot(&r.start) {
        r.start
    } else {
        city.vertices()
            .filter(|v| lot(v) && dist[v.index()] != u64::MAX)
            .min_by_key(|v| (dist[v.index()], *v))
            .unwrap_or(r.start)
    };
    let mut path = vec![goal];
    while let Some(p) = prev[path[path.len() - 1].index()] {
        path.push(p);
    }
    path.reverse();
    path
}

/// Automata for a synthesis that built none.
fn empty_automata(mission: &Mission) -> Automata {
    let none = || Dfa::word(mission.alphabet.full_set(), &[]);
    Automata {
        global: None,
        projected: mission.robots.iter().map(|_| none()).collect(),
        implementable: mission.robots.iter().map(|_| none()).collect(),
        built_on_demand: vec![false; mission.robots.len()],
        product: None,
        ag: None,
    }
}

/// "H3 can no longer be served: ..." for requests only lost robots could
/// serve.
fn unservable(mission: &Mission, progress: &Progress, needs: &[Symbol]) -> String {
    let names = |v: &[usize]| {
        v.iter().map(|&i| mission.robots[i].name.as_str()).collect::<Vec<_>>().join(", ")
    };
    let lost: Vec<usize> = (0..mission.robots.len()).filter(|&i| progress.lost[i]).collect();
    let each: Vec<String> = needs
        .iter()
        .map(|&s| {
            let origin = mission.requests.origin(s);
            let declared = mission.requests.names.name(origin);
            match &mission.requests.by[origin.index()] {
                None => format!("{declared} (served by {})", names(mission.distribution.owners(s))),
                Some(c) => {
                    let capable: Vec<usize> = (0..mission.robots.len())
                        .filter(|&i| mission.robots[i].can.contains(&c.name))
                        .collect();
                    format!(
                        "{declared} (served by {} of {} that can `{}`)",
                        c.count,
                        names(&capable),
                        c.name
                    )
                }
            }
        })
        .collect();
    format!(
        "with {} lost, what is left of the task can no longer be done: it needs {}",
        names(&lost),
        each.join(" and ")
    )
}
