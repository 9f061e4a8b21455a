//! The key expressions of one mission's deployment, and the names that
//! may be a chunk of one.

use super::NetError;

/// Checks that `name` can be one chunk of a key expression: letters,
/// digits, `_`, `-` and `.` only.
///
/// # Errors
/// The name, and what it names, in words.
pub fn check_chunk(what: &str, name: &str) -> Result<(), NetError> {
    if !name.is_empty()
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
    {
        Ok(())
    } else {
        Err(NetError(format!(
            "{what} `{name}` cannot be part of a zenoh key expression: use letters, digits, `_`, `-` and `.` only"
        )))
    }
}

/// The key expressions of one mission.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    root: String,
}

impl Keys {
    /// The keys under `rule/<mission>`.
    ///
    /// # Errors
    /// A mission name that cannot be a key chunk.
    pub fn new(mission: &str) -> Result<Keys, NetError> {
        check_chunk("mission name", mission)?;
        Ok(Keys { root: format!("rule/{mission}") })
    }

    /// `rule/<mission>`.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Where a car takes its table.
    pub fn table(&self, car: &str) -> String {
        format!("{}/car/{car}/table", self.root)
    }

    /// A car's status.
    pub fn status(&self, car: &str) -> String {
        format!("{}/car/{car}/status", self.root)
    }

    /// A car's events.
    pub fn events(&self, car: &str) -> String {
        format!("{}/car/{car}/events", self.root)
    }

    /// A car's liveliness token.
    pub fn alive(&self, car: &str) -> String {
        format!("{}/car/{car}/alive", self.root)
    }

    /// Every car's `what` (`status`, `events`, `alive`).
    pub fn every_car(&self, what: &str) -> String {
        format!("{}/car/*/{what}", self.root)
    }

    /// Commands to the team.
    pub fn control(&self) -> String {
        format!("{}/control", self.root)
    }

    /// One intersection's lights.
    pub fn light(&self, vertex: &str) -> String {
        format!("{}/light/{vertex}", self.root)
    }

    /// Every intersection's lights.
    pub fn lights(&self) -> String {
        format!("{}/light/*", self.root)
    }

    /// The wait-and-leave messages of one occurrence of a shared request.
    pub fn sync(&self, request: &str, occurrence: u16) -> String {
        format!("{}/sync/{request}/{occurrence}", self.root)
    }

    /// Every wait-and-leave message (the cars' own, and those the
    /// station passes on).
    pub fn every_sync(&self) -> String {
        format!("{}/sync/**", self.root)
    }

    /// Where the station passes on to car `car` a peer's wait-and-leave
    /// frame that the car's own link to that peer no longer carries: its
    /// inbox, which that car alone subscribes to (a frame passed on
    /// reaches the one car that needs it, not the whole team).
    pub fn inbox(&self, car: &str) -> String {
        format!("{}/car/{car}/sync", self.root)
    }

    /// The station's own key: an operator's signed requests to the running
    /// station (a replan without lost robots).
    pub fn station(&self) -> String {
        format!("{}/station", self.root)
    }

    /// `name` as a key chunk, or `index` when the name has characters a key
    /// expression cannot hold (request names may contain `'`).
    pub fn chunk(name: &str, index: u16) -> String {
        if check_chunk("", name).is_ok() { name.to_owned() } else { index.to_string() }
    }

    /// The car named in a key of [`Keys::every_car`], if it is one.
    pub fn car_of<'k>(&self, key: &'k str) -> Option<&'k str> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix("/car/")?;
        rest.split('/').next()
    }
}
