//! Seeded generators of synthetic inputs, for benchmarks and scale tests.
//!
//! Generated tasks look like real ones: a sequence of stages, each a chain of
//! requests, a choice between chains, an unordered pair or triple (`&`), or
//! an optional or repeated chain. The same seed gives the same text on every
//! machine (SplitMix64, no external randomness).

/// SplitMix64 (Steele, Lea and Flood, 2014): a small, seedable generator.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.0)
    }

    /// A number in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// SplitMix64's finalizer: 64 well-mixed bits of `z` (also a hash step).
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The request names `R0, R1, ...` used by generated tasks.
pub fn request_names(count: usize) -> Vec<String> {
    (0..count).map(|i| format!("R{i}")).collect()
}

/// A task of exactly `symbols` request occurrences over `requests` names
/// (see [`request_names`]), from `seed`.
pub fn task(symbols: usize, requests: usize, seed: u64) -> String {
    let mut rng = SplitMix64::new(seed);
    let names = request_names(requests.max(1));
    let mut pick = |rng: &mut SplitMix64| names[rng.below(names.len())].clone();
    let mut out = String::new();
    let mut left = symbols;
    while left > 0 {
        let kind = rng.below(6);
        let want = match kind {
            0 | 1 => 1 + rng.below(4),
            2 => 2 + rng.below(3),
            3 => 2 + rng.below(2),
            _ => 1 + rng.below(3),
        }
        .min(left);
        let chain =
            |rng: &mut SplitMix64, n: usize, pick: &mut dyn FnMut(&mut SplitMix64) -> String| {
                (0..n).map(|_| pick(rng)).collect::<Vec<_>>().join(" ")
            };
        let stage = match (kind, want) {
            (_, 1) | (0 | 1, _) => chain(&mut rng, want, &mut pick),
            (2, _) => {
                let first = want / 2;
                let a = chain(&mut rng, first, &mut pick);
                let b = chain(&mut rng, want - first, &mut pick);
                format!("({a} + {b})")
            }
            (3, _) => {
                let parts: Vec<String> = (0..want).map(|_| pick(&mut rng)).collect();
                format!("({})", parts.join(" & "))
            }
            (4, _) => format!("({})?", chain(&mut rng, want, &mut pick)),
            _ => format!("({})*", chain(&mut rng, want, &mut pick)),
        };
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(&stage);
        left -= want;
    }
    out
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::Alphabet;
    use crate::automata::regex::parse;

    #[test]
    fn tasks_are_deterministic_and_have_the_asked_size() {
        for n in [1, 10, 100] {
            let t = task(n, 12, 7);
            assert_eq!(t, task(n, 12, 7));
            let alpha = Alphabet::new(request_names(12)).unwrap();
            let ast = parse(&t, &alpha).unwrap();
            assert_eq!(ast.symbol_count(), n, "{t}");
        }
        assert_ne!(task(50, 12, 1), task(50, 12, 2));
    }
}

/// The families of generated tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum Family {
    /// Every robot serves its own chain of requests, all chains in any
    /// interleaving: `(r0_0 r0_1 ..) & (r1_0 ..) & ..` (trace-closed).
    Chains,
    /// Rounds: every robot serves one request of its own, in any order,
    /// then all meet for a shared one: `(r0_k & r1_k & ..) Hk ..` (trace-closed).
    Joined,
    /// Chains in which each robot chooses between two requests first.
    Choices,
    /// The paper's shape: `r0_0 r1_0 + H0 (r0_1 & r1_1 & ..)`, not trace-closed.
    Untraceable,
    /// A shuffle followed by a tail that is not trace-closed:
    /// `(r0_0 & r1_0 & ..) (H0 + r0_1 r1_1)`; H0 at two places.
    Tailed,
    /// A star over a shuffle, closed by a meeting:
    /// `((r0_0 & r1_0 & ..) H0)* H0`; H0 at two places.
    Looped,
    /// Concatenated choices and shuffles, not trace-closed:
    /// `((r0_0 | r0_1) & (r1_0 | r1_1) & ..) H0 (r0_2 r1_2 + (r0_2 & r1_2 & ..) H0)`.
    Mixed,
    /// Allocation: half the requests are served by any robot of a group of
    /// four that has the group's capability (robot i has `g<i/4>`, and
    /// each group as many requests as its robots have of their own):
    /// `(r0_0 r0_1) & .. & p0 & p1 & ..`.
    Allocated,
    /// Allocation from a pool: half the requests are served by any robot
    /// of the team (every robot has the capability), a meeting of all
    /// closing: `((r0_0 & ..) & (p0 & p1 & ..)) H0`.
    Pooled,
    /// A formula (LTLf): every robot serves its request eventually,
    /// `F r0_0 && F r1_0 && ..` (trace-closed).
    Visits,
    /// `visits` as a regular expression (trace-closed):
    /// `(Σ* r0_0 Σ*) & (Σ* r1_0 Σ*) & ..`, `Σ` the union of every request.
    VisitsRe,
    /// A formula (LTLf): every robot serves its request before the team
    /// first meets, and the team meets, `(!H0 U r0_0) && .. && F H0`; H0 at
    /// two places.
    Rendezvous,
    /// `rendezvous` as a regular expression (trace-closed):
    /// `((Σ'* r0_0 Σ'*) & ..) H0 Σ*`, `Σ'` every request but H0.
    RendezvousRe,
}

impl Family {
    /// Every family.
    pub const ALL: [Family; 13] = [
        Family::Chains,
        Family::Joined,
        Family::Choices,
        Family::Untraceable,
        Family::Tailed,
        Family::Looped,
        Family::Mixed,
        Family::Allocated,
        Family::Pooled,
        Family::Visits,
        Family::VisitsRe,
        Family::Rendezvous,
        Family::RendezvousRe,
    ];

    /// The family's name.
    pub fn name(self) -> &'static str {
        match self {
            Family::Chains => "chains",
            Family::Joined => "joined",
            Family::Choices => "choices",
            Family::Untraceable => "untraceable",
            Family::Tailed => "tailed",
            Family::Looped => "looped",
            Family::Mixed => "mixed",
            Family::Allocated => "allocated",
            Family::Pooled => "pooled",
            Family::Visits => "visits",
            Family::VisitsRe => "visits-re",
            Family::Rendezvous => "rendezvous",
            Family::RendezvousRe => "rendezvous-re",
        }
    }

    /// The language the family's tasks are written in.
    pub fn logic(self) -> crate::task::Logic {
        match self {
            Family::Visits | Family::Rendezvous => crate::task::Logic::Ltlf,
            _ => crate::task::Logic::Regex,
        }
    }
}

/// The number of vertices of the generated RULE city with `n` x `n`
/// intersections: intersections, two lanes a road, one lot a road.
pub fn city_vertices(n: usize) -> usize {
    let roads = 2 * n * n.saturating_sub(1);
    n * n + 3 * roads
}

/// The smallest grid whose city has at least `vertices` vertices.
pub fn grid_for(vertices: usize) -> usize {
    (2..).find(|&n| city_vertices(n) >= vertices).unwrap_or(2)
}

/// A generated mission: its TOML text and its task.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Generated {
    /// The mission file.
    pub mission: String,
    /// The task.
    pub task: String,
    /// The task's language.
    pub logic: crate::task::Logic,
    /// The number of vertices of the city.
    pub vertices: usize,
}

/// A mission in a RULE-pattern city of `n` x `n` intersections 2 m apart
/// (roads between neighbours, two lanes each, a lot on every road's `l`
/// lane), with `robots` robots starting on random lanes and a task of
/// `family` in which each robot serves `len` requests of its own at random
/// lots. Deterministic from `seed`.
pub fn mission(family: Family, robots: usize, len: usize, n: usize, seed: u64) -> Generated {
    use std::fmt::Write;
    let mut rng = SplitMix64::new(seed);
    let n = n.max(2);
    let robots = robots.max(1);
    let len = len.max(1);
    let mut t = String::from("# Generated by rule_station::generate::mission.\n");
    let _ =
        writeln!(t, "name = \"gen-{}-{robots}r-{n}x{n}-{seed}\"\n\n[city.vertices]", family.name());
    for r in 0..n {
        for c in 0..n {
            let _ = writeln!(
                t,
                "I{r}_{c} = {{ kind = \"intersection\", at = [{:.1}, {:.1}] }}",
                2.0 * c as f64,
                2.0 * r as f64
            );
        }
    }
    let mut lots = Vec::new();
    let mut lanes = Vec::new();
    let mut roads = String::new();
    for r in 0..n {
        for c in 0..n {
            for (dr, dc, tag) in [(0, 1, 'h'), (1, 0, 'v')] {
                let (r2, c2) = (r + dr, c + dc);
                if r2 >= n || c2 >= n {
                    continue;
                }
                let name = format!("R{tag}{r}_{c}");
                let lot = format!("P{tag}{r}_{c}");
                let _ = writeln!(
                    roads,
                    "[[city.road]]\nname = \"{name}\"\nfrom = \"I{r}_{c}\"\nto = \"I{r2}_{c2}\"\nlots = {{ l = [\"{lot}\"] }}"
                );
                lanes.push(format!("{name}l"));
                lanes.push(format!("{name}r"));
                lots.push(lot);
            }
        }
    }
    t.push('\n');
    t.push_str(&roads);
    let pick = |rng: &mut SplitMix64, v: &[String]| v[rng.below(v.len())].clone();
    let own = |i: usize, k: usize| format!("r{i}_{k}");
    let chains = match family {
        Family::Choices => len + 1,
        Family::Tailed => 2,
        Family::Looped | Family::Pooled => 1,
        Family::Visits | Family::VisitsRe | Family::Rendezvous | Family::RendezvousRe => 1,
        Family::Mixed => 3,
        _ => len,
    };
    let shared = match family {
        Family::Joined => len,
        Family::Untraceable
        | Family::Tailed
        | Family::Looped
        | Family::Mixed
        | Family::Pooled
        | Family::Rendezvous
        | Family::RendezvousRe => 1,
        Family::Chains
        | Family::Choices
        | Family::Allocated
        | Family::Visits
        | Family::VisitsRe => 0,
    };
    // Requests any capable robot serves: as many as the robots' own.
    let allocated = match family {
        Family::Allocated => robots * chains,
        Family::Pooled => robots,
        _ => 0,
    };
    let group = |k: usize| match family {
        Family::Allocated => format!("g{}", k / (4 * chains)),
        _ => "any".to_owned(),
    };
    // The newer families meet at one of two places.
    let places = match family {
        Family::Tailed
        | Family::Looped
        | Family::Mixed
        | Family::Rendezvous
        | Family::RendezvousRe => 2,
        _ => 1,
    };
    t.push_str("\n[requests]\n");
    for i in 0..robots {
        for k in 0..chains {
            let _ = writeln!(t, "{} = \"{}\"", own(i, k), pick(&mut rng, &lots));
        }
    }
    for k in 0..shared {
        if places == 1 {
            let _ = writeln!(t, "H{k} = \"{}\"", pick(&mut rng, &lots));
        } else {
            let (a, b) = (pick(&mut rng, &lots), pick(&mut rng, &lots));
            let _ = writeln!(t, "H{k} = [\"{a}\", \"{b}\"]");
        }
    }
    for k in 0..allocated {
        let _ =
            writeln!(t, "p{k} = {{ at = \"{}\", by = \"{}\" }}", pick(&mut rng, &lots), group(k));
    }
    for i in 0..robots {
        let mut serves: Vec<String> = (0..chains).map(|k| format!("\"{}\"", own(i, k))).collect();
        serves.extend((0..shared).map(|k| format!("\"H{k}\"")));
        let _ = writeln!(
            t,
            "\n[[robot]]\nname = \"C{i}\"\nstart = \"{}\"\nserves = [{}]",
            pick(&mut rng, &lanes),
            serves.join(", ")
        );
        if allocated > 0 {
            let can = match family {
                Family::Allocated => format!("g{}", i / 4),
                _ => "any".to_owned(),
            };
            let _ = writeln!(t, "can = [\"{can}\"]");
        }
    }
    let chain =
        |i: usize, ks: std::ops::Range<usize>| ks.map(|k| own(i, k)).collect::<Vec<_>>().join(" ");
    let shuffle = |parts: Vec<String>| {
        if parts.len() == 1 {
            parts[0].clone()
        } else {
            parts.iter().map(|p| format!("({p})")).collect::<Vec<_>>().join(" & ")
        }
    };
    let task = match family {
        Family::Chains => shuffle((0..robots).map(|i| chain(i, 0..len)).collect()),
        Family::Choices => shuffle(
            (0..robots)
                .map(|i| format!("({} | {}) {}", own(i, 0), own(i, 1), chain(i, 2..len + 1)))
                .collect(),
        ),
        Family::Joined => (0..len)
            .map(|k| format!("({}) H{k}", shuffle((0..robots).map(|i| own(i, k)).collect())))
            .collect::<Vec<_>>()
            .join(" "),
        Family::Untraceable => {
            let first: Vec<String> = (0..robots).map(|i| own(i, 0)).collect();
            let rest = if len > 1 {
                format!(" ({})", shuffle((0..robots).map(|i| chain(i, 1..len)).collect()))
            } else {
                String::new()
            };
            format!("{} + H0{rest}", first.join(" "))
        }
        Family::Tailed => format!(
            "({}) (H0 + {})",
            shuffle((0..robots).map(|i| own(i, 0)).collect()),
            (0..robots.min(2)).map(|i| own(i, 1)).collect::<Vec<_>>().join(" ")
        ),
        Family::Looped => {
            format!("(({}) H0)* H0", shuffle((0..robots).map(|i| own(i, 0)).collect()))
        }
        Family::Allocated => {
            let mut parts: Vec<String> = (0..robots).map(|i| chain(i, 0..len)).collect();
            parts.extend((0..allocated).map(|k| format!("p{k}")));
            shuffle(parts)
        }
        Family::Pooled => {
            let mut parts: Vec<String> = (0..robots).map(|i| own(i, 0)).collect();
            parts.extend((0..allocated).map(|k| format!("p{k}")));
            format!("({}) H0", shuffle(parts))
        }
        Family::Mixed => format!(
            "({}) H0 ({} + ({}) H0)",
            shuffle((0..robots).map(|i| format!("{} | {}", own(i, 0), own(i, 1))).collect()),
            (0..robots.min(2)).map(|i| own(i, 2)).collect::<Vec<_>>().join(" "),
            shuffle((0..robots).map(|i| own(i, 2)).collect())
        ),
        Family::Visits => {
            (0..robots).map(|i| format!("F {}", own(i, 0))).collect::<Vec<_>>().join(" && ")
        }
        Family::Rendezvous => {
            let mut parts: Vec<String> =
                (0..robots).map(|i| format!("(!H0 U {})", own(i, 0))).collect();
            parts.push("F H0".into());
            parts.join(" && ")
        }
        Family::VisitsRe | Family::RendezvousRe => {
            let mine: Vec<String> = (0..robots).map(|i| own(i, 0)).collect();
            let sigma = format!("({})*", mine.join(" + "));
            let holds = |r: &String| format!("{sigma} {r} {sigma}");
            let all = shuffle(mine.iter().map(holds).collect());
            if family == Family::VisitsRe {
                all
            } else {
                format!("({all}) H0 ({} + H0)*", mine.join(" + "))
            }
        }
    };
    Generated {
        mission: t,
        task: task.trim().to_owned(),
        logic: family.logic(),
        vertices: city_vertices(n),
    }
}

#[cfg(test)]
mod mission_test {
    use super::*;
    use crate::mission::Mission;
    use crate::task::Task;

    #[test]
    fn generated_missions_are_valid_and_deterministic() {
        for family in Family::ALL {
            let g = mission(family, 3, 2, 3, 9);
            assert_eq!(g, mission(family, 3, 2, 3, 9));
            let m = Mission::parse(std::path::Path::new("gen.toml"), g.mission.clone())
                .unwrap_or_else(|e| panic!("{e}\n{}", g.mission));
            assert_eq!(m.city.len(), g.vertices);
            assert_eq!(m.robots.len(), 3);
            Task::for_mission_as(std::path::Path::new("gen"), g.task.clone(), &m, g.logic)
                .unwrap_or_else(|e| panic!("{e}\n{}", g.task));
        }
        assert_eq!(city_vertices(2), 16);
        assert!(city_vertices(grid_for(3000)) >= 3000);
        assert!(city_vertices(grid_for(3000) - 1) < 3000);
    }
}
