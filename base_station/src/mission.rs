//! The mission file (`mission.toml`).
//!
//! [`MissionAlphabet`] reads only what the task language needs: the keys of
//! the `[requests]` table, in the order they are written. [`Mission`] reads
//! and validates the whole file for the synthesis: the city graph (vertices,
//! edges, and roads expanded into lanes and lots), where each request occurs,
//! the robots with their starts, capabilities and forbidden vertices, and
//! where robots can communicate. The format is documented in the README.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use serde::{Deserialize, Serialize};
use shared_proto::table::MAX_TEAM;
use toml::Spanned;

use crate::automata::alphabet::{AlphabetError, DistributionError};
use crate::automata::{Alphabet, Distribution, Symbol, SymbolSet};
use crate::diagnostic::{InputError, read_text};

/// Where a request occurs: one vertex, or several (paper, Remark 3).
#[derive(Clone, Debug, Deserialize, PartialEq, Eq)]
#[serde(untagged)]
pub enum Location {
    /// One vertex.
    One(String),
    /// Several vertices.
    Many(Vec<String>),
}

impl Location {
    fn names(&self) -> Vec<&String> {
        match self {
            Location::One(v) => vec![v],
            Location::Many(vs) => vs.iter().collect(),
        }
    }
}

/// Who may serve a request: any `count` robots that list `capability` in
/// their `can` (written `{ at = .., by = "crane", count = 2 }`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Capability {
    /// The capability the robots must have.
    pub name: String,
    /// How many of them serve each occurrence together.
    pub count: usize,
}

/// A request's value in `[requests]`: where it occurs and, for a request
/// any capable robots may serve, who.
#[derive(Clone, Debug)]
struct RawRequest {
    at: Location,
    by: Option<Capability>,
}

/// Reads the value of request `name`: a vertex, a list of vertices, or a
/// table `{ at = .., by = "capability", count = k }`.
fn raw_request(
    path: &Path,
    src: &str,
    name: &str,
    value: &Spanned<toml::Value>,
) -> Result<RawRequest, InputError> {
    let at = |msg: String, label: &str| InputError::at(path, src, value.span(), msg, label, None);
    let location = |v: &toml::Value| {
        Location::deserialize(v.clone()).map_err(|_| {
            at(
                format!("the location of request `{name}` must be a vertex name or a list of them"),
                "expected a string or a list of strings",
            )
        })
    };
    let toml::Value::Table(t) = value.get_ref() else {
        return Ok(RawRequest { at: location(value.get_ref())?, by: None });
    };
    if let Some(k) = t.keys().find(|k| !matches!(k.as_str(), "at" | "by" | "count")) {
        return Err(at(
            format!("request `{name}` has an unknown key `{k}`"),
            "expected `at`, `by` and `count`",
        ));
    }
    let Some(place) = t.get("at") else {
        return Err(at(
            format!("request `{name}` says who serves it but not where it occurs"),
            "add `at = \"VERTEX\"`",
        ));
    };
    let place = location(place)?;
    let by = match t.get("by") {
        None => None,
        Some(toml::Value::String(c)) if !c.is_empty() => Some(c.clone()),
        Some(_) => {
            return Err(at(
                format!("`by` of request `{name}` must name a capability"),
                "expected a non-empty string",
            ));
        }
    };
    let count = match t.get("count") {
        None => 1,
        Some(toml::Value::Integer(k)) if (1..=MAX_TEAM as i64).contains(k) => *k as usize,
        Some(_) => {
            return Err(at(
                format!(
                    "`count` of request `{name}` must be a number of robots from 1 to {MAX_TEAM}"
                ),
                "here",
            ));
        }
    };
    match by {
        Some(name) => Ok(RawRequest { at: place, by: Some(Capability { name, count }) }),
        None if t.contains_key("count") => Err(at(
            format!("request `{name}` has a `count` but no `by`"),
            "add `by = \"CAPABILITY\"`",
        )),
        None => Ok(RawRequest { at: place, by: None }),
    }
}

/// The most teams one request may be allocated among: the robots' copies
/// of it, C(capable, count), each a symbol of the alphabet.
pub const MAX_TEAMS: usize = 4096;

/// The requests as the mission declares them, and their copies.
///
/// The task language speaks of the declared requests. A request with fixed
/// owners is one symbol of [`Mission::alphabet`]; a request that any
/// `count` robots with a capability may serve stands for one copy per team
/// of capable robots (`pick@C2`, `lift@C1+C3`), each served by that team:
/// a task's `pick` means "one of the copies" (a substitution), so which
/// team serves which occurrence is chosen by the synthesis together with
/// the plans (`docs/synthesis.md`, Allocation).
#[derive(Clone, Debug)]
pub struct Requests {
    /// The declared names, in declaration order: the task's alphabet.
    pub names: Alphabet,
    /// Per declared request, its symbols in [`Mission::alphabet`]: one for
    /// fixed owners, one per team for a capability.
    pub copies: Vec<Vec<Symbol>>,
    /// Per declared request, the capability that allocates it.
    pub by: Vec<Option<Capability>>,
    /// Per symbol of [`Mission::alphabet`], the declared request it serves.
    pub origin: Vec<Symbol>,
}

impl Requests {
    /// `true` when some request is allocated by capability.
    pub fn allocates(&self) -> bool {
        self.by.iter().any(Option::is_some)
    }

    /// The declared request that symbol `sym` of the mission's alphabet
    /// serves.
    pub fn origin(&self, sym: Symbol) -> Symbol {
        self.origin[sym.index()]
    }
}

#[derive(Debug, Deserialize)]
struct RawMission {
    name: Option<String>,
    requests: Option<Spanned<IndexMap<Spanned<String>, Spanned<toml::Value>>>>,
}

/// The parts of a mission the task language needs.
#[derive(Clone, Debug)]
pub struct MissionAlphabet {
    /// The mission's name, if it has one.
    pub name: Option<String>,
    /// The request names in declaration order.
    pub alphabet: Alphabet,
    /// The file it was read from.
    pub path: PathBuf,
}

impl MissionAlphabet {
    /// Reads the `[requests]` of the mission file `path`.
    ///
    /// # Errors
    /// An unreadable file, a TOML error, a missing or empty `[requests]`
    /// table, or a request name that the task language cannot spell.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let src = read_text(path)?;
        Self::parse(path, &src)
    }

    /// Parses the mission text `src`, read from `path`.
    ///
    /// # Errors
    /// As for [`MissionAlphabet::load`].
    pub fn parse(path: &Path, src: &str) -> Result<Self, InputError> {
        let raw: RawMission = toml::from_str(src).map_err(|e| toml_error(path, src, &e))?;
        let Some(requests) = raw.requests else {
            return Err(InputError::file(path, "the mission has no [requests] table")
                .with_help("declare every request under [requests], e.g. `L1 = \"P1\"`"));
        };
        if requests.get_ref().is_empty() {
            return Err(InputError::at(
                path,
                src,
                requests.span(),
                "the [requests] table is empty",
                "no requests declared",
                None,
            ));
        }
        let mut alphabet = Alphabet::default();
        for (name, value) in requests.get_ref() {
            raw_request(path, src, name.get_ref(), value)?;
            alphabet.push(name.get_ref().clone()).map_err(|e| {
                let label = match e {
                    AlphabetError::Duplicate(_) => "declared again here",
                    _ => "not a valid request name",
                };
                InputError::at(path, src, name.span(), e.to_string(), label, None)
            })?;
        }
        Ok(MissionAlphabet { name: raw.name, alphabet, path: path.to_owned() })
    }
}

/// What a vertex of the environment graph is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VertexKind {
    /// A road intersection with traffic lights.
    Intersection,
    /// One lane of a road (one direction of travel).
    Lane,
    /// A parking lot beside a lane.
    Lot,
    /// A region of a general partitioned environment.
    Region,
}

impl VertexKind {
    /// The name used in mission files.
    pub fn name(self) -> &'static str {
        match self {
            VertexKind::Intersection => "intersection",
            VertexKind::Lane => "lane",
            VertexKind::Lot => "lot",
            VertexKind::Region => "region",
        }
    }
}

/// A vertex of the city, by index in declaration order (roads' lanes and
/// lots that are not declared come after the declared vertices).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Vertex(u16);

impl Vertex {
    /// The most vertices a city may have (the strategy table stores u16 ids).
    pub const LIMIT: usize = u16::MAX as usize;

    /// The vertex's index.
    pub fn index(self) -> usize {
        usize::from(self.0)
    }

    /// The id as stored in strategy tables.
    pub fn to_u16(self) -> u16 {
        self.0
    }

    fn from_index(i: usize) -> Self {
        debug_assert!(i < Self::LIMIT);
        Vertex(i as u16)
    }

    /// The vertex with index `i`, which must be below the city's size.
    pub(crate) fn from_usize(i: usize) -> Self {
        Self::from_index(i)
    }
}

/// The farthest a vertex may be from the origin on either axis, in metres
/// (1,000 km): within it, every edge length is a finite number of
/// micrometres that the planner adds up without overflow.
pub const MAX_COORDINATE: f64 = 1e6;

/// `true` for a name that can name files and zenoh keys as it is: 1 to 64
/// ASCII letters, digits, `_`, `-` and `.`, not starting with `.` or `-`
/// (so never `..`, a hidden file or a command-line flag).
pub fn safe_robot_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
        && !name.starts_with(['.', '-'])
}

/// The environment graph E = (V, ->_E) with kinds and positions.
#[derive(Clone, Debug, Default)]
pub struct City {
    names: Vec<String>,
    index: HashMap<String, Vertex>,
    kinds: Vec<VertexKind>,
    at: Vec<Option<[f64; 2]>>,
    succ: Vec<Vec<Vertex>>,
}

impl City {
    /// The number of vertices.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// `true` for a city without vertices.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Every vertex, in index order.
    pub fn vertices(&self) -> impl ExactSizeIterator<Item = Vertex> + use<> {
        (0..self.names.len()).map(Vertex::from_index)
    }

    /// The vertex called `name`.
    pub fn lookup(&self, name: &str) -> Option<Vertex> {
        self.index.get(name).copied()
    }

    /// The name of `v`.
    pub fn name(&self, v: Vertex) -> &str {
        &self.names[v.index()]
    }

    /// The kind of `v`.
    pub fn kind(&self, v: Vertex) -> VertexKind {
        self.kinds[v.index()]
    }

    /// The position of `v` in metres, if the mission gives one.
    pub fn position(&self, v: Vertex) -> Option<[f64; 2]> {
        self.at[v.index()]
    }

    /// The successors of `v` along directed edges (staying put is always
    /// allowed as well and is not listed).
    pub fn successors(&self, v: Vertex) -> &[Vertex] {
        &self.succ[v.index()]
    }

    /// The number of directed edges (self-loops not counted).
    pub fn edge_count(&self) -> usize {
        self.succ.iter().map(Vec::len).sum()
    }

    /// `true` when the edge `u -> v` exists or `u == v` (T_i is reflexive).
    pub fn has_move(&self, u: Vertex, v: Vertex) -> bool {
        u == v || self.succ[u.index()].binary_search(&v).is_ok()
    }

    /// The length of the edge `u -> v`: the Euclidean distance between their
    /// positions, 1 when either has none, 0 for staying put.
    pub fn edge_length(&self, u: Vertex, v: Vertex) -> f64 {
        if u == v {
            return 0.0;
        }
        match (self.at[u.index()], self.at[v.index()]) {
            (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]),
            _ => 1.0,
        }
    }

    fn add(&mut self, name: String, kind: VertexKind, at: Option<[f64; 2]>) -> Option<Vertex> {
        if self.names.len() >= Vertex::LIMIT {
            return None;
        }
        let v = Vertex::from_index(self.names.len());
        self.index.insert(name.clone(), v);
        self.names.push(name);
        self.kinds.push(kind);
        self.at.push(at);
        self.succ.push(Vec::new());
        Some(v)
    }

    fn add_edge(&mut self, u: Vertex, v: Vertex) {
        if u != v {
            self.succ[u.index()].push(v);
        }
    }

    fn finish_edges(&mut self) {
        for s in &mut self.succ {
            s.sort_unstable();
            s.dedup();
        }
    }
}

/// One robot of the team.
#[derive(Clone, Debug)]
pub struct Robot {
    /// Its name.
    pub name: String,
    /// Where it starts (v_0i).
    pub start: Vertex,
    /// The requests it can serve (Sigma_i), copies of capability requests
    /// included.
    pub serves: SymbolSet,
    /// Its capabilities (`can`).
    pub can: Vec<String>,
    /// `avoid[v]` is `true` for vertices it may not enter.
    pub avoid: Vec<bool>,
}

impl Robot {
    /// `true` when the robot may be at `v`.
    pub fn may_enter(&self, v: Vertex) -> bool {
        !self.avoid[v.index()]
    }
}

/// A validated mission: city, requests with their locations, robots and
/// where they can communicate.
#[derive(Clone, Debug)]
pub struct Mission {
    /// The mission's name (the `name` key, or the file's stem).
    pub name: String,
    /// The file it was read from.
    pub path: PathBuf,
    /// The file's text (hashed into the strategy tables).
    pub source: String,
    /// The symbols robots serve, which tables, events and words speak of:
    /// the declared requests with fixed owners, and the copies of those any
    /// capable robots may serve ([`Requests`]), in declaration order.
    pub alphabet: Alphabet,
    /// The requests as declared, the task language's alphabet.
    pub requests: Requests,
    /// The environment graph.
    pub city: City,
    /// `locations[r]`: the vertices where request r occurs, a(r).
    pub locations: Vec<Vec<Vertex>>,
    /// The team, in declaration order.
    pub robots: Vec<Robot>,
    /// `comm[v]`: robots at v can talk.
    pub comm: Vec<bool>,
    /// Sigma_i of every robot.
    pub distribution: Distribution,
}

/// The city of the mission text `src`, read from `path`, alone: what a
/// picture of a mission whose requests or robots are wrong shows, with the
/// error's places ([`InputError::places`]) marked.
///
/// # Errors
/// A TOML error or an inconsistent city (as for [`Mission::load`]).
pub fn city_of(path: &Path, src: &str) -> Result<City, InputError> {
    #[derive(Deserialize)]
    struct CityOnly {
        city: Option<RawCity>,
    }
    let raw = || -> Result<CityOnly, InputError> {
        toml::from_str(src).map_err(|e| toml_error(path, src, &e))
    };
    match parse_city(path, src, raw()?.city) {
        Ok(city) => Ok(city),
        // A road or an edge is wrong: the declared vertices alone.
        Err(e) => {
            let bare = raw()?.city.map(|c| RawCity { road: None, edges: None, ..c });
            parse_city(path, src, bare).map_err(|_| e)
        }
    }
}

/// The city of a mission file (`[city]`): declared vertices, then roads'
/// lanes and lots, then edges.
fn parse_city(path: &Path, src: &str, raw_city: Option<RawCity>) -> Result<City, InputError> {
    let at = |span: Range<usize>, msg: String, label: &str| {
        InputError::at(path, src, span, msg, label, None)
    };
    // The city: declared vertices, then roads' lanes and lots, then edges.
    let mut city = City::default();
    let raw_city = raw_city.ok_or_else(|| {
        InputError::file(path, "the mission has no [city] (vertices and edges)").with_help(
            "declare the vertices under [city.vertices] and the edges in [city] edges = [...]",
        )
    })?;
    for (name, v) in raw_city.vertices.iter().flatten() {
        if name.get_ref().is_empty() {
            return Err(at(name.span(), "a vertex name cannot be empty".into(), "here"));
        }
        if let Some(xy) = v.get_ref().at {
            if xy.iter().any(|c| !c.is_finite() || c.abs() > MAX_COORDINATE) {
                return Err(at(
                    v.span(),
                    format!(
                        "vertex `{}` is at [{:?}, {:?}]: coordinates are finite numbers of metres, at most {MAX_COORDINATE:e} from the origin",
                        name.get_ref(),
                        xy[0],
                        xy[1]
                    ),
                    "here",
                ));
            }
        }
        city.add(name.get_ref().clone(), v.get_ref().kind, v.get_ref().at).ok_or_else(|| {
            at(name.span(), format!("too many vertices (the limit is {})", Vertex::LIMIT), "here")
        })?;
    }
    let mut road_names = HashMap::new();
    let mut roads_between: Vec<(Vertex, Vertex)> = Vec::new();
    for road in raw_city.road.iter().flatten() {
        let rname = road.name.get_ref();
        if road_names.insert(rname.clone(), ()).is_some() {
            return Err(at(
                road.name.span(),
                format!("road `{rname}` is declared twice"),
                "declared again here",
            ));
        }
        let end = |s: &Spanned<String>| -> Result<Vertex, InputError> {
            let v = city.lookup(s.get_ref()).ok_or_else(|| {
                at(
                    s.span(),
                    format!("road `{rname}` ends at unknown vertex `{}`", s.get_ref()),
                    "not a vertex of the city",
                )
            })?;
            if city.kind(v) != VertexKind::Intersection {
                return Err(at(
                    s.span(),
                    format!(
                        "road `{rname}` ends at `{}`, a {}, not an intersection",
                        s.get_ref(),
                        city.kind(v).name()
                    ),
                    "roads join intersections",
                )
                .with_places([s.get_ref().clone()]));
            }
            Ok(v)
        };
        let (from, to) = (end(&road.from)?, end(&road.to)?);
        // Lanes and lots the road creates go beside it, as the
        // simulator lays out those of roads whose ends have no
        // position (`sim_hal::layout`).
        let ends = match (city.position(from), city.position(to)) {
            (Some(a), Some(b)) if from != to => Some((a, b)),
            _ => None,
        };
        // The roads between these two intersections before this one.
        let pair = (from.min(to), from.max(to));
        let parallel = roads_between.iter().filter(|&&p| p == pair).count();
        roads_between.push(pair);
        let mut lane = |suffix: &str| -> Result<Vertex, InputError> {
            let dir = |(a, b)| if suffix == "l" { (a, b) } else { (b, a) };
            let place = ends.map(dir).map(|(a, b)| sim_hal::layout::lane_at(a, b, parallel));
            let lname = format!("{rname}{suffix}");
            match city.lookup(&lname) {
                Some(v) if city.kind(v) == VertexKind::Lane => Ok(v),
                Some(v) => Err(at(
                    road.name.span(),
                    format!(
                        "road `{rname}` needs lane `{lname}`, but `{lname}` is a {}",
                        city.kind(v).name()
                    ),
                    "this road",
                )
                .with_places([lname.clone()])),
                None => city.add(lname, VertexKind::Lane, place).ok_or_else(|| {
                    at(
                        road.name.span(),
                        format!("too many vertices (the limit is {})", Vertex::LIMIT),
                        "here",
                    )
                }),
            }
        };
        let (l, r) = (lane("l")?, lane("r")?);
        city.add_edge(from, l);
        city.add_edge(l, to);
        city.add_edge(to, r);
        city.add_edge(r, from);
        let lots = road.lots.as_ref();
        for (lane_v, names, dir) in [
            (l, lots.and_then(|x| x.l.as_ref()), ends),
            (r, lots.and_then(|x| x.r.as_ref()), ends.map(|(a, b)| (b, a))),
        ] {
            let lot_at = dir.map(|(a, b)| sim_hal::layout::lot_at(a, b, parallel));
            for lot in names.into_iter().flatten() {
                let v = match city.lookup(lot.get_ref()) {
                    Some(v) if city.kind(v) == VertexKind::Lot => v,
                    Some(v) => {
                        return Err(at(
                            lot.span(),
                            format!("`{}` is a {}, not a lot", lot.get_ref(), city.kind(v).name()),
                            "lots hang off lanes",
                        )
                        .with_places([lot.get_ref().clone()]));
                    }
                    None => city
                        .add(lot.get_ref().clone(), VertexKind::Lot, lot_at)
                        .ok_or_else(|| at(lot.span(), "too many vertices".into(), "here"))?,
                };
                city.add_edge(lane_v, v);
                city.add_edge(v, lane_v);
            }
        }
    }
    for (u, v) in raw_city.edges.iter().flatten() {
        let get = |s: &Spanned<String>| {
            city.lookup(s.get_ref()).ok_or_else(|| {
                at(
                    s.span(),
                    format!("edge names unknown vertex `{}`", s.get_ref()),
                    "not a vertex of the city",
                )
            })
        };
        let (a, b) = (get(u)?, get(v)?);
        city.add_edge(a, b);
    }
    city.finish_edges();
    if city.is_empty() {
        return Err(InputError::file(path, "the city has no vertices"));
    }
    Ok(city)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFull {
    name: Option<String>,
    city: Option<RawCity>,
    requests: Option<Spanned<IndexMap<Spanned<String>, Spanned<toml::Value>>>>,
    robot: Option<Vec<Spanned<RawRobot>>>,
    comm: Option<RawComm>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCity {
    vertices: Option<IndexMap<Spanned<String>, Spanned<RawVertex>>>,
    edges: Option<Vec<(Spanned<String>, Spanned<String>)>>,
    road: Option<Vec<RawRoad>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVertex {
    kind: VertexKind,
    at: Option<[f64; 2]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRoad {
    name: Spanned<String>,
    from: Spanned<String>,
    to: Spanned<String>,
    lots: Option<RawLots>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLots {
    l: Option<Vec<Spanned<String>>>,
    r: Option<Vec<Spanned<String>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: Spanned<String>,
    start: Spanned<String>,
    serves: Option<Vec<Spanned<String>>>,
    can: Option<Vec<Spanned<String>>>,
    avoid: Option<Vec<Spanned<String>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawComm {
    at: Vec<Spanned<String>>,
}

impl Mission {
    /// Reads and validates the mission file `path`.
    ///
    /// # Errors
    /// An unreadable file, a TOML error, or any inconsistency: unknown
    /// vertices, requests or robots, duplicate names, a request nobody
    /// serves, a start that does not exist or that `avoid` forbids, a shared
    /// request that occurs where robots cannot communicate.
    pub fn load(path: &Path) -> Result<Mission, InputError> {
        let src = read_text(path)?;
        Mission::parse(path, src)
    }

    /// Validates the mission text `src`, read from `path`: the city, the
    /// requests as declared, the robots, the symbols they serve (a copy per
    /// team of a request by capability) and their distribution, and where
    /// robots communicate.
    ///
    /// # Errors
    /// As for [`Mission::load`].
    pub fn parse(path: &Path, src: String) -> Result<Mission, InputError> {
        let raw: RawFull = toml::from_str(&src).map_err(|e| toml_error(path, &src, &e))?;
        let f = Source { path, src: &src };
        let city = parse_city(path, &src, raw.city)?;
        let declared = f.declared_requests(&city, raw.requests)?;
        let (mut robots, fixed) = f.robots(&city, raw.robot.unwrap_or_default(), &declared)?;
        let served = f.symbols(declared, &mut robots, &fixed)?;
        let Served { alphabet, locations, requests, spans } = served;
        let parts: Vec<SymbolSet> = robots.iter().map(|r| r.serves.clone()).collect();
        let distribution = match Distribution::new(alphabet.len(), parts) {
            Ok(d) => d,
            Err(DistributionError::Uncovered(s)) => {
                return Err(f
                    .at(
                        spans[requests.origin(s).index()].0.clone(),
                        format!("request `{}` is served by no robot", alphabet.name(s)),
                        "declared here",
                    )
                    .with_help("add it to the `serves` list of a robot that can do it")
                    .with_places(locations[s.index()].iter().map(|&v| city.name(v).to_owned())));
            }
            Err(e) => return Err(InputError::file(path, e.to_string())),
        };
        let shared =
            Shared { alphabet: &alphabet, distribution: &distribution, requests: &requests };
        let comm = f.communication(&city, raw.comm.as_ref(), shared, &locations, &spans)?;
        let name = raw.name.unwrap_or_else(|| {
            path.file_stem().map_or_else(|| "mission".into(), |s| s.to_string_lossy().into_owned())
        });
        Ok(Mission {
            name,
            path: path.to_owned(),
            source: src,
            alphabet,
            requests,
            city,
            locations,
            robots,
            comm,
            distribution,
        })
    }

    /// The vertices where request `sym` occurs.
    pub fn locations(&self, sym: Symbol) -> &[Vertex] {
        &self.locations[sym.index()]
    }

    /// `true` when request `sym` occurs at `v` ((v, sym) in |=).
    pub fn occurs_at(&self, sym: Symbol, v: Vertex) -> bool {
        self.locations[sym.index()].contains(&v)
    }

    /// The robot called `name`.
    pub fn robot(&self, name: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.name == name)
    }
}

/// A mission file's text and where it was read, for located errors.
struct Source<'s> {
    path: &'s Path,
    src: &'s str,
}

/// The requests as declared under `[requests]`: their names, where each
/// occurs and the capability that serves it (`None`: fixed owners), and
/// the spans of each one's name and value.
struct Declared {
    names: Alphabet,
    requests: Vec<(Vec<Vertex>, Option<Capability>)>,
    spans: Vec<(Range<usize>, Range<usize>)>,
}

/// The symbols robots serve ([`Source::symbols`]): each declared request
/// with fixed owners, and one copy per team of a capability request, with
/// where each occurs; the declared requests, and their spans.
struct Served {
    alphabet: Alphabet,
    locations: Vec<Vec<Vertex>>,
    requests: Requests,
    spans: Vec<(Range<usize>, Range<usize>)>,
}

/// What decides which requests are shared.
#[derive(Clone, Copy)]
struct Shared<'m> {
    alphabet: &'m Alphabet,
    distribution: &'m Distribution,
    requests: &'m Requests,
}

impl Source<'_> {
    fn at(&self, span: Range<usize>, msg: String, label: &str) -> InputError {
        InputError::at(self.path, self.src, span, msg, label, None)
    }

    /// The vertex `s` names, `what` saying where it was named.
    fn vertex(&self, city: &City, s: &Spanned<String>, what: &str) -> Result<Vertex, InputError> {
        city.lookup(s.get_ref()).ok_or_else(|| {
            self.at(
                s.span(),
                format!("{what} names unknown vertex `{}`", s.get_ref()),
                "not a vertex of the city",
            )
        })
    }

    /// The requests and their locations.
    fn declared_requests(
        &self,
        city: &City,
        requests: Option<Spanned<IndexMap<Spanned<String>, Spanned<toml::Value>>>>,
    ) -> Result<Declared, InputError> {
        let (path, src, at) =
            (self.path, self.src, |span, msg, label: &str| self.at(span, msg, label));
        let Some(requests) = requests else {
            return Err(InputError::file(path, "the mission has no [requests] table")
                .with_help("declare every request under [requests], e.g. `L1 = \"P1\"`"));
        };
        if requests.get_ref().is_empty() {
            return Err(at(
                requests.span(),
                "the [requests] table is empty".into(),
                "no requests declared",
            ));
        }
        let mut names = Alphabet::default();
        let mut declared: Vec<(Vec<Vertex>, Option<Capability>)> = Vec::new();
        let mut request_spans = Vec::new();
        for (name, value) in requests.get_ref() {
            names
                .push(name.get_ref().clone())
                .map_err(|e| at(name.span(), e.to_string(), "not a valid request name"))?;
            let raw = raw_request(path, src, name.get_ref(), value)?;
            let vertex_names = raw.at.names();
            if vertex_names.is_empty() {
                return Err(at(
                    value.span(),
                    format!("request `{}` occurs nowhere", name.get_ref()),
                    "empty list",
                ));
            }
            let mut vs = Vec::new();
            for n in vertex_names {
                let v = city.lookup(n).ok_or_else(|| {
                    at(
                        value.span(),
                        format!("request `{}` occurs at unknown vertex `{n}`", name.get_ref()),
                        "not a vertex of the city",
                    )
                })?;
                if !vs.contains(&v) {
                    vs.push(v);
                }
            }
            declared.push((vs, raw.by));
            request_spans.push((name.span(), value.span()));
        }

        Ok(Declared { names, requests: declared, spans: request_spans })
    }

    /// The robots, and per robot the declared requests it serves by name.
    fn robots(
        &self,
        city: &City,
        raw_robots: Vec<Spanned<RawRobot>>,
        d: &Declared,
    ) -> Result<(Vec<Robot>, Vec<Vec<Symbol>>), InputError> {
        let (path, at) = (self.path, |span, msg, label: &str| self.at(span, msg, label));
        let (names, declared) = (&d.names, &d.requests);
        let vertex = |s: &Spanned<String>, what: &str| self.vertex(city, s, what);
        if raw_robots.is_empty() {
            return Err(InputError::file(path, "the mission has no robots").with_help(
                "add a [[robot]] with a name, a start vertex and the requests it serves",
            ));
        }
        if raw_robots.len() > MAX_TEAM {
            return Err(at(
                raw_robots[MAX_TEAM].span(),
                format!("too many robots (the limit is {MAX_TEAM})"),
                "here",
            ));
        }
        let mut robots: Vec<Robot> = Vec::new();
        // Per robot, the declared requests it serves by name.
        let mut fixed: Vec<Vec<Symbol>> = Vec::new();
        for raw_robot in &raw_robots {
            let r = raw_robot.get_ref();
            let name = r.name.get_ref();
            if name.is_empty() {
                return Err(at(r.name.span(), "a robot name cannot be empty".into(), "here"));
            }
            if !safe_robot_name(name) {
                return Err(at(
                    r.name.span(),
                    format!(
                        "robot name `{}` is not allowed: a robot's name names its files and its network keys, so it is 1 to 64 letters, digits, `_`, `-` and `.`, and does not start with `.` or `-`",
                        name.escape_debug()
                    ),
                    "here",
                ));
            }
            if robots.iter().any(|x| &x.name == name) {
                return Err(at(
                    r.name.span(),
                    format!("robot `{name}` is declared twice"),
                    "declared again here",
                ));
            }
            let start = city.lookup(r.start.get_ref()).ok_or_else(|| {
                at(
                    r.start.span(),
                    format!("robot `{name}` starts at unknown vertex `{}`", r.start.get_ref()),
                    "not a vertex of the city",
                )
            })?;
            let mut serves = Vec::new();
            for s in r.serves.iter().flatten() {
                let sym = names.lookup(s.get_ref()).ok_or_else(|| {
                    at(
                        s.span(),
                        format!("robot `{name}` serves unknown request `{}`", s.get_ref()),
                        "not declared under [requests]",
                    )
                })?;
                if let Some(c) = &declared[sym.index()].1 {
                    return Err(at(
                        s.span(),
                        format!(
                            "robot `{name}` lists `{}` in `serves`, but any robot that can `{}` serves it",
                            s.get_ref(),
                            c.name
                        ),
                        "allocated by capability",
                    )
                    .with_help(format!(
                        "remove it from `serves`; give the robot `can = [\"{}\"]` instead",
                        c.name
                    )));
                }
                serves.push(sym);
            }
            let mut can: Vec<String> = Vec::new();
            for c in r.can.iter().flatten() {
                if c.get_ref().is_empty() {
                    return Err(at(c.span(), "a capability cannot be empty".into(), "here"));
                }
                if !can.contains(c.get_ref()) {
                    can.push(c.get_ref().clone());
                }
            }
            let mut avoid = vec![false; city.len()];
            for a in r.avoid.iter().flatten() {
                let v = vertex(a, &format!("the avoid list of robot `{name}`"))?;
                if v == start {
                    return Err(at(
                        a.span(),
                        format!(
                            "robot `{name}` starts at `{}`, which its avoid list forbids",
                            a.get_ref()
                        ),
                        "the start vertex",
                    )
                    .with_places([a.get_ref().clone()]));
                }
                avoid[v.index()] = true;
            }
            fixed.push(serves);
            robots.push(Robot {
                name: name.clone(),
                start,
                serves: SymbolSet::new(0, []),
                can,
                avoid,
            });
        }

        Ok((robots, fixed))
    }

    /// The symbols robots serve: each declared request with fixed
    /// owners, and one copy per team of a capability request; each robot's
    /// `serves` set.
    fn symbols(
        &self,
        d: Declared,
        robots: &mut [Robot],
        fixed: &[Vec<Symbol>],
    ) -> Result<Served, InputError> {
        let at = |span, msg, label: &str| self.at(span, msg, label);
        let Declared { names, requests: declared, spans: request_spans } = d;
        let mut alphabet = Alphabet::default();
        let mut locations = Vec::new();
        let mut copies = Vec::new();
        let mut origin = Vec::new();
        let mut owners_of: Vec<Vec<usize>> = Vec::new();
        let mut by = Vec::new();
        for (r, (vs, capability)) in names.symbols().zip(&declared) {
            let rname = names.name(r);
            let too_many = |span| at(span, "too many requests and copies".into(), "here");
            let mut mine = Vec::new();
            match capability {
                None => {
                    let sym = alphabet
                        .push_copy(rname.to_owned())
                        .map_err(|_| too_many(request_spans[r.index()].0.clone()))?;
                    mine.push(sym);
                    owners_of.push((0..robots.len()).filter(|&i| fixed[i].contains(&r)).collect());
                }
                Some(c) => {
                    let capable: Vec<usize> =
                        (0..robots.len()).filter(|&i| robots[i].can.contains(&c.name)).collect();
                    let span = request_spans[r.index()].1.clone();
                    if capable.len() < c.count {
                        let who = match capable.len() {
                            0 => "no robot can".to_owned(),
                            _ => format!(
                                "only {} can",
                                capable
                                    .iter()
                                    .map(|&i| robots[i].name.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        };
                        let need = match c.count {
                            1 => "a robot".to_owned(),
                            k => format!("{k} robots"),
                        };
                        return Err(at(
                            span,
                            format!(
                                "request `{rname}` needs {need} that can `{}`, but {who}",
                                c.name
                            ),
                            "allocated by capability",
                        )
                        .with_help(format!(
                            "add `can = [\"{}\"]` to the robots that can serve it",
                            c.name
                        )));
                    }
                    let teams = combinations(&capable, c.count, MAX_TEAMS).ok_or_else(|| {
                        at(
                            span.clone(),
                            format!(
                                "request `{rname}` by any {} of the {} robots that can `{}` has more than {MAX_TEAMS} possible teams",
                                c.count,
                                capable.len(),
                                c.name
                            ),
                            "allocated by capability",
                        )
                        .with_help("narrow the capability to fewer robots, or lower `count`")
                    })?;
                    for team in teams {
                        let copy = format!(
                            "{rname}@{}",
                            team.iter()
                                .map(|&i| robots[i].name.as_str())
                                .collect::<Vec<_>>()
                                .join("+")
                        );
                        mine.push(alphabet.push_copy(copy).map_err(|_| too_many(span.clone()))?);
                        owners_of.push(team);
                    }
                }
            }
            for _ in &mine {
                locations.push(vs.clone());
                origin.push(r);
            }
            copies.push(mine);
            by.push(capability.clone());
        }
        for (i, robot) in robots.iter_mut().enumerate() {
            robot.serves = SymbolSet::new(
                alphabet.len(),
                alphabet.symbols().filter(|s| owners_of[s.index()].contains(&i)),
            );
        }
        let requests = Requests { names, copies, by, origin };
        Ok(Served { alphabet, locations, requests, spans: request_spans })
    }

    /// Where robots communicate: `[comm] at`, or by default the locations
    /// of shared requests; every shared request must occur only there.
    fn communication(
        &self,
        city: &City,
        raw_comm: Option<&RawComm>,
        shared: Shared<'_>,
        locations: &[Vec<Vertex>],
        request_spans: &[(Range<usize>, Range<usize>)],
    ) -> Result<Vec<bool>, InputError> {
        let at = |span, msg, label: &str| self.at(span, msg, label);
        let vertex = |s: &Spanned<String>, what: &str| self.vertex(city, s, what);
        let Shared { alphabet, distribution, requests } = shared;
        let mut comm = vec![false; city.len()];
        match raw_comm {
            Some(c) => {
                for v in &c.at {
                    comm[vertex(v, "[comm] at")?.index()] = true;
                }
            }
            None => {
                for s in alphabet.symbols().filter(|&s| distribution.is_shared(s)) {
                    for v in &locations[s.index()] {
                        comm[v.index()] = true;
                    }
                }
            }
        }
        for s in alphabet.symbols().filter(|&s| distribution.is_shared(s)) {
            if let Some(v) = locations[s.index()].iter().find(|v| !comm[v.index()]) {
                return Err(at(
                    request_spans[requests.origin(s).index()].0.clone(),
                    format!(
                        "request `{}` is shared, but it occurs at `{}`, where robots cannot communicate",
                        requests.names.name(requests.origin(s)),
                        city.name(*v)
                    ),
                    "shared request",
                )
                .with_help("add the vertex to [comm] at, or leave [comm] out")
                .with_places([city.name(*v).to_owned()]));
            }
        }

        Ok(comm)
    }
}

/// The `k`-element subsets of `items`, in lexicographic order, or `None`
/// when there are more than `limit`.
fn combinations(items: &[usize], k: usize, limit: usize) -> Option<Vec<Vec<usize>>> {
    let mut out = Vec::new();
    let mut pick: Vec<usize> = (0..k).collect();
    loop {
        if out.len() == limit {
            return None;
        }
        out.push(pick.iter().map(|&j| items[j]).collect());
        // The rightmost index that can still move right.
        let Some(i) = (0..k).rev().find(|&i| pick[i] < items.len() - k + i) else {
            return Some(out);
        };
        pick[i] += 1;
        for j in i + 1..k {
            pick[j] = pick[j - 1] + 1;
        }
    }
}

/// A TOML error located in `path`.
pub fn toml_error(path: &Path, src: &str, e: &toml::de::Error) -> InputError {
    let span = e.span().unwrap_or(0..0);
    InputError::at(path, src, span, format!("invalid TOML: {}", e.message()), "here", None)
}

/// The mission file that goes with `task`: `mission.toml` beside it.
pub fn default_mission_path(task: &Path) -> PathBuf {
    task.parent().unwrap_or(Path::new(".")).join("mission.toml")
}

/// The mission for a task: `given`, or `mission.toml` beside the task.
///
/// # Errors
/// No mission was given and there is no file beside the task: the error
/// names the path it looked for and the flag to use.
pub fn mission_path_for(task: &Path, given: Option<&Path>) -> Result<PathBuf, InputError> {
    if let Some(m) = given {
        return Ok(m.to_owned());
    }
    let default = default_mission_path(task);
    if default.is_file() {
        Ok(default)
    } else {
        Err(InputError::file(
            &default,
            format!(
                "no mission file beside the task {} (give one with --mission M.toml)",
                task.display()
            ),
        ))
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn parse(src: &str) -> Result<MissionAlphabet, InputError> {
        MissionAlphabet::parse(Path::new("m.toml"), src)
    }

    #[test]
    fn requests_in_declaration_order() {
        let m =
            parse("name = \"x\"\n[requests]\nL4 = \"P4\"\nH1 = [\"P4\", \"P5\"]\nL1 = \"P1\"\n")
                .unwrap();
        assert_eq!(m.alphabet.names(), &["L4", "H1", "L1"]);
        assert_eq!(m.name.as_deref(), Some("x"));
    }

    #[test]
    fn errors_name_the_place() {
        let e = parse("[requests]\nL1 = \"P1\"\n\"a+b\" = \"P2\"\n").unwrap_err();
        assert_eq!((e.line(), e.column()), (Some(3), Some(1)));
        assert!(e.message().contains("`a+b` contains `+`"), "{e}");
        let e = parse("[requests]\nL1 = 3\n").unwrap_err();
        assert_eq!((e.line(), e.column()), (Some(2), Some(6)));
        let e = parse("[requests\n").unwrap_err();
        assert!(e.message().starts_with("invalid TOML"), "{e}");
        assert_eq!(e.line(), Some(1));
        assert!(parse("name = \"x\"\n").unwrap_err().message().contains("no [requests]"));
        assert!(parse("[requests]\n").unwrap_err().message().contains("empty"));
    }

    const CITY: &str = r#"[city.vertices]
I1 = { kind = "intersection", at = [0.0, 0.0] }
I2 = { kind = "intersection", at = [2.0, 0.0] }
P1 = { kind = "lot" }
[[city.road]]
name = "R1"
from = "I1"
to = "I2"
lots = { l = ["P1"] }
"#;

    fn full(rest: &str) -> Result<Mission, InputError> {
        Mission::parse(Path::new("m.toml"), format!("{CITY}{rest}"))
    }

    const OK_REST: &str = r#"[requests]
L1 = "P1"
H1 = "P1"
[[robot]]
name = "C1"
start = "R1l"
serves = ["L1", "H1"]
[[robot]]
name = "C2"
start = "R1r"
serves = ["H1"]
"#;

    /// The error for the valid mission with `from` replaced by `to`.
    fn err(from: &str, to: &str) -> InputError {
        assert!(OK_REST.contains(from), "{from}");
        full(&OK_REST.replacen(from, to, 1)).unwrap_err()
    }

    fn at(e: &InputError) -> (usize, usize) {
        (e.line().unwrap_or(0), e.column().unwrap_or(0))
    }

    #[test]
    fn a_position_out_of_the_city_is_refused_and_said_short() {
        for (at, said) in [
            ("[nan, 0.0]", "[NaN, 0.0]"),
            ("[inf, 1.0]", "[inf, 1.0]"),
            ("[1e300, -1e300]", "[1e300, -1e300]"),
        ] {
            let text = format!("{CITY}{OK_REST}").replacen("[2.0, 0.0]", at, 1);
            let e = Mission::parse(Path::new("m.toml"), text).unwrap_err();
            assert_eq!(e.line(), Some(3), "{e}");
            assert!(e.message().contains(&format!("`I2` is at {said}:")), "{e}");
        }
    }

    #[test]
    fn a_valid_mission_expands_roads() {
        let m = full(OK_REST).unwrap();
        let v = |n: &str| m.city.lookup(n).unwrap();
        assert_eq!(m.city.len(), 5, "I1 I2 P1 R1l R1r");
        assert!(m.city.has_move(v("I1"), v("R1l")));
        assert!(m.city.has_move(v("R1l"), v("I2")));
        assert!(m.city.has_move(v("I2"), v("R1r")));
        assert!(m.city.has_move(v("R1r"), v("I1")));
        assert!(m.city.has_move(v("R1l"), v("P1")) && m.city.has_move(v("P1"), v("R1l")));
        assert!(!m.city.has_move(v("R1r"), v("P1")));
        // Lanes beside the road's middle, left of their direction of
        // travel.
        assert_eq!(m.city.position(v("R1l")), Some([1.0, 0.1]));
        assert_eq!(m.city.position(v("R1r")), Some([1.0, -0.1]));
        assert_eq!(m.city.position(v("P1")), None, "declared without one: the layout's");
        assert!((m.city.edge_length(v("I1"), v("R1l")) - 1.01f64.sqrt()).abs() < 1e-9);
        assert_eq!(m.city.edge_length(v("P1"), v("P1")), 0.0);
        assert!(m.distribution.is_shared(m.alphabet.lookup("H1").unwrap()));
        assert!(m.comm[v("P1").index()], "default comm: where shared requests occur");
        assert_eq!(m.name, "m");
    }

    #[test]
    fn toml_errors_have_line_and_column() {
        let e = full("[requests\n").unwrap_err();
        assert!(e.message().starts_with("invalid TOML"), "{e}");
        assert_eq!(e.line(), Some(10));
        let e = err("serves = [\"H1\"]", "serve = [\"H1\"]");
        assert!(e.message().contains("unknown field `serve`"), "{e}");
        let e = full("[requests]\nL1 = \"P1\"\nL1 = \"P1\"\n").unwrap_err();
        assert!(e.message().contains("duplicate key"), "{e}");
    }

    #[test]
    fn unknown_names_are_located() {
        let e = err("L1 = \"P1\"", "L1 = \"P9\"");
        assert_eq!(e.message(), "request `L1` occurs at unknown vertex `P9`");
        assert_eq!(at(&e), (11, 6));
        let e = err("start = \"R1r\"", "start = \"R7r\"");
        assert_eq!(e.message(), "robot `C2` starts at unknown vertex `R7r`");
        assert_eq!(at(&e), (19, 9));
        let e = err("serves = [\"H1\"]", "serves = [\"H9\"]");
        assert_eq!(e.message(), "robot `C2` serves unknown request `H9`");
        let e = full(&format!("{OK_REST}[comm]\nat = [\"Q\"]\n")).unwrap_err();
        assert_eq!(e.message(), "[comm] at names unknown vertex `Q`");
    }

    #[test]
    fn team_errors() {
        let e = err("name = \"C2\"", "name = \"C1\"");
        assert_eq!(e.message(), "robot `C1` is declared twice");
        assert_eq!(at(&e), (18, 8));
        let e = err("serves = [\"L1\", \"H1\"]", "serves = [\"H1\"]");
        assert_eq!(e.message(), "request `L1` is served by no robot");
        assert_eq!(at(&e), (11, 1));
        assert_eq!(e.help(), Some("add it to the `serves` list of a robot that can do it"));
        let e = err("start = \"R1r\"", "start = \"R1r\"\navoid = [\"I1\", \"R1r\"]");
        assert_eq!(e.message(), "robot `C2` starts at `R1r`, which its avoid list forbids");
        let e = full(
            &OK_REST
                .replace("[[robot]]\nname = \"C2\"\nstart = \"R1r\"\nserves = [\"H1\"]\n", "")
                .replace(
                    "[[robot]]\nname = \"C1\"\nstart = \"R1l\"\nserves = [\"L1\", \"H1\"]\n",
                    "",
                ),
        )
        .unwrap_err();
        assert_eq!(e.message(), "the mission has no robots");
    }

    #[test]
    fn city_errors() {
        let bad_road = CITY.replace("to = \"I2\"", "to = \"P1\"");
        let e = Mission::parse(Path::new("m.toml"), format!("{bad_road}{OK_REST}")).unwrap_err();
        assert_eq!(e.message(), "road `R1` ends at `P1`, a lot, not an intersection");
        let edges =
            CITY.replace("[[city.road]]", "[city]\nedges = [[\"I1\", \"X9\"]]\n[[city.road]]");
        let e = Mission::parse(Path::new("m.toml"), format!("{edges}{OK_REST}")).unwrap_err();
        assert!(e.message().contains("unknown vertex `X9`"), "{e}");
        let kind = CITY.replace("kind = \"lot\"", "kind = \"garage\"");
        let e = Mission::parse(Path::new("m.toml"), format!("{kind}{OK_REST}")).unwrap_err();
        assert!(e.message().contains("unknown variant `garage`"), "{e}");
        assert_eq!(e.line(), Some(4));
        let e = Mission::parse(Path::new("m.toml"), OK_REST.to_owned()).unwrap_err();
        assert!(e.message().contains("no [city]"), "{e}");
    }

    const CAN_REST: &str = r#"[requests]
L1 = "P1"
pick = { at = "P1", by = "crane" }
lift = { at = ["P1"], by = "crane", count = 2 }
[[robot]]
name = "C1"
start = "R1l"
serves = ["L1"]
can = ["crane"]
[[robot]]
name = "C2"
start = "R1r"
can = ["crane", "crane"]
[[robot]]
name = "C3"
start = "R1r"
can = ["crane"]
"#;

    #[test]
    fn a_capability_request_stands_for_one_copy_per_team() {
        let m = full(CAN_REST).unwrap();
        assert_eq!(m.requests.names.names(), &["L1", "pick", "lift"]);
        assert_eq!(
            m.alphabet.names(),
            &["L1", "pick@C1", "pick@C2", "pick@C3", "lift@C1+C2", "lift@C1+C3", "lift@C2+C3"]
        );
        let sym = |n: &str| m.alphabet.lookup(n).unwrap();
        assert_eq!(m.distribution.owners(sym("pick@C2")), &[1]);
        assert_eq!(m.distribution.owners(sym("lift@C1+C3")), &[0, 2]);
        assert!(m.distribution.is_shared(sym("lift@C2+C3")));
        assert_eq!(m.requests.origin(sym("lift@C2+C3")), m.requests.names.lookup("lift").unwrap());
        assert_eq!(m.locations(sym("pick@C3")), m.locations(sym("pick@C1")));
        assert_eq!(m.robots[1].can, ["crane"], "duplicates dropped");
        assert_eq!(m.requests.by[2], Some(Capability { name: "crane".into(), count: 2 }));
        assert!(m.requests.allocates());
        // The task speaks of `pick`, and means any of its copies.
        let t = crate::task::Task::for_mission(Path::new("t.re"), "pick L1".into(), &m).unwrap();
        assert_eq!(t.ast.to_text(&m.alphabet), "((pick@C1 + pick@C2 + pick@C3) L1)");
        let e = crate::task::Task::for_mission(Path::new("t.re"), "pick@C1".into(), &m);
        assert!(e.is_err(), "a copy is not a name of the task language");
    }

    #[test]
    fn capability_errors_name_the_request() {
        let bad = |from: &str, to: &str| {
            assert!(CAN_REST.contains(from), "{from}");
            full(&CAN_REST.replacen(from, to, 1)).unwrap_err()
        };
        let e = bad("by = \"crane\", count = 2", "by = \"crane\", count = 4");
        assert_eq!(
            e.message(),
            "request `lift` needs 4 robots that can `crane`, but only C1, C2, C3 can"
        );
        assert_eq!(at(&e), (13, 8), "the value of `lift`");
        let e = bad("by = \"crane\" }", "by = \"drill\" }");
        assert_eq!(e.message(), "request `pick` needs a robot that can `drill`, but no robot can");
        assert_eq!(e.help(), Some("add `can = [\"drill\"]` to the robots that can serve it"));
        let e = bad("serves = [\"L1\"]", "serves = [\"L1\", \"pick\"]");
        assert_eq!(
            e.message(),
            "robot `C1` lists `pick` in `serves`, but any robot that can `crane` serves it"
        );
        let e = bad("count = 2", "count = 0");
        assert!(e.message().contains("`count` of request `lift` must be"), "{e}");
        let e = bad("count = 2", "cont = 2");
        assert_eq!(e.message(), "request `lift` has an unknown key `cont`");
        let e = bad("{ at = \"P1\", by = \"crane\" }", "{ by = \"crane\" }");
        assert!(e.message().contains("not where it occurs"), "{e}");
        let e = bad("{ at = \"P1\", by = \"crane\" }", "{ at = \"P1\", count = 2 }");
        assert_eq!(e.message(), "request `pick` has a `count` but no `by`");
        let e = bad("{ at = \"P1\", by = \"crane\" }", "{ at = \"P9\", by = \"crane\" }");
        assert_eq!(e.message(), "request `pick` occurs at unknown vertex `P9`");
        let e = bad("can = [\"crane\", \"crane\"]", "can = [\"\"]");
        assert_eq!(e.message(), "a capability cannot be empty");
        // A shared copy needs communication where it occurs.
        let e = full(&format!("{CAN_REST}[comm]\nat = [\"I1\"]\n")).unwrap_err();
        assert_eq!(
            e.message(),
            "request `lift` is shared, but it occurs at `P1`, where robots cannot communicate"
        );
        // Too many teams is an error, not a giant alphabet.
        let mut many = String::from("[requests]\nx = { at = \"P1\", by = \"c\", count = 6 }\n");
        for i in 0..20 {
            many.push_str(&format!("[[robot]]\nname = \"R{i}\"\nstart = \"R1l\"\ncan = [\"c\"]\n"));
        }
        let e = full(&many).unwrap_err();
        assert!(e.message().contains("more than 4096 possible teams"), "{e}");
        // The alphabet-only reader accepts the table form.
        let a = parse(CAN_REST).unwrap();
        assert_eq!(a.alphabet.names(), &["L1", "pick", "lift"]);
    }

    #[test]
    fn combinations_are_every_subset_once() {
        let c = combinations(&[0, 1, 2, 3], 2, 100).unwrap();
        assert_eq!(c, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]);
        assert_eq!(combinations(&[5, 6], 2, 100).unwrap(), [[5, 6]]);
        assert_eq!(combinations(&[0, 1, 2, 3], 2, 6).map(|c| c.len()), Some(6));
        assert_eq!(combinations(&[0, 1, 2, 3], 2, 5), None);
        for n in 1..8usize {
            for k in 1..=n {
                let items: Vec<usize> = (0..n).collect();
                let c = combinations(&items, k, 10_000).unwrap();
                let binom = (0..k).fold(1usize, |a, i| a * (n - i) / (i + 1));
                assert_eq!(c.len(), binom, "C({n},{k})");
            }
        }
    }

    #[test]
    fn shared_requests_need_communication() {
        let e = full(&format!("{OK_REST}[comm]\nat = [\"I1\"]\n")).unwrap_err();
        assert_eq!(
            e.message(),
            "request `H1` is shared, but it occurs at `P1`, where robots cannot communicate"
        );
    }
}
