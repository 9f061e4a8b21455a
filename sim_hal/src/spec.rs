//! What a simulation is made of: the city, the requests' owners and the
//! cars with their strategy tables. The base station builds a [`WorldSpec`]
//! from a compiled mission; nothing here depends on the synthesis.

use robot_fw::time::Duration;

/// The kind of a vertex, as in the mission.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// An intersection with traffic lights.
    Intersection,
    /// One lane of a road.
    Lane,
    /// A parking lot.
    Lot,
    /// A region of a general partition.
    Region,
}

/// One vertex of the city.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexSpec {
    /// Its name.
    pub name: String,
    /// Its kind.
    pub kind: Kind,
    /// Its position in metres, if known (the others are laid out,
    /// [`crate::layout`]).
    pub at: Option<[f64; 2]>,
    /// Robots at this vertex can talk to each other.
    pub comm: bool,
}

/// One car.
#[derive(Clone, Debug, PartialEq)]
pub struct CarSpec {
    /// Its name.
    pub name: String,
    /// The vertex it starts at.
    pub start: u16,
    /// Its strategy table, as flashed.
    pub table: Vec<u8>,
}

/// A city, its requests and a team of cars.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldSpec {
    /// The vertices, by index.
    pub vertices: Vec<VertexSpec>,
    /// The directed edges between them (for the layout of the vertices
    /// without positions, and the pictures).
    pub edges: Vec<(u16, u16)>,
    /// The request names, by index.
    pub requests: Vec<String>,
    /// For each request, the indices of the cars that own it.
    pub owners: Vec<Vec<usize>>,
    /// The plan hash the cars' firmware expects.
    pub plan_hash: u64,
    /// The team, in robot-index order.
    pub cars: Vec<CarSpec>,
}

/// Knobs of a simulation run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Seeds every random choice (speeds, light phases, radio faults).
    pub seed: u64,
    /// Probability that a radio frame is lost, per receiver.
    pub loss: f64,
    /// Probability that a delivered frame is delivered twice.
    pub dup: f64,
    /// Frames are delayed uniformly by up to this much (which reorders them).
    pub max_delay: Duration,
    /// The simulation step.
    pub tick: Duration,
    /// Give up after this much simulated time.
    pub time_limit: Duration,
    /// Declare a deadlock after this long without any car moving or any
    /// service starting or ending.
    pub stall: Duration,
    /// The traffic-light cycle: half green for east-west approaches, half
    /// for north-south ones, with a random phase per intersection.
    pub light_cycle: Duration,
    /// Time from being in front of a lot to being parked.
    pub park: Duration,
    /// Car speeds are drawn uniformly from this range, in m/s.
    pub speed: (f64, f64),
    /// A car closer than this behind another on the same lane stops.
    pub gap: f64,
    /// The firmware's timings.
    pub executor: robot_fw::Config,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 0,
            loss: 0.0,
            dup: 0.0,
            max_delay: Duration::from_millis(0),
            tick: Duration::from_millis(10),
            time_limit: Duration::from_secs(3600),
            stall: Duration::from_secs(120),
            light_cycle: Duration::from_secs(8),
            park: Duration::from_millis(800),
            speed: (0.2, 0.3),
            gap: 0.12,
            executor: robot_fw::Config::default(),
        }
    }
}
