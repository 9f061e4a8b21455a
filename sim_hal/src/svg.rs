//! An SVG picture of a run: the city, each car's trajectory with arrows in
//! its direction of travel, numbered markers where and when requests were
//! served (a diamond where the owners of a shared request met), a title, a
//! legend and the list of services beside the map.

use std::fmt::Write;

use crate::spec::{Kind, WorldSpec};
use crate::world::SimReport;

pub(crate) const COLORS: [&str; 8] =
    ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// The width of the panel beside the map (legend and services), in pixels.
const PANEL: f64 = 330.0;
/// The height of the title band.
const TITLE: f64 = 34.0;

/// A numbered marker: a service, or the meeting of a shared request's
/// owners.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Marker {
    pub(crate) request: String,
    pub(crate) vertex: u16,
    /// When it started (the first owner's start for a meeting).
    pub(crate) t: f64,
    /// When it ended (the last owner's end; `NaN` if it never did).
    pub(crate) end: f64,
    /// The cars that served it, by index, and for a meeting since when each
    /// waited there for the others.
    pub(crate) cars: Vec<(usize, Option<f64>)>,
    pub(crate) meeting: bool,
}

impl Marker {
    /// Who waited for whom at a meeting, and how long: every owner but the
    /// last to arrive waited for the last one, from its arrival until the
    /// service began (`C1 waited 4.2 s for C2`). Empty for a service.
    pub(crate) fn waits(&self, names: &[&str]) -> String {
        let arrived = |&(k, since): &(usize, Option<f64>)| (k, since.unwrap_or(self.t));
        if !self.meeting {
            return String::new();
        }
        let Some(last) = self.cars.iter().map(arrived).max_by(|a, b| a.1.total_cmp(&b.1)) else {
            return String::new();
        };
        let name = |k: usize| names.get(k).copied().unwrap_or("?");
        let mut parts: Vec<String> = self
            .cars
            .iter()
            .map(arrived)
            .filter(|&(k, _)| k != last.0)
            .map(|(k, at)| format!("{} waited {:.1} s for {}", name(k), self.t - at, name(last.0)))
            .collect();
        parts.push(format!("{} arrived last", name(last.0)));
        parts.join(", ")
    }
}

/// The services and meetings of a run, in order of time: one marker per
/// service of a request of one owner, one per occurrence of a shared one.
pub(crate) fn markers(spec: &WorldSpec, report: &SimReport) -> Vec<Marker> {
    let mut out: Vec<(Marker, Option<u16>)> = Vec::new();
    for (k, car) in report.cars.iter().enumerate() {
        for s in &car.services {
            let r = usize::from(s.request);
            let request = spec.requests.get(r).cloned().unwrap_or_else(|| format!("#{r}"));
            let shared = spec.owners.get(r).is_some_and(|o| o.len() > 1);
            let same = out.iter_mut().find(|(m, occ)| {
                shared && m.meeting && m.request == request && *occ == s.occurrence
            });
            match same {
                Some((m, _)) => {
                    m.t = m.t.min(s.t_start);
                    m.end = if m.end.is_nan() || s.t_end.is_nan() {
                        f64::NAN
                    } else {
                        m.end.max(s.t_end)
                    };
                    m.cars.push((k, s.waiting_since));
                }
                None => out.push((
                    Marker {
                        request,
                        vertex: s.vertex,
                        t: s.t_start,
                        end: s.t_end,
                        cars: vec![(k, s.waiting_since)],
                        meeting: shared,
                    },
                    s.occurrence,
                )),
            }
        }
    }
    let mut out: Vec<Marker> = out.into_iter().map(|(m, _)| m).collect();
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    out
}

/// The picture of `report`'s run in `spec`'s city (edges `edges`), under
/// `title`.
pub fn draw(spec: &WorldSpec, edges: &[(u16, u16)], report: &SimReport, title: &str) -> String {
    let cars: Vec<(&str, Vec<u16>)> = report
        .cars
        .iter()
        .map(|c| (c.name.as_str(), c.vertices.iter().map(|&(v, _)| v).collect()))
        .collect();
    render(spec, edges, &report.positions, &cars, &markers(spec, report), title, None, true)
}

/// The replay's map ([`crate::replay`]): the run's picture with the
/// mission's marks and without its panel (the page has its own), where
/// each vertex is on it, in pixels, and its size.
pub(crate) fn replay_map(
    spec: &WorldSpec,
    edges: &[(u16, u16)],
    report: &SimReport,
    marks: &[Marker],
    notes: &CityNotes,
    title: &str,
) -> (String, Vec<(f64, f64)>, (f64, f64)) {
    let cars: Vec<(&str, Vec<u16>)> = report
        .cars
        .iter()
        .zip(&spec.cars)
        .map(|(c, s)| {
            let mut path = vec![s.start];
            for &(v, _) in &c.vertices {
                if path.last() != Some(&v) {
                    path.push(v);
                }
            }
            (c.name.as_str(), path)
        })
        .collect();
    let svg = render(spec, edges, &report.positions, &cars, &[], title, Some(notes), false);
    let frame = Frame::of(&report.positions);
    let (w, h) = (frame.map_w, TITLE + frame.map_h);
    // The markers on a layer of their own: the replay shows each when it
    // happens without repainting the map.
    let mut layer = format!(
        r#"<svg class="overlay marks" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    layer.push('\n');
    let at = |v: u16| report.positions.get(usize::from(v)).map_or((0.0, 0.0), |&p| frame.px(p));
    draw_marks(&mut layer, spec, marks, &at, &cars);
    layer.push_str("</svg>\n");
    (svg + &layer, report.positions.iter().map(|&p| frame.px(p)).collect(), (w, h))
}

/// The city alone, each car's name at its start: the map to look at when
/// there is no plan to run.
pub fn draw_map(spec: &WorldSpec, edges: &[(u16, u16)], title: &str) -> String {
    draw_city(spec, edges, title, &CityNotes::default())
}

/// What a picture of a mission adds to its city: the requests where they
/// occur, and the vertices each car must avoid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CityNotes {
    /// A label at a vertex: a request and who serves it (`L1: C1`,
    /// `pick: 1 crane`).
    pub requests: Vec<(u16, String)>,
    /// Car `.0` may not enter vertex `.1`.
    pub avoid: Vec<(usize, u16)>,
    /// A vertex the mission's error is about, with the error: ringed in
    /// red, the error beside the first.
    pub errors: Vec<(u16, String)>,
}

/// A mission before any plan: the city (vertices by kind, roads, the
/// vertices where robots can talk ringed), each car at its start, the
/// requests labelled where they occur and each car's `avoid` vertices
/// crossed in its colour, with a legend: the map to check a mission on
/// before writing its task.
pub fn draw_city(spec: &WorldSpec, edges: &[(u16, u16)], title: &str, notes: &CityNotes) -> String {
    let pos: Vec<[f64; 2]> = crate::world::layout(spec).iter().map(|p| [p.x, p.y]).collect();
    let cars: Vec<(&str, Vec<u16>)> =
        spec.cars.iter().map(|c| (c.name.as_str(), vec![c.start])).collect();
    render(spec, edges, &pos, &cars, &[], title, Some(notes), true)
}

/// The mission's marks over the map: communication rings, requests,
/// `avoid` crosses and the cars' starts (see [`draw_city`]).
fn city_marks(
    s: &mut String,
    spec: &WorldSpec,
    at: &dyn Fn(u16) -> (f64, f64),
    cars: &[(&str, Vec<u16>)],
    notes: &CityNotes,
) {
    for (i, v) in spec.vertices.iter().enumerate() {
        if v.comm {
            let (x, y) = at(i as u16);
            let _ = writeln!(
                *s,
                r##"<circle class="comm" data-vertex="{}" cx="{x:.1}" cy="{y:.1}" r="13" fill="none" stroke="#2a7" stroke-width="1.5" stroke-dasharray="3,2"/>"##,
                escape(&v.name)
            );
        }
    }
    let mut stacked = Stack::default();
    for (v, label) in &notes.requests {
        let depth = stacked.depth(*v);
        let (x, y) = at(*v);
        let _ = writeln!(
            *s,
            r##"<text class="request" data-vertex="{}" x="{:.1}" y="{:.1}" fill="#06c" font-weight="bold">{}</text>"##,
            escape(vertex_name(spec, *v)),
            x + 12.0,
            y + 14.0 + 13.0 * depth as f64,
            escape(label)
        );
    }
    for &(k, v) in &notes.avoid {
        let color = COLORS[k % COLORS.len()];
        let (x, y) = at(v);
        let d = 3.0 * (k % 4) as f64;
        let _ = writeln!(
            *s,
            r#"<path class="avoid" data-car="{}" data-vertex="{}" d="M{:.1},{:.1} l12,12 m0,-12 l-12,12" stroke="{color}" stroke-width="2.5"/>"#,
            escape(cars.get(k).map_or("?", |c| c.0)),
            escape(vertex_name(spec, v)),
            x - 6.0 + d,
            y - 6.0 + d
        );
    }
    for (k, (v, error)) in notes.errors.iter().enumerate() {
        let (x, y) = at(*v);
        let _ = writeln!(
            *s,
            r##"<circle class="error" data-vertex="{}" cx="{x:.1}" cy="{y:.1}" r="17" fill="none" stroke="#d00" stroke-width="4"/>"##,
            escape(vertex_name(spec, *v))
        );
        if k == 0 {
            let _ = writeln!(
                *s,
                r##"<text class="error" x="{:.1}" y="{:.1}" fill="#d00" font-weight="bold" font-size="13">{}</text>"##,
                x + 20.0,
                y - 12.0,
                escape(error)
            );
        }
    }
    for (k, (name, path)) in cars.iter().enumerate() {
        if let Some(&v) = path.first() {
            let (x, y) = at(v);
            let _ = writeln!(
                *s,
                r#"<circle class="start" data-car="{}" data-vertex="{}" cx="{x:.1}" cy="{y:.1}" r="5" fill="{}"/>"#,
                escape(name),
                escape(vertex_name(spec, v)),
                COLORS[k % COLORS.len()]
            );
        }
    }
}

/// The legend's rows for a city's marks ([`city_marks`]), from `y` on
/// at `x`; the `y` after them.
fn city_legend(s: &mut String, x: f64, mut y: f64) -> f64 {
    let rows: [(&dyn Fn(f64) -> String, &str); 4] = [
        (
            &|y| {
                format!(
                    r##"<circle cx="{:.1}" cy="{:.1}" r="8" fill="none" stroke="#2a7" stroke-width="1.5" stroke-dasharray="3,2"/>"##,
                    x + 10.0,
                    y - 4.0
                )
            },
            "robots here can talk (wait-and-leave)",
        ),
        (
            &|y| {
                format!(
                    r##"<text x="{:.1}" y="{y:.1}" fill="#06c" font-weight="bold">L1</text>"##,
                    x + 2.0
                )
            },
            "a request where it occurs, and who serves it",
        ),
        (
            &|y| {
                format!(
                    r##"<path d="M{:.1},{:.1} l10,10 m0,-10 l-10,10" stroke="#555" stroke-width="2.5"/>"##,
                    x + 5.0,
                    y - 9.0
                )
            },
            "a vertex the car of that colour must avoid",
        ),
        (
            &|y| {
                format!(r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="#555"/>"##, x + 10.0, y - 4.0)
            },
            "a car's start",
        ),
    ];
    for (mark, what) in rows {
        let _ = writeln!(
            *s,
            r##"{}<text x="{:.1}" y="{y:.1}" fill="#222">{what}</text>"##,
            mark(y),
            x + 34.0
        );
        y += 18.0;
    }
    y
}

/// Where the map's points go on the page.
pub(crate) struct Frame {
    x0: f64,
    y1: f64,
    map_w: f64,
    map_h: f64,
}

impl Frame {
    const MARGIN: f64 = 0.4;
    const SCALE: f64 = 200.0;

    pub(crate) fn of(pos: &[[f64; 2]]) -> Frame {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in pos {
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        if pos.is_empty() {
            (x0, y0, x1, y1) = (0.0, 0.0, 1.0, 1.0);
        }
        Frame {
            x0,
            y1,
            map_w: (x1 - x0 + 2.0 * Self::MARGIN) * Self::SCALE,
            map_h: (y1 - y0 + 2.0 * Self::MARGIN) * Self::SCALE,
        }
    }

    /// SVG's y axis points down; the city's up.
    pub(crate) fn px(&self, p: [f64; 2]) -> (f64, f64) {
        (
            (p[0] - self.x0 + Self::MARGIN) * Self::SCALE,
            (self.y1 - p[1] + Self::MARGIN) * Self::SCALE + TITLE,
        )
    }
}

/// The picture: the map, `cars`' paths, the markers, a city's marks when
/// `city` is given, and the panel (legend and services) when `panel`.
#[allow(clippy::too_many_arguments)]
fn render(
    spec: &WorldSpec,
    edges: &[(u16, u16)],
    pos: &[[f64; 2]],
    cars: &[(&str, Vec<u16>)],
    marks: &[Marker],
    title: &str,
    city: Option<&CityNotes>,
    panel: bool,
) -> String {
    let frame = Frame::of(pos);
    let (map_w, map_h) = (frame.map_w, frame.map_h);
    // The panel lists every marker (and a city's legend): make room.
    let panel_h = if panel { 60.0 + 18.0 * (cars.len() + 10 + marks.len()) as f64 } else { 0.0 };
    let w = map_w + if panel { PANEL } else { 0.0 };
    let h = TITLE + map_h.max(panel_h);
    let at = |v: u16| pos.get(usize::from(v)).map_or((0.0, 0.0), |&p| frame.px(p));
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, "<title>{}</title>", escape(title));
    // One arrowhead per car colour, turned along the path.
    s.push_str("<defs>\n");
    for (k, color) in COLORS.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<marker id="arrow{k}" viewBox="0 0 10 10" refX="6" refY="5" markerWidth="7" markerHeight="7" orient="auto"><path d="M0,1 L10,5 L0,9 z" fill="{color}"/></marker>"#
        );
    }
    s.push_str("</defs>\n");
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#fafafa"/>"##);
    let _ = writeln!(
        s,
        r##"<text class="title" x="12" y="22" font-size="15" font-weight="bold" fill="#222">{}</text>"##,
        escape(title)
    );
    for &(u, v) in edges {
        let (a, b) = (at(u), at(v));
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#bbb" stroke-width="2"/>"##,
            a.0, a.1, b.0, b.1
        );
    }
    for (i, v) in spec.vertices.iter().enumerate() {
        let (x, y) = at(i as u16);
        let _ = writeln!(s, "{}", glyph(v.kind, x, y));
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.1}" fill="#333">{}</text>"##,
            x + 9.0,
            y - 6.0,
            escape(&v.name)
        );
    }
    // Cars side by side on shared roads: each a few pixels from the middle.
    // Cars side by side on shared roads: 4 px apart, a band of 24 px at
    // most for a large team.
    let apart = (24.0 / cars.len() as f64).min(4.0);
    let spread = |k: usize| (k as f64 - (cars.len() as f64 - 1.0) / 2.0) * apart;
    for (k, (name, path)) in cars.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let d = spread(k);
        let points: Vec<(f64, f64)> = path
            .iter()
            .map(|&v| {
                let (x, y) = at(v);
                (x + d, y + d)
            })
            .collect();
        let text: Vec<String> = points.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
        let arrow = k % COLORS.len();
        let _ = writeln!(
            s,
            r#"<polyline class="trajectory" data-car="{}" points="{}" fill="none" stroke="{color}" stroke-width="2" stroke-opacity="0.8" marker-mid="url(#arrow{arrow})" marker-end="url(#arrow{arrow})"/>"#,
            escape(name),
            text.join(" ")
        );
        if let Some(&(x, y)) = points.first() {
            let _ = writeln!(
                s,
                r#"<text x="{x:.1}" y="{y:.1}" fill="{color}" font-weight="bold">{}</text>"#,
                escape(name)
            );
        }
    }
    draw_marks(&mut s, spec, marks, &at, cars);
    if let Some(notes) = city {
        city_marks(&mut s, spec, &at, cars, notes);
    }
    if panel {
        draw_panel(&mut s, map_w, cars, marks, spec, city.is_some());
    }
    s.push_str("</svg>\n");
    s
}

/// The numbered markers of services and meetings, stacked where several
/// are at one place.
fn draw_marks(
    s: &mut String,
    spec: &WorldSpec,
    marks: &[Marker],
    at: &dyn Fn(u16) -> (f64, f64),
    cars: &[(&str, Vec<u16>)],
) {
    let mut stacked = Stack::default();
    for (n, m) in marks.iter().enumerate() {
        let depth = stacked.depth(m.vertex);
        let (x, y) = at(m.vertex);
        let (x, y) = (x - 18.0, y + 16.0 + 17.0 * depth as f64);
        let names: Vec<&str> =
            m.cars.iter().filter_map(|&(k, _)| cars.get(k).map(|c| c.0)).collect();
        let color = match (m.meeting, m.cars.first()) {
            (false, Some(&(k, _))) => COLORS[k % COLORS.len()],
            _ => "#222",
        };
        let shape = if m.meeting {
            format!(
                r#"<path d="M{x:.1},{:.1} L{:.1},{y:.1} L{x:.1},{:.1} L{:.1},{y:.1} z" fill="{color}"/>"#,
                y - 8.0,
                x + 8.0,
                y + 8.0,
                x - 8.0
            )
        } else {
            format!(r#"<circle cx="{x:.1}" cy="{y:.1}" r="7" fill="{color}"/>"#)
        };
        let _ = writeln!(
            s,
            r##"<g class="{}" data-n="{}" data-request="{}" data-vertex="{}" data-t="{:.1}" data-cars="{}">{shape}<text x="{x:.1}" y="{:.1}" fill="#fff" font-size="9" text-anchor="middle">{}</text><text x="{:.1}" y="{:.1}" fill="#222">{} {:.1} s</text></g>"##,
            if m.meeting { "meeting" } else { "service" },
            n + 1,
            escape(&m.request),
            escape(vertex_name(spec, m.vertex)),
            m.t,
            escape(&names.join(" ")),
            y + 3.0,
            n + 1,
            x + 11.0,
            y + 4.0,
            escape(&m.request),
            m.t
        );
    }
}

/// The legend and the list of services, right of the map.
fn draw_panel(
    s: &mut String,
    x: f64,
    cars: &[(&str, Vec<u16>)],
    marks: &[Marker],
    spec: &WorldSpec,
    city: bool,
) {
    let x = x + 10.0;
    let mut y = TITLE + 16.0;
    let _ = writeln!(s, r#"<g class="legend">"#);
    let _ = writeln!(
        s,
        r##"<text x="{x:.1}" y="{y:.1}" font-weight="bold" fill="#222">Legend</text>"##
    );
    for (k, (name, _)) in cars.iter().enumerate() {
        y += 18.0;
        let color = COLORS[k % COLORS.len()];
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="3" marker-end="url(#arrow{})"/><text x="{:.1}" y="{y:.1}" fill="#222">{} (direction of travel)</text>"##,
            y - 4.0,
            x + 26.0,
            y - 4.0,
            k % COLORS.len(),
            x + 34.0,
            escape(name)
        );
    }
    for (kind, what) in [
        (Kind::Intersection, "intersection (traffic light)"),
        (Kind::Lot, "parking lot (where requests are served)"),
        (Kind::Lane, "lane"),
    ] {
        y += 18.0;
        let _ = writeln!(
            s,
            r##"{}<text x="{:.1}" y="{y:.1}" fill="#222">{what}</text>"##,
            glyph(kind, x + 10.0, y - 4.0),
            x + 34.0
        );
    }
    y += 18.0;
    let _ = writeln!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="7" fill="#888"/><text x="{:.1}" y="{y:.1}" fill="#222">n: a service, numbered in order of time</text>"##,
        x + 10.0,
        y - 4.0,
        x + 34.0
    );
    y += 18.0;
    let _ = writeln!(
        s,
        r##"<path d="M{:.1},{:.1} l8,8 l-8,8 l-8,-8 z" fill="#222"/><text x="{:.1}" y="{y:.1}" fill="#222">n: a meeting (a shared request, served together)</text>"##,
        x + 10.0,
        y - 12.0,
        x + 34.0
    );
    if city {
        y = city_legend(s, x, y + 28.0) - 18.0;
    }
    let _ = writeln!(s, "</g>");
    if marks.is_empty() {
        return;
    }
    y += 28.0;
    let _ = writeln!(s, r#"<g class="services">"#);
    let _ = writeln!(
        s,
        r##"<text x="{x:.1}" y="{y:.1}" font-weight="bold" fill="#222">Services and meetings</text>"##
    );
    for (n, m) in marks.iter().enumerate() {
        y += 18.0;
        let names: Vec<&str> =
            m.cars.iter().filter_map(|&(k, _)| cars.get(k).map(|c| c.0)).collect();
        let what = if m.meeting {
            format!("meeting of {}", names.join(", "))
        } else {
            format!("by {}", names.join(", "))
        };
        let _ = writeln!(
            s,
            r##"<text x="{x:.1}" y="{y:.1}" fill="#222">{}. {:.1} s  {} at {}, {}</text>"##,
            n + 1,
            m.t,
            escape(&m.request),
            escape(vertex_name(spec, m.vertex)),
            escape(&what)
        );
    }
    let _ = writeln!(s, "</g>");
}

/// How many marks were already put at each vertex, to stack the next.
#[derive(Default)]
struct Stack(Vec<(u16, usize)>);

impl Stack {
    /// The place of the next mark at `v`: 0 for the first.
    fn depth(&mut self, v: u16) -> usize {
        match self.0.iter_mut().find(|(u, _)| *u == v) {
            Some((_, d)) => {
                *d += 1;
                *d
            }
            None => {
                self.0.push((v, 0));
                0
            }
        }
    }
}

fn vertex_name(spec: &WorldSpec, v: u16) -> &str {
    spec.vertices.get(usize::from(v)).map_or("?", |v| v.name.as_str())
}

/// The mark of a vertex of `kind` centred at (`x`, `y`).
fn glyph(kind: Kind, x: f64, y: f64) -> String {
    match kind {
        Kind::Intersection => format!(
            r##"<rect x="{:.1}" y="{:.1}" width="14" height="14" fill="#555"/>"##,
            x - 7.0,
            y - 7.0
        ),
        Kind::Lot => format!(
            r##"<circle cx="{x:.1}" cy="{y:.1}" r="8" fill="#fff" stroke="#333" stroke-width="2"/>"##
        ),
        Kind::Lane | Kind::Region => {
            format!(r##"<circle cx="{x:.1}" cy="{y:.1}" r="3" fill="#888"/>"##)
        }
    }
}

/// `t` with the characters XML and HTML give a meaning escaped.
pub fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}
