//! `rule-station city M.toml --svg FILE --html FILE`: the mission drawn
//! before any plan (`sim_hal::svg::draw_city`), to check a city, its
//! requests and its robots before writing a task for them; the HTML page
//! lists them beside the picture.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::CityArgs;
use crate::diagnostic::InputError;
use crate::mission::{Mission, VertexKind};
use crate::simulation::{notes, owners, requests};

/// Runs the command.
///
/// # Errors
/// A bad mission (exit 2, located) or a file that cannot be written.
pub fn run(args: &CityArgs) -> Result<ExitCode, CliError> {
    let mission = match Mission::load(&args.mission) {
        Ok(m) => m,
        Err(e) => {
            draw_error(args, &e);
            return Err(e.into());
        }
    };
    let city = &mission.city;
    let count = |k: VertexKind| city.vertices().filter(|&v| city.kind(v) == k).count();
    let summary = format!(
        "{}: {} vertices ({} intersections, {} lanes, {} lots, {} regions), {} edges, {} requests, {} robots",
        mission.name,
        city.len(),
        count(VertexKind::Intersection),
        count(VertexKind::Lane),
        count(VertexKind::Lot),
        count(VertexKind::Region),
        crate::simulation::edges(&mission).len(),
        mission.requests.names.len(),
        mission.robots.len()
    );
    let title = format!("{summary}: the city before any plan");
    let svg = picture(&mission, &title);
    if let Some(path) = &args.svg {
        crate::cli::write_file(path, &svg)?;
    }
    if let Some(path) = &args.html {
        crate::cli::write_file(path, &html(&mission, &title, &svg))?;
    }
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

/// The city of a mission with an error about places of it
/// ([`InputError::places`]): the city alone (its vertices and roads, or its
/// declared vertices when a road is wrong), the places ringed in red and
/// the error beside them, under the error as the title. Nothing is drawn
/// for an error about no place, or when even the vertices do not parse.
fn draw_error(args: &CityArgs, e: &InputError) {
    if e.places().is_empty() {
        return;
    }
    let Ok(src) = std::fs::read_to_string(&args.mission) else { return };
    let Ok(city) = crate::mission::city_of(&args.mission, &src) else { return };
    let spec = crate::simulation::city_alone_spec(&city);
    let mut notes = sim_hal::svg::CityNotes::default();
    for place in e.places() {
        if let Some(v) = city.lookup(place) {
            notes.errors.push((v.to_u16(), e.message().to_owned()));
        }
    }
    if notes.errors.is_empty() {
        return;
    }
    let title = format!("{e} (the place is ringed in red)");
    let svg = sim_hal::svg::draw_city(&spec, &spec.edges, &title, &notes);
    if let Some(path) = &args.svg {
        let _ = crate::cli::write_file(path, &svg);
    }
    if let Some(path) = &args.html {
        let page = format!(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n</head>\n<body>\n<h1>{t}</h1>\n{svg}</body>\n</html>\n",
            t = sim_hal::svg::escape(&title)
        );
        let _ = crate::cli::write_file(path, &page);
    }
}

/// The city alone, titled `title`.
fn picture(mission: &Mission, title: &str) -> String {
    let spec = crate::simulation::city_spec(mission);
    sim_hal::svg::draw_city(&spec, &crate::simulation::edges(mission), title, &notes(mission))
}

/// The page of `city --html`, titled `title`.
pub(crate) fn page(mission: &Mission, title: &str) -> String {
    html(mission, title, &picture(mission, title))
}

/// One self-contained page (inline style and script, nothing fetched): the
/// picture, and beside it a row per request (where it occurs, who serves
/// it), per robot (start, requests, capabilities, `avoid`) and per
/// communication vertex; pointing at a row lights its vertices on the map
/// (the rows' `data-vertices` are the SVG marks' `data-vertex`).
fn html(mission: &Mission, title: &str, svg: &str) -> String {
    use sim_hal::svg::escape;
    use std::fmt::Write as _;
    let city = &mission.city;
    let place = |v: crate::mission::Vertex| format!("{} ({})", city.name(v), city.kind(v).name());
    // The marks' `data-vertex`: vertex names.
    let ids = |vs: &[crate::mission::Vertex]| {
        vs.iter().map(|&v| city.name(v)).collect::<Vec<_>>().join(" ")
    };
    let mut rows = String::new();
    for (name, first, by) in requests(mission) {
        let locs = mission.locations(first);
        let who = match by {
            Some((count, can)) => format!("{count} robot(s) that can {can}"),
            None => owners(mission, first),
        };
        let wheres: Vec<String> = locs.iter().map(|&v| place(v)).collect();
        let _ = writeln!(
            rows,
            r#"<tr class="request" data-request="{}" data-vertices="{}"><td>{}</td><td>{}</td><td>{}</td></tr>"#,
            escape(name),
            ids(locs),
            escape(name),
            escape(&wheres.join(", ")),
            escape(&who)
        );
    }
    let mut robots = String::new();
    for r in &mission.robots {
        let avoid: Vec<crate::mission::Vertex> =
            city.vertices().filter(|v| r.avoid.get(v.index()).copied().unwrap_or(false)).collect();
        let serves: Vec<&str> =
            r.serves.symbols().iter().map(|&s| mission.alphabet.name(s)).collect();
        let mut marked = vec![r.start];
        marked.extend(&avoid);
        let _ = writeln!(
            robots,
            r#"<tr class="robot" data-robot="{}" data-vertices="{}"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>"#,
            escape(&r.name),
            ids(&marked),
            escape(&r.name),
            escape(&place(r.start)),
            escape(&serves.join(", ")),
            escape(&r.can.join(", ")),
            escape(&avoid.iter().map(|&v| city.name(v)).collect::<Vec<_>>().join(", "))
        );
    }
    let comm: Vec<crate::mission::Vertex> =
        city.vertices().filter(|v| mission.comm.get(v.index()).copied().unwrap_or(false)).collect();
    let comm_row = format!(
        r#"<tr class="comm" data-vertices="{}"><td>{}</td></tr>"#,
        ids(&comm),
        escape(&comm.iter().map(|&v| city.name(v)).collect::<Vec<_>>().join(", "))
    );
    format!(
        r#"<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 1em; color: #222; }}
main {{ display: flex; flex-wrap: wrap; gap: 1.5em; align-items: flex-start; }}
.map svg {{ max-width: 100%; height: auto; border: 1px solid #ccc; }}
table {{ border-collapse: collapse; margin-bottom: 1.2em; }}
td, th {{ border: 1px solid #ccc; padding: 2px 6px; text-align: left; font-size: 90%; }}
tr[data-vertices]:hover {{ background: #ffd; cursor: pointer; }}
.lit {{ outline: 3px solid #f80; stroke: #f80 !important; stroke-width: 4 !important; }}
</style>
</head>
<body>
<h1>{title}</h1>
<main>
<div class="map">
{svg}
</div>
<div class="lists">
<h2>Requests</h2>
<table id="requests"><tr><th>request</th><th>where</th><th>served by</th></tr>
{rows}</table>
<h2>Robots</h2>
<table id="robots"><tr><th>robot</th><th>start</th><th>requests</th><th>can</th><th>avoid</th></tr>
{robots}</table>
<h2>Communication vertices</h2>
<table id="comm"><tr><th>where robots can talk</th></tr>
{comm_row}
</table>
</div>
</main>
<script>
// Pointing at a row lights the map's marks of its vertices.
for (const row of document.querySelectorAll('tr[data-vertices]')) {{
  const marks = () => row.dataset.vertices.split(' ').filter(v => v !== '')
    .flatMap(v => [...document.querySelectorAll('svg [data-vertex="' + CSS.escape(v) + '"]')]);
  row.addEventListener('mouseenter', () => marks().forEach(m => m.classList.add('lit')));
  row.addEventListener('mouseleave', () => marks().forEach(m => m.classList.remove('lit')));
}}
</script>
</body>
</html>
"#,
        title = escape(title),
    )
}
