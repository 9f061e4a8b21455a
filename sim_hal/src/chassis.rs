//! One car's body: where it is on the city graph, how it drives a segment at
//! its speed, and the sensor interrupts its motion raises. The whole-team
//! simulator ([`crate::world`]) and the car process (`sim_hal::net`, feature `zenoh`) both
//! drive their cars with it; obstacles between cars are the world's business.

use std::collections::VecDeque;

use nalgebra::Point2;
use robot_fw::Sensor;
use shared_proto::table::Primitive;

use crate::car::DriveCommand;
use crate::spec::Kind;

/// A car's position and motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Chassis {
    /// The vertex it is at (or leaving, while it drives to `target`).
    pub at: u16,
    /// The vertex it came from into `at`.
    pub came_from: u16,
    /// The vertex it drives to.
    pub target: Option<u16>,
    /// Metres driven on the current segment.
    pub progress: f64,
    /// Length of the current segment, in metres.
    pub length: f64,
    /// The firmware stopped the drive.
    pub stopped: bool,
    /// At an intersection, waiting to see green.
    pub await_green: bool,
    /// Parking ends at this simulated millisecond.
    pub parked_at: Option<u64>,
    /// Its speed in m/s.
    pub speed: f64,
}

impl Chassis {
    /// A car standing at `start`.
    pub fn new(start: u16, speed: f64) -> Self {
        Chassis {
            at: start,
            came_from: start,
            target: None,
            progress: 0.0,
            length: 0.0,
            stopped: false,
            await_green: false,
            parked_at: None,
            speed,
        }
    }

    /// Advances the car by `dt_ms` up to time `now_ms`, pushing the sensor
    /// interrupts it raises; `green(v, from, now_ms)` tells whether the light
    /// of intersection `v` facing a car coming from `from` is green. Returns
    /// `true` if the car moved.
    pub fn advance(
        &mut self,
        now_ms: u64,
        dt_ms: u64,
        kinds: impl Fn(u16) -> Kind,
        park_ms: u64,
        green: impl Fn(u16, u16, u64) -> bool,
        sensors: &mut VecDeque<Sensor>,
    ) -> bool {
        if let Some(t) = self.parked_at {
            if now_ms >= t {
                sensors.push_back(Sensor::Parked);
                self.parked_at = None;
            }
        }
        if self.await_green && green(self.at, self.came_from, now_ms) {
            sensors.push_back(Sensor::GreenLight);
            self.await_green = false;
        }
        let Some(target) = self.target else { return false };
        if self.stopped {
            return false;
        }
        self.progress += self.speed * dt_ms as f64 / 1000.0;
        if self.progress >= self.length {
            self.came_from = self.at;
            self.at = target;
            self.target = None;
            sensors.push_back(Sensor::Arrived);
            match kinds(target) {
                Kind::Intersection => {
                    sensors.push_back(Sensor::AtIntersection);
                    self.await_green = true;
                }
                Kind::Lane => sensors.push_back(Sensor::OnRoad),
                Kind::Lot => {
                    sensors.push_back(Sensor::AtLot);
                    self.parked_at = Some(now_ms + park_ms);
                }
                Kind::Region => {}
            }
        }
        true
    }

    /// Obeys a drive command of the firmware; `pos` are the vertex positions.
    pub fn command(&mut self, cmd: DriveCommand, pos: &[Point2<f64>]) {
        match cmd {
            DriveCommand::Stop => self.stopped = true,
            DriveCommand::Run(primitive, v) => {
                self.stopped = false;
                if self.target == Some(v) {
                    return; // resuming after an obstacle
                }
                self.await_green = false;
                self.parked_at = None;
                if primitive == Primitive::Hold || v == self.at {
                    return;
                }
                let (Some(to), Some(from)) =
                    (pos.get(usize::from(v)), pos.get(usize::from(self.at)))
                else {
                    return; // a vertex outside the city: the drive refuses it
                };
                self.target = Some(v);
                self.progress = 0.0;
                self.length = (to - from).norm();
            }
        }
    }
}

/// Whether the light of intersection `v` is green for a car coming from
/// `from`, given which axis is green there: approaches along the east-west
/// axis (the larger coordinate difference is in x) see the east-west phase.
pub fn green_for_axis(pos: &[Point2<f64>], v: u16, from: u16, east_west_green: bool) -> bool {
    let (Some(a), Some(b)) = (pos.get(usize::from(v)), pos.get(usize::from(from))) else {
        return false;
    };
    let d = a - b;
    (d.x.abs() >= d.y.abs()) == east_west_green
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn drives_a_segment_and_raises_the_sensors_of_its_end() {
        let pos = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(1.0, 1.0)];
        let kinds = |v: u16| [Kind::Lane, Kind::Intersection, Kind::Lot][usize::from(v)];
        let mut c = Chassis::new(0, 0.5);
        let mut s = VecDeque::new();
        c.command(DriveCommand::Run(Primitive::GoStraight, 1), &pos);
        assert!(c.advance(1000, 1000, kinds, 500, |_, _, _| false, &mut s));
        assert!(s.is_empty(), "halfway there");
        c.advance(2000, 1000, kinds, 500, |_, _, _| false, &mut s);
        assert_eq!(s.drain(..).collect::<Vec<_>>(), [Sensor::Arrived, Sensor::AtIntersection]);
        assert_eq!((c.at, c.came_from, c.target), (1, 0, None));
        // Red until the light turns.
        c.advance(2100, 100, kinds, 500, |_, _, _| false, &mut s);
        assert!(s.is_empty());
        c.advance(2200, 100, kinds, 500, |v, from, _| green_for_axis(&pos, v, from, true), &mut s);
        assert_eq!(s.drain(..).collect::<Vec<_>>(), [Sensor::GreenLight]);
        // Into the lot: parked after the parking time.
        c.command(DriveCommand::Run(Primitive::TurnLeft, 2), &pos);
        c.advance(4200, 2000, kinds, 500, |_, _, _| false, &mut s);
        assert_eq!(s.drain(..).collect::<Vec<_>>(), [Sensor::Arrived, Sensor::AtLot]);
        c.advance(4600, 400, kinds, 500, |_, _, _| false, &mut s);
        assert!(s.is_empty());
        c.advance(4700, 100, kinds, 500, |_, _, _| false, &mut s);
        assert_eq!(s.drain(..).collect::<Vec<_>>(), [Sensor::Parked]);
    }

    #[test]
    fn stops_and_resumes_and_refuses_unknown_vertices() {
        let pos = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0)];
        let mut c = Chassis::new(0, 1.0);
        c.command(DriveCommand::Run(Primitive::GoStraight, 9), &pos);
        assert_eq!(c.target, None);
        c.command(DriveCommand::Run(Primitive::GoStraight, 1), &pos);
        c.command(DriveCommand::Stop, &pos);
        let mut s = VecDeque::new();
        assert!(!c.advance(500, 500, |_| Kind::Lane, 0, |_, _, _| true, &mut s));
        c.command(DriveCommand::Run(Primitive::GoStraight, 1), &pos);
        assert!(c.advance(1000, 1000, |_| Kind::Lane, 0, |_, _, _| true, &mut s));
        assert_eq!(s.drain(..).collect::<Vec<_>>(), [Sensor::Arrived, Sensor::OnRoad]);
    }
}
