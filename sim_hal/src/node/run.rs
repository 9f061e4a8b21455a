//! The plan run: wait-and-leave frames, the start, the fence, the stop
//! and the end of a plan.

use super::*;

impl<'c> CarNode<'c> {
    /// A frame on a sync key: its wait-and-leave frame if its sender, a
    /// peer of the team, signed it for `plan`'s run, else `None`
    /// (counted). The sender is read from the frame before its signature
    /// is checked, so a frame that names no peer, this car itself, or
    /// another plan costs no verification.
    pub fn on_sync(&mut self, now_us: u64, bytes: &[u8], plan: &Plan) -> Option<Vec<u8>> {
        let sender = sync_sender(bytes, plan.plan);
        if sender == Some(usize::from(self.cfg.robot)) {
            // Its own, passed on by the station: no news, no forgery.
            return None;
        }
        let key = sender.and_then(|i| plan.keys.identities.get(i));
        let Some(key) = key else {
            self.drop_frame(now_us, "a wait-and-leave frame (of no peer, or another plan)");
            return None;
        };
        if !self.sync_checks.spend(now_us) {
            self.drop_frame(now_us, "past the budget of signature checks (a flood?)");
            return None;
        }
        let frame = auth::open_car_signed(bytes, key, Context::Sync { run: plan.keys.run }).ok();
        if frame.is_none() {
            self.drop_frame(now_us, "a wait-and-leave frame (not signed by its sender)");
        }
        frame.map(<[u8]>::to_vec)
    }

    pub(super) fn send_sync(&mut self, frame: &[u8], run: u64) {
        let Ok(m) = SyncMessage::decode(frame) else { return };
        let name = self.cfg.world.requests.get(usize::from(m.request)).map_or("", String::as_str);
        let request = Keys::chunk(name, m.request);
        self.log(
            Level::Debug,
            format!("wait-and-leave message for {name} (occurrence {})", m.occurrence + 1),
        );
        let bytes = auth::car_signed(frame, &self.cfg.identity, Context::Sync { run });
        self.out.push_back(NodeOutput::Sync { request, occurrence: m.occurrence, bytes });
    }

    /// A plan begins to run at `now_us` (from its resume point, if any):
    /// the log line and the `Started` event.
    pub fn begin(&mut self, now_us: u64, plan: &Plan) {
        let step = plan.resume.map_or(0, |r| r.step);
        let scale = plan.scale as f64 / 1000.0;
        self.log(
            Level::Info,
            format!("started at step {step} of {} (simulated time x{scale:.2})", plan.steps),
        );
        self.event(now_us, EventKind::Started { step });
        self.last_pass_us = Some(now_us);
    }

    pub(super) fn fence_us(&self) -> u64 {
        u64::try_from(self.cfg.fence.as_micros()).unwrap_or(u64::MAX)
    }

    /// One pass of the running plan at `now_us`: `true` if it came later
    /// than the fence after the last one (the process was frozen or
    /// starved; it must not act on the plan any more).
    pub fn fenced(&mut self, now_us: u64) -> bool {
        let fence = self.fence_us();
        let gap = self.last_pass_us.map_or(0, |t| now_us.saturating_sub(t));
        self.last_pass_us = Some(now_us);
        if gap < fence {
            return false;
        }
        self.log(
            Level::Warn,
            format!(
                "no pass for {:.1} s (frozen or starved): another process may run this plan now; stopping it and waiting for a flash",
                gap as f64 / 1e6
            ),
        );
        true
    }

    /// Whether the station asked to stop `plan`, the running plan: to
    /// abort it ([`CarExit::Aborted`]), or to halt it for a replan
    /// ([`CarExit::Halted`]). A stop of another plan is forgotten.
    pub fn stop_asked(&mut self, plan: &Plan) -> Option<CarExit> {
        let (p, exit) = match self.asked {
            Some(Asked::Abort { plan }) => (plan, CarExit::Aborted),
            Some(Asked::Halt { plan }) => (plan, CarExit::Halted),
            _ => return None,
        };
        self.asked = None;
        (p == plan.plan).then_some(exit)
    }

    /// The running plan ended as `exit` at `now_us`: the last event
    /// (`Done`, `GaveUp`, `Aborted`) and the final status.
    pub fn finish(&mut self, now_us: u64, exit: CarExit) -> CarExit {
        match exit {
            CarExit::Done => {
                self.event(now_us, EventKind::Done);
                self.status.phase = Phase::Done;
            }
            CarExit::GaveUp => {
                self.status.phase = Phase::Aborted;
                let step = self.status.step;
                self.event(now_us, EventKind::GaveUp { step });
            }
            CarExit::Aborted | CarExit::Idle => {
                self.status.phase = Phase::Aborted;
                self.event(now_us, EventKind::Aborted);
            }
            CarExit::Fenced | CarExit::BoardLost => {
                self.status.phase = Phase::Fenced;
                self.event(now_us, EventKind::Aborted);
            }
            CarExit::Halted => {
                self.status.phase = Phase::Halted;
                self.event(now_us, EventKind::Aborted);
            }
        }
        self.last_pass_us = None;
        self.status.waiting_on = PeerSet::default();
        self.publish_status(now_us, true);
        exit
    }
}

/// One accepted plan, running on the simulated body: the executor over
/// the plan's table, the chassis, the firmware's queues. Fed the
/// wait-and-leave frames that arrived ([`PlanRun::deliver`]) and the wall
/// clock ([`PlanRun::tick`]); it says what it does through its node.
#[derive(Debug)]
pub struct PlanRun<'p> {
    plan: &'p Plan,
    brain: Brain<'p>,
    body: Chassis,
    io: CarIo,
    t0_us: u64,
    last_ms: u64,
}

/// What runs the plan: the executor in this process, or the firmware on
/// the car's board, behind its link (the process is then the board's body
/// and radio).
#[derive(Debug)]
enum Brain<'p> {
    Host(Executor<'p>),
    Board {
        board: &'p mut QemuCar,
        /// The absent robots last told to the board.
        absent: u64,
        /// The radio frames it refused, as it last counted them.
        refused: u32,
        /// The step it started at, until it says where it is.
        from: u16,
    },
}

impl Brain<'_> {
    fn progress(&self) -> FirmwareAt {
        match self {
            Brain::Host(e) => FirmwareAt::of(e.state()),
            Brain::Board { board, from, .. } => board
                .at
                .map_or(FirmwareAt { step: *from, phase: Phase::Moving, waiting: false }, |a| {
                    FirmwareAt { step: a.step, phase: a.phase, waiting: a.waiting }
                }),
        }
    }

    fn is_done(&self) -> bool {
        match self {
            Brain::Host(e) => e.is_done(),
            Brain::Board { board, .. } => board.is_done(),
        }
    }
}

impl<'p> PlanRun<'p> {
    /// Starts `plan` (from its resume point, if any) at `now_us`.
    ///
    /// # Errors
    /// A table accepted at the flash that does not load (a bug).
    pub fn start(node: &mut CarNode<'_>, plan: &'p Plan, now_us: u64) -> Result<Self, NetError> {
        Self::start_on(node, plan, now_us, None)
    }

    /// [`PlanRun::start`], on the car's `board` when it has one (flashed
    /// with the plan's table by the driver, [`Answer::ToBoard`]).
    ///
    /// # Errors
    /// A table accepted at the flash that does not load (a bug), or a
    /// board that does not answer.
    pub fn start_on(
        node: &mut CarNode<'_>,
        plan: &'p Plan,
        now_us: u64,
        board: Option<&'p mut QemuCar>,
    ) -> Result<Self, NetError> {
        let cfg = node.cfg;
        let start = plan.resume.map_or(node.status.vertex, |r| r.vertex);
        let mut io = CarIo::default();
        let brain = match board {
            Some(board) => {
                let lost = |e: QemuError| NetError(format!("the board does not answer: {e}"));
                board.configure(timings(&cfg.executor)).map_err(lost)?;
                match plan.resume {
                    Some(r) => board.resume(r.step, r.arrived),
                    None => board.start(),
                }
                .map_err(lost)?;
                node.begin(now_us, plan);
                let from = plan.resume.map_or(0, |r| r.step);
                Brain::Board { board, absent: 0, refused: 0, from }
            }
            None => {
                let mut exec = Executor::new(&plan.table, plan.plan, cfg.robot, cfg.executor)
                    .map_err(|e| {
                        NetError(format!("a table accepted at the flash does not load: {e}"))
                    })?;
                node.begin(now_us, plan);
                let outputs = match plan.resume {
                    Some(r) => exec.resume(r.step, r.arrived, Instant::ZERO),
                    None => exec.handle(robot_fw::Input::Start, Instant::ZERO),
                };
                for o in &outputs {
                    let _ = perform(&mut io, o);
                }
                Brain::Host(exec)
            }
        };
        Ok(PlanRun {
            plan,
            brain,
            body: Chassis::new(start, cfg.speed),
            io,
            t0_us: now_us,
            last_ms: 0,
        })
    }

    /// The step the executor is at.
    pub fn step(&self) -> u16 {
        self.brain.progress().step
    }

    /// The plan and step, as a flash refused as busy names them.
    pub fn busy(&self) -> (u64, u16) {
        (self.plan.plan, self.step())
    }

    /// A wait-and-leave frame that arrived (already checked by
    /// [`CarNode::on_sync`]).
    pub fn deliver(&mut self, frame: Vec<u8>) {
        self.io.inbox.push_back(frame);
    }

    /// One pass at `now_us`: the run limit, a stop of this plan, the
    /// body and the firmware, the frames and events they produce. The
    /// end of the plan, when it ends.
    pub fn tick(&mut self, node: &mut CarNode<'_>, now_us: u64) -> Option<CarExit> {
        let cfg = node.cfg;
        if node.fenced(now_us) {
            return Some(self.end(node, now_us, CarExit::Fenced));
        }
        // The run limit first: a car starved past it gave the plan up
        // then, even when the station's stop reaches it in the same pass.
        let elapsed = now_us.saturating_sub(self.t0_us);
        let limit = cfg.run_limit.map(|l| u64::try_from(l.as_micros()).unwrap_or(u64::MAX));
        if limit.is_some_and(|l| elapsed >= l) {
            node.log(Level::Warn, "run limit reached: giving the plan up");
            return Some(self.end(node, now_us, CarExit::GaveUp));
        }
        if let Some(exit) = node.stop_asked(self.plan) {
            if exit == CarExit::Halted {
                node.log(
                    Level::Info,
                    "halted by the station for a replan; waiting for a new table",
                );
            }
            return Some(self.end(node, now_us, exit));
        }
        let now = (u128::from(elapsed) * u128::from(self.plan.scale) / 1_000_000) as u64;
        let kinds =
            |v: u16| cfg.world.vertices.get(usize::from(v)).map_or(Kind::Region, |v| v.kind);
        {
            let n = &*node;
            let green = |v: u16, from: u16, _t: u64| n.green(now_us, v, from);
            let dt = now.saturating_sub(self.last_ms);
            self.body.advance(now, dt, kinds, cfg.park.total_millis(), green, &mut self.io.sensors);
        }
        self.last_ms = now;
        self.io.now = Instant::from_millis(now);
        let bad_frames = match &mut self.brain {
            Brain::Host(exec) => {
                exec.set_absent(node.absent(now_us));
                u32::from(run_once(exec, &mut self.io).unwrap_or_default().bad_frames)
            }
            Brain::Board { board, absent, refused, .. } => {
                let gone = node.absent(now_us).0;
                let pass = (if *absent == gone { Ok(()) } else { board.set_absent(gone) })
                    .and_then(|()| board.tick(&mut self.io));
                match pass {
                    Ok(total) => {
                        *absent = gone;
                        let new = total.saturating_sub(*refused);
                        *refused = total;
                        new
                    }
                    Err(e) => {
                        node.log(
                            Level::Warn,
                            format!(
                                "the board is gone ({e}): stopping the plan; a fresh board waits for a flash"
                            ),
                        );
                        return Some(self.end(node, now_us, CarExit::BoardLost));
                    }
                }
            }
        };
        if bad_frames > 0 {
            node.log(Level::Warn, format!("refused {bad_frames} malformed sync frame(s)"));
        }
        for cmd in std::mem::take(&mut self.io.commands) {
            self.body.command(cmd, &node.pos);
        }
        // The events first: a peer that hears this pass's wait-and-leave
        // frame and serves may report it before this car's arrival would
        // reach the station, were the frames sent first.
        let at = self.brain.progress();
        let changed = node.firmware_said(now_us, std::mem::take(&mut self.io.reports), at);
        for frame in std::mem::take(&mut self.io.outbox) {
            node.send_sync(&frame, self.plan.keys.run);
        }
        if self.brain.is_done() {
            return Some(self.end(node, now_us, CarExit::Done));
        }
        node.publish_status(now_us, changed);
        None
    }
}

impl PlanRun<'_> {
    /// The plan ends as `exit`: the car stops, a board halts its strategy
    /// (so that it takes the next flash), and the node says so.
    fn end(&mut self, node: &mut CarNode<'_>, now_us: u64, exit: CarExit) -> CarExit {
        let _ = perform(&mut self.io, &robot_fw::Output::Stop);
        if let Brain::Board { board, .. } = &mut self.brain {
            if exit != CarExit::BoardLost && board.halt().is_err() {
                node.log(Level::Warn, "the board does not answer its halt");
            }
        }
        node.finish(now_us, exit)
    }
}

/// Where the firmware is, as the status says it: its step, the phase, and
/// whether it waits at a meeting (else the status names nobody it waits for).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FirmwareAt {
    /// The step (`u16::MAX` once done).
    pub step: u16,
    /// The phase.
    pub phase: Phase,
    /// Waiting at a meeting for peers.
    pub waiting: bool,
}

impl FirmwareAt {
    /// Where an executor in `state` is.
    pub fn of(state: State) -> FirmwareAt {
        let (step, phase, waiting) = state.progress();
        FirmwareAt { step, phase, waiting }
    }
}
