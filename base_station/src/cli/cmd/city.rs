//! `rule-station city M.toml --svg FILE`: the mission drawn before any
//! plan (`sim_hal::svg::draw_city`), to check a city, its requests and its
//! robots before writing a task for them.

use std::process::ExitCode;

use crate::cli::CliError;
use crate::cli::args::CityArgs;
use crate::diagnostic::InputError;
use crate::mission::{Mission, VertexKind};

/// Runs the command.
///
/// # Errors
/// A bad mission (exit 2, located) or a file that cannot be written.
pub fn run(args: &CityArgs) -> Result<ExitCode, CliError> {
    let mission = Mission::load(&args.mission)?;
    let spec = crate::simulation::city_spec(&mission);
    let notes = notes(&mission);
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
    let svg = sim_hal::svg::draw_city(&spec, &crate::simulation::edges(&mission), &title, &notes);
    let io = |e: std::io::Error| InputError::file(&args.svg, format!("cannot write: {e}"));
    if let Some(dir) = args.svg.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(&args.svg, svg).map_err(io)?;
    crate::cli::note(format!("wrote {}", args.svg.display()));
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

/// The requests where they occur, with who serves them (the owners, or
/// the capability and how many), and every robot's `avoid` vertices.
fn notes(mission: &Mission) -> sim_hal::svg::CityNotes {
    let mut notes = sim_hal::svg::CityNotes::default();
    let reqs = &mission.requests;
    for (d, name) in reqs.names.names().iter().enumerate() {
        let Some(&first) = reqs.copies[d].first() else { continue };
        let who = match &reqs.by[d] {
            Some(c) => format!("{} {}", c.count, c.name),
            None => {
                let owners: Vec<&str> = mission
                    .distribution
                    .owners(first)
                    .iter()
                    .map(|&i| mission.robots[i].name.as_str())
                    .collect();
                owners.join(", ")
            }
        };
        for &v in mission.locations(first) {
            notes.requests.push((v.index() as u16, format!("{name}: {who}")));
        }
    }
    for (i, r) in mission.robots.iter().enumerate() {
        for (v, &avoid) in r.avoid.iter().enumerate() {
            if avoid {
                notes.avoid.push((i, v as u16));
            }
        }
    }
    notes
}
