//! The mission file (`mission.toml`).
//!
//! The task language needs only the mission's alphabet: the keys of its
//! `[requests]` table, in the order they are written. Each value names where
//! the request occurs, a vertex or a list of vertices; the rest of the
//! mission (city, robots, communication) is read by the synthesis.

use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use serde::Deserialize;
use toml::Spanned;

use crate::automata::Alphabet;
use crate::automata::alphabet::AlphabetError;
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
            return Err(
                InputError::file(path, "the mission has no [requests] table")
                    .with_help("declare every request under [requests], e.g. `L1 = \"P1\"`"),
            );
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
            Location::deserialize(value.get_ref().clone()).map_err(|_| {
                InputError::at(
                    path,
                    src,
                    value.span(),
                    format!(
                        "the location of request `{}` must be a vertex name or a list of them",
                        name.get_ref()
                    ),
                    "expected a string or a list of strings",
                    None,
                )
            })?;
            alphabet.push(name.get_ref().clone()).map_err(|e| {
                let label = match e {
                    AlphabetError::Duplicate(_) => "declared again here",
                    _ => "not a valid request name",
                };
                InputError::at(path, src, name.span(), e.to_string(), label, None)
            })?;
        }
        Ok(MissionAlphabet {
            name: raw.name,
            alphabet,
            path: path.to_owned(),
        })
    }
}

/// A TOML error located in `path`.
pub fn toml_error(path: &Path, src: &str, e: &toml::de::Error) -> InputError {
    let span = e.span().unwrap_or(0..0);
    InputError::at(
        path,
        src,
        span,
        format!("invalid TOML: {}", e.message()),
        "here",
        None,
    )
}

/// The mission file that goes with `task`: `mission.toml` beside it.
pub fn default_mission_path(task: &Path) -> PathBuf {
    task.parent().unwrap_or(Path::new(".")).join("mission.toml")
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
        assert!(
            parse("name = \"x\"\n")
                .unwrap_err()
                .message()
                .contains("no [requests]")
        );
        assert!(
            parse("[requests]\n")
                .unwrap_err()
                .message()
                .contains("empty")
        );
    }
}
