//! Steps 8-11: from a word to plans: meeting places of the shared
//! occurrences, each robot's shortest MS plan, and the plans' estimated
//! quality for the objective.

use super::*;

/// `true` when `q` beats `best` under the objective (ties: the other measure).
pub(super) fn better(objective: Objective, q: &Quality, best: &Quality) -> bool {
    match objective {
        Objective::Any => false,
        Objective::Makespan => (q.makespan_s, q.distance_m) < (best.makespan_s, best.distance_m),
        Objective::Distance => (q.distance_m, q.makespan_s) < (best.distance_m, best.makespan_s),
    }
}

pub(super) type PlanOut = (Vec<MsEntry>, f64, Vec<u16>);

/// The team's makespan and distance for `plans` of `word`: each robot
/// drives at `config.speed` between its services, each service takes
/// `config.service`, and a shared service starts when its last owner
/// arrives (wait-and-leave). Evaluated along `word`, which orders every
/// robot's services consistently; any such order gives the same times.
pub fn estimate(mission: &Mission, word: &[Symbol], plans: &[PlanOut], config: &Config) -> Quality {
    let city = &mission.city;
    // legs[i][k]: metres robot i drives before its k-th service.
    let legs: Vec<Vec<f64>> = plans
        .iter()
        .map(|(ms, ..)| {
            let mut legs = Vec::new();
            let mut acc = 0.0;
            let mut last: Option<Vertex> = None;
            for e in ms {
                match *e {
                    MsEntry::Visit(v) => {
                        if let Some(u) = last {
                            acc += city.edge_length(u, v);
                        }
                        last = Some(v);
                    }
                    MsEntry::Serve(_) => {
                        legs.push(acc);
                        acc = 0.0;
                    }
                }
            }
            legs
        })
        .collect();
    let speed = config.speed.max(1e-9);
    let mut time = vec![0.0f64; plans.len()];
    let mut next = vec![0usize; plans.len()];
    for &s in word {
        let owners = mission.distribution.owners(s);
        let start = owners
            .iter()
            .map(|&i| time[i] + legs[i].get(next[i]).copied().unwrap_or(0.0) / speed)
            .fold(0.0, f64::max);
        for &i in owners {
            time[i] = start + config.service;
            next[i] += 1;
        }
    }
    Quality {
        makespan_s: time.iter().copied().fold(0.0, f64::max),
        distance_m: plans.iter().map(|(_, d, _)| d).sum(),
    }
}

/// The meeting places of the shared occurrences of a word, found by bounded
/// backtracking (single-location requests make it a single pass).
pub(super) struct Meetings<'a> {
    mission: &'a Mission,
    word: &'a [Symbol],
    /// Shared occurrences in word order: position, and the places every
    /// owner may enter.
    shared: Vec<(usize, Vec<Vertex>)>,
    /// Per robot, the positions of its local word in `word`.
    locals: Vec<Vec<usize>>,
    /// The place chosen for each shared occurrence so far.
    chosen: Vec<Option<Vertex>>,
    budget: usize,
}

impl Meetings<'_> {
    /// Where robot `i` may serve each request of its local word.
    fn allowed(&self, i: usize) -> Vec<Vec<Vertex>> {
        let r = &self.mission.robots[i];
        self.locals[i]
            .iter()
            .map(|&p| match self.shared.iter().position(|(q, _)| *q == p) {
                Some(k) => self.chosen[k].map_or_else(|| self.shared[k].1.clone(), |v| vec![v]),
                None => self
                    .mission
                    .locations(self.word[p])
                    .iter()
                    .copied()
                    .filter(|&v| r.may_enter(v))
                    .collect(),
            })
            .collect()
    }

    /// Robot `i`'s shortest MS plan under the current choices.
    fn plan(&self, i: usize) -> Option<(Vec<MsEntry>, f64)> {
        let w: Vec<Symbol> = self.locals[i].iter().map(|&p| self.word[p]).collect();
        motion::shortest_plan(self.mission, i, &w, &self.allowed(i))
    }

    /// Chooses places for the shared occurrences from `k` on.
    fn search(&mut self, k: usize) -> bool {
        if k == self.shared.len() {
            return true;
        }
        let (p, places) = self.shared[k].clone();
        let owners = self.mission.distribution.owners(self.word[p]).to_vec();
        for v in places {
            if self.budget == 0 {
                return false;
            }
            self.budget -= 1;
            self.chosen[k] = Some(v);
            if owners.iter().all(|&i| self.plan(i).is_some()) && self.search(k + 1) {
                return true;
            }
        }
        self.chosen[k] = None;
        false
    }
}

/// Steps 8-11: the local words of `word`, the meeting place of every shared
/// occurrence, and each robot's shortest MS plan.
pub(super) fn plans(mission: &Mission, word: &[Symbol]) -> Result<Vec<PlanOut>, String> {
    let dist = &mission.distribution;
    let mut count = vec![0u16; mission.alphabet.len()];
    let occ: Vec<u16> = word
        .iter()
        .map(|s| {
            let k = count[s.index()];
            count[s.index()] = k.saturating_add(1);
            k
        })
        .collect();
    let shared: Vec<(usize, Vec<Vertex>)> = (0..word.len())
        .filter(|&p| dist.is_shared(word[p]))
        .map(|p| {
            let owners = dist.owners(word[p]);
            let places = mission
                .locations(word[p])
                .iter()
                .copied()
                .filter(|&v| owners.iter().all(|&i| mission.robots[i].may_enter(v)))
                .collect();
            (p, places)
        })
        .collect();
    let locals: Vec<Vec<usize>> = (0..mission.robots.len())
        .map(|i| (0..word.len()).filter(|&p| dist.parts()[i].contains(word[p])).collect())
        .collect();
    let mut m = Meetings {
        mission,
        word,
        chosen: vec![None; shared.len()],
        shared,
        locals,
        budget: 10_000,
    };
    if !m.search(0) {
        let k = m.chosen.iter().position(Option::is_none).unwrap_or(0);
        let p = m.shared.get(k).map_or(0, |s| s.0);
        let owners: Vec<&str> =
            dist.owners(word[p]).iter().map(|&i| mission.robots[i].name.as_str()).collect();
        return Err(format!(
            "for the chosen word {}, {} cannot meet at a common location of {} for its occurrence {}",
            mission.alphabet.format_word(word),
            owners.join(" and "),
            mission.alphabet.name(word[p]),
            occ[p] + 1
        ));
    }
    (0..mission.robots.len())
        .map(|i| {
            let (plan, d) = m.plan(i).ok_or_else(|| {
                format!("robot {} cannot carry out its service plan", mission.robots[i].name)
            })?;
            let occurrences = m.locals[i].iter().map(|&p| occ[p]).collect();
            Ok((plan, d, occurrences))
        })
        .collect()
}
