//! A simulated car's hardware: queues between the world and the firmware,
//! implementing every HAL trait of `robot-fw`.

use std::collections::VecDeque;
use std::convert::Infallible;

use robot_fw::Sensor;
use robot_fw::hal::{Clock, Drive, ErrorType, Radio, Sensors, Service};
use robot_fw::time::Instant;
use shared_proto::deploy::EventKind;
use shared_proto::table::Primitive;

/// A command the firmware gave to the car's drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveCommand {
    /// Run a primitive into a vertex.
    Run(Primitive, u16),
    /// Stop.
    Stop,
}

/// A report from the firmware through the service HAL.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Report {
    /// Service started.
    Begin(u16, Option<u16>),
    /// Service ended.
    End(u16),
    /// A step reached its vertex.
    Progress(u16, u16),
    /// Waiting at a meeting for the robots of the mask.
    Waiting(u16, u16, u64),
    /// A fault the firmware detected.
    Fault(robot_fw::Fault),
}

impl Report {
    /// The event of a run this report is, if it is one: what a car node
    /// says of it to the station ([`crate::node::CarNode::firmware_said`])
    /// and what the simulator logs ([`crate::SimReport::events`]), so both
    /// are judged by the same rules.
    pub fn event(&self) -> Option<EventKind> {
        match *self {
            Report::Progress(step, vertex) => Some(EventKind::Reached { step, vertex }),
            Report::Begin(request, occurrence) => {
                Some(EventKind::ServiceStart { request, occurrence })
            }
            Report::End(request) => Some(EventKind::ServiceEnd { request }),
            Report::Fault(robot_fw::Fault::StepTimeout { step, vertex }) => {
                Some(EventKind::StepTimeout { step, vertex })
            }
            Report::Waiting(..) | Report::Fault(_) => None,
        }
    }
}

/// The hardware of one simulated car, as the firmware sees it: interrupts
/// and frames queued by the world, commands and frames queued for it.
#[derive(Clone, Debug, Default)]
pub struct CarIo {
    /// The simulated time.
    pub now: Instant,
    /// Pending sensor interrupts.
    pub sensors: VecDeque<Sensor>,
    /// Received radio frames.
    pub inbox: VecDeque<Vec<u8>>,
    /// Frames the firmware sent.
    pub outbox: Vec<Vec<u8>>,
    /// Drive commands the firmware gave.
    pub commands: Vec<DriveCommand>,
    /// Service and progress reports.
    pub reports: Vec<Report>,
}

impl ErrorType for CarIo {
    type Error = Infallible;
}

impl Drive for CarIo {
    fn run(&mut self, primitive: Primitive, vertex: u16) -> Result<(), Infallible> {
        self.commands.push(DriveCommand::Run(primitive, vertex));
        Ok(())
    }

    fn stop(&mut self) -> Result<(), Infallible> {
        self.commands.push(DriveCommand::Stop);
        Ok(())
    }
}

impl Sensors for CarIo {
    fn next_event(&mut self) -> Result<Option<Sensor>, Infallible> {
        Ok(self.sensors.pop_front())
    }
}

impl Radio for CarIo {
    fn send(&mut self, frame: &[u8]) -> Result<(), Infallible> {
        self.outbox.push(frame.to_vec());
        Ok(())
    }

    fn receive<'b>(&mut self, buf: &'b mut [u8]) -> Result<Option<&'b [u8]>, Infallible> {
        while let Some(frame) = self.inbox.pop_front() {
            // A frame longer than the buffer cannot be ours: drop it.
            if let Some(dst) = buf.get_mut(..frame.len()) {
                dst.copy_from_slice(&frame);
                return Ok(Some(&buf[..frame.len()]));
            }
        }
        Ok(None)
    }
}

impl Clock for CarIo {
    fn now(&mut self) -> Result<Instant, Infallible> {
        Ok(self.now)
    }
}

impl Service for CarIo {
    fn begin(&mut self, request: u16, occurrence: Option<u16>) -> Result<(), Infallible> {
        self.reports.push(Report::Begin(request, occurrence));
        Ok(())
    }

    fn end(&mut self, request: u16) -> Result<(), Infallible> {
        self.reports.push(Report::End(request));
        Ok(())
    }

    fn progress(&mut self, step: u16, vertex: u16) -> Result<(), Infallible> {
        self.reports.push(Report::Progress(step, vertex));
        Ok(())
    }

    fn waiting(&mut self, request: u16, occurrence: u16, missing: u64) -> Result<(), Infallible> {
        self.reports.push(Report::Waiting(request, occurrence, missing));
        Ok(())
    }

    fn fault(&mut self, fault: robot_fw::Fault) -> Result<(), Infallible> {
        self.reports.push(Report::Fault(fault));
        Ok(())
    }
}
