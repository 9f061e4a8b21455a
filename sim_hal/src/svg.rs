//! An SVG drawing of the city and each car's trajectory.

use std::fmt::Write;

use crate::spec::{Kind, WorldSpec};
use crate::world::SimReport;

const COLORS: [&str; 8] =
    ["#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// The SVG text: vertices (intersections as squares, lots as circles,
/// lanes as dots) with their names, the edges `edges` in grey, and each
/// car's path through the vertices it reached, in its own colour.
pub fn draw(spec: &WorldSpec, edges: &[(u16, u16)], report: &SimReport) -> String {
    let cars: Vec<(&str, Vec<u16>)> = report
        .cars
        .iter()
        .map(|c| (c.name.as_str(), c.vertices.iter().map(|&(v, _)| v).collect()))
        .collect();
    render(spec, edges, &report.positions, &cars)
}

/// The city alone, each car's name at its start: the map to look at when
/// there is no plan to run.
pub fn draw_map(spec: &WorldSpec, edges: &[(u16, u16)]) -> String {
    let pos: Vec<[f64; 2]> = crate::world::layout(spec).iter().map(|p| [p.x, p.y]).collect();
    let cars: Vec<(&str, Vec<u16>)> =
        spec.cars.iter().map(|c| (c.name.as_str(), vec![c.start])).collect();
    render(spec, edges, &pos, &cars)
}

fn render(
    spec: &WorldSpec,
    edges: &[(u16, u16)],
    pos: &[[f64; 2]],
    cars: &[(&str, Vec<u16>)],
) -> String {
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
    let margin = 0.4;
    let scale = 200.0;
    let w = (x1 - x0 + 2.0 * margin) * scale;
    let h = (y1 - y0 + 2.0 * margin) * scale;
    // SVG's y axis points down; the city's up.
    let px = |p: [f64; 2]| ((p[0] - x0 + margin) * scale, (y1 - p[1] + margin) * scale);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#fafafa"/>"##);
    for &(u, v) in edges {
        let (a, b) = (px(pos[usize::from(u)]), px(pos[usize::from(v)]));
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#bbb" stroke-width="2"/>"##,
            a.0, a.1, b.0, b.1
        );
    }
    for (i, v) in spec.vertices.iter().enumerate() {
        let (x, y) = px(pos[i]);
        let shape = match v.kind {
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
        };
        let _ = writeln!(s, "{shape}");
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.1}" fill="#333">{}</text>"##,
            x + 9.0,
            y - 6.0,
            escape(&v.name)
        );
    }
    for (k, (name, path)) in cars.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let points: Vec<String> = path
            .iter()
            .map(|&v| {
                let (x, y) = px(pos[usize::from(v)]);
                // Offset each car a little so that shared paths stay visible.
                format!("{:.1},{:.1}", x + 3.0 * k as f64, y + 3.0 * k as f64)
            })
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="2" stroke-opacity="0.8"/>"#,
            points.join(" ")
        );
        if let Some(first) = points.first() {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" fill="{color}" font-weight="bold">{}</text>"#,
                first.split(',').next().unwrap_or("0"),
                first.split(',').nth(1).unwrap_or("0"),
                escape(name)
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
