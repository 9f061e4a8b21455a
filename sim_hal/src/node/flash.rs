//! Hellos and flashes: a flash judged (signed for this process, of this
//! robot's table, a resume point that fits), answered, handed to a board
//! ([`Answer::ToBoard`]), and the plan held until it runs or is forgotten.

use super::*;

/// What a car answers a query on its table key ([`CarNode::answer`]).
#[derive(Debug)]
pub enum Answer {
    /// These bytes.
    Reply(Vec<u8>),
    /// Nothing yet: the car accepted a table its board must take first.
    /// The driver flashes it ([`BoardFlash::table`]) and hands what the
    /// board said to [`CarNode::board_took`], which gives the reply.
    ToBoard(Box<BoardFlash>),
}

/// A table the car accepted, for its board to take ([`Answer::ToBoard`]).
#[derive(Debug)]
pub struct BoardFlash {
    reply: FlashReply,
    plan: Plan,
    /// The station's signature of the flash (the reply names it).
    sig: [u8; auth::SIG_LEN],
    robot: u8,
    mission: u64,
}

impl BoardFlash {
    /// The table to flash.
    pub fn table(&self) -> &[u8] {
        &self.plan.table
    }

    /// The robot the board is to take it for.
    pub fn robot(&self) -> u8 {
        self.robot
    }

    /// The mission file it was compiled from.
    pub fn mission(&self) -> u64 {
        self.mission
    }
}

impl<'c> CarNode<'c> {
    /// Answers one query on the car's table key (a hello or a flash) with
    /// the bytes of its reply, for a car whose brain is this process (see
    /// [`CarNode::answer`]).
    pub fn on_query(
        &mut self,
        now_us: u64,
        bytes: &[u8],
        twin: bool,
        running: Option<(u64, u16)>,
    ) -> Vec<u8> {
        match self.answer(now_us, bytes, twin, running, false) {
            Answer::Reply(bytes) => bytes,
            Answer::ToBoard(f) => {
                let none = QemuError::Link("this car has no board".into());
                self.board_took(now_us, *f, Err(none))
            }
        }
    }

    /// What the car answers one query on its table key (a hello or a
    /// flash). `twin`: another car process of this name has a table
    /// queryable on the network (a flash is then refused). `running`: the
    /// plan and step the car runs (a flash is then refused as busy).
    /// `board`: the car's brain is a board: a table the car accepts is
    /// [`Answer::ToBoard`], to flash over the board's link before the car
    /// says anything ([`CarNode::board_took`]). An accepted flash is held:
    /// armed, or, with a resume point, to run at once
    /// ([`CarNode::poll_idle`]).
    pub fn answer(
        &mut self,
        now_us: u64,
        bytes: &[u8],
        twin: bool,
        running: Option<(u64, u16)>,
        board: bool,
    ) -> Answer {
        // One verification of the signature. Whatever does not decode as
        // this mission's is dropped and counted; a signed flash of another
        // mission file is refused by name.
        let env = auth::open_signed(bytes, &self.cfg.station)
            .map(|m| Envelope::decode(m, self.cfg.mission));
        // What the car's answer is about: the hello, or this flash (its
        // station signature, which names the run, the process and the table).
        let sig = auth::split(bytes).map_or([0; auth::SIG_LEN], |(_, s)| *s);
        if !matches!(env, Ok(Ok(_))) {
            self.drop_frame(now_us, "on the table key");
        }
        let env = match env {
            Ok(Ok(env)) => Ok(env),
            Ok(Err(DecodeError::ForeignMission { found, .. })) => {
                Err(Refusal::ForeignMissionFile { found })
            }
            Ok(Err(_)) | Err(_) => Err(Refusal::Unauthenticated),
        };
        let (reply, plan) = match env {
            Err(r) => (FlashReply::Refused(r), None),
            Ok(Envelope { body: Body::Hello, .. }) => {
                // Signed: the robot's identity names this process's boot key.
                let hello = HelloReply { robot: self.cfg.robot, boot: self.boot };
                let plain = self.envelope(Body::HelloReply(hello)).to_vec();
                return Answer::Reply(auth::car_signed(&plain, &self.cfg.identity, Context::Hello));
            }
            Ok(env) => self.judge_flash(env, twin, running),
        };
        match (reply, plan) {
            (FlashReply::Accepted { .. }, Some(plan)) if board => {
                let (robot, mission) = (self.cfg.robot, self.cfg.mission);
                Answer::ToBoard(Box::new(BoardFlash { reply, plan, sig, robot, mission }))
            }
            (reply, plan) => Answer::Reply(self.reply_to_flash(now_us, reply, plan, &sig)),
        }
    }

    /// The car's reply to flash `f` its board was asked to take, from
    /// what the board's link said (`QemuCar::flash`): the board's refusal,
    /// or its silence, is the car's.
    pub fn board_took(
        &mut self,
        now_us: u64,
        f: BoardFlash,
        board: Result<crate::qemu::FlashStats, QemuError>,
    ) -> Vec<u8> {
        let BoardFlash { reply, plan, sig, .. } = f;
        let (reply, plan) = match board {
            Ok(stats) => {
                self.log(
                    Level::Info,
                    format!(
                        "the board took the table over its link: {} frames, {} bytes, {:.1} ms",
                        stats.frames,
                        stats.bytes,
                        stats.wall_us as f64 / 1000.0
                    ),
                );
                (reply, Some(plan))
            }
            Err(QemuError::Flash(e)) => (FlashReply::Refused(Refusal::Board(e)), None),
            Err(e) => {
                self.log(Level::Warn, format!("the board does not answer: {e}"));
                (FlashReply::Refused(Refusal::Board(FlashError::Storage)), None)
            }
        };
        self.reply_to_flash(now_us, reply, plan, &sig)
    }

    /// The signed reply to the flash of station signature `sig`, holding
    /// the plan it accepts.
    pub(super) fn reply_to_flash(
        &mut self,
        now_us: u64,
        reply: FlashReply,
        plan: Option<Plan>,
        sig: &[u8; auth::SIG_LEN],
    ) -> Vec<u8> {
        let plain = self.envelope(Body::FlashReply(reply)).to_vec();
        // Signed for this very flash: an acceptance names what it accepts.
        let out = auth::car_signed(&plain, &self.cfg.identity, Context::Flash(sig));
        match (reply, plan) {
            (FlashReply::Accepted { plan: hash, steps }, Some(p)) => {
                self.log(Level::Info, format!("flashed: plan {hash:016x}, {steps} steps"));
                self.hold(now_us, p);
            }
            (FlashReply::Refused(r), _) => self.log(Level::Warn, format!("refused a flash: {r}")),
            _ => {}
        }
        out
    }

    /// Takes an accepted plan: its keys, fresh stamps, the status.
    pub(super) fn hold(&mut self, now_us: u64, p: Plan) {
        if p.keys.run != self.seq_run {
            // A new run numbers its events from 0; a re-flash in the same
            // run goes on (the station has seen the numbers before).
            (self.seq, self.seq_run, self.sent_from) = (0, p.keys.run, 0);
            self.sent.clear();
        }
        self.keys = Some(p.keys.clone());
        self.last_control = 0;
        self.last_light.clear();
        self.asked = None;
        self.status.run = p.keys.run;
        self.status.plan = p.plan;
        self.status.steps = p.steps;
        self.status.step = p.resume.map_or(0, |r| r.step);
        if let Some(r) = p.resume {
            self.status.vertex = r.vertex;
            self.light_rule = Some((
                u64::from(r.light_cycle_ms),
                r.lights_since_us,
                u64::from(r.time_scale_milli),
            ));
            self.holding = Holding::Resumed(p);
        } else {
            self.status.phase = Phase::Armed;
            self.holding = Holding::Armed(p);
            self.publish_status(now_us, true);
        }
    }

    pub(super) fn judge_flash(
        &self,
        env: Envelope<'_>,
        twin: bool,
        running: Option<(u64, u16)>,
    ) -> (FlashReply, Option<Plan>) {
        let refuse = |r| (FlashReply::Refused(r), None);
        let Body::Flash { robot, run, boot, resume, table, identities } = env.body else {
            return refuse(Refusal::Malformed);
        };
        if let Some((plan, step)) = running {
            return refuse(Refusal::Busy { plan, step });
        }
        if robot != self.cfg.robot {
            return refuse(Refusal::WrongRobot { mine: self.cfg.robot, sent: robot });
        }
        if boot != self.boot {
            // A flash recorded for another process (or replayed).
            return refuse(Refusal::NotThisProcess);
        }
        if twin {
            return refuse(Refusal::DuplicateName);
        }
        let Some(identities) = self.identities(identities) else {
            return refuse(Refusal::Identities);
        };
        let t = match StrategyTable::from_bytes(table) {
            Ok(t) => t,
            Err(e) => return refuse(Refusal::Table(e)),
        };
        let header = *t.header();
        if header.robot != self.cfg.robot {
            return refuse(Refusal::Table(TableError::ForeignRobot {
                expected: self.cfg.robot,
                found: header.robot,
            }));
        }
        if usize::from(header.team) != self.cfg.world.cars.len()
            || usize::from(header.vertices) != self.cfg.world.vertices.len()
            || usize::from(header.requests) != self.cfg.world.requests.len()
        {
            return refuse(Refusal::Table(TableError::BadHeader));
        }
        if let Some(r) = resume {
            if !self.resume_fits(&t, r) {
                return refuse(Refusal::BadResume);
            }
        }
        let keys = PlanKeys { run, identities };
        let plan = Plan {
            table: table.to_vec(),
            plan: header.plan_hash,
            steps: header.steps,
            resume,
            scale: resume.map_or(1000, |r| r.time_scale_milli),
            keys,
        };
        (FlashReply::Accepted { plan: header.plan_hash, steps: header.steps }, Some(plan))
    }

    /// The team's identity keys of a flash: one key per robot of the
    /// team, this car's own at its index; else `None`.
    pub(super) fn identities(&self, bytes: &[u8]) -> Option<Vec<CarPublic>> {
        let chunks = bytes.chunks_exact(auth::KEY_LEN);
        if !chunks.remainder().is_empty() || chunks.len() != self.cfg.world.cars.len() {
            return None;
        }
        let keys: Option<Vec<CarPublic>> =
            chunks.map(|c| CarPublic::from_bytes(c.try_into().ok()?)).collect();
        let keys = keys?;
        (keys.get(usize::from(self.cfg.robot)) == Some(&self.cfg.identity.public())).then_some(keys)
    }

    /// A resume point is one the plan can reach: a step of the table, the
    /// car at that step's vertex when it has arrived, else at the previous
    /// step's (or at its start, for step 0), and a time scale and light
    /// cycle cars accept.
    pub(super) fn resume_fits(&self, t: &StrategyTable<'_>, r: Resume) -> bool {
        if r.step > t.header().steps
            || !TIME_SCALE_MILLI.contains(&r.time_scale_milli)
            || !LIGHT_CYCLE_MS.contains(&r.light_cycle_ms)
        {
            return false;
        }
        if usize::from(r.vertex) >= self.cfg.world.vertices.len() {
            return false;
        }
        let vertex_of = |k: u16| t.steps().nth(usize::from(k)).map(|s| s.vertex);
        let start = self.cfg.world.cars.get(usize::from(self.cfg.robot)).map(|c| c.start);
        match (r.arrived, r.step) {
            (true, k) => vertex_of(k) == Some(r.vertex),
            (false, 0) => start == Some(r.vertex) || vertex_of(0) == Some(r.vertex),
            (false, k) => vertex_of(k - 1) == Some(r.vertex),
        }
    }

    /// After its fence stopped the plan ([`CarExit::Fenced`]), or the
    /// station halted it for a replan ([`CarExit::Halted`]): back to
    /// waiting for a flash, keeping the run's keys so that its status (and
    /// its `Fenced` or `Halted` phase) stays tagged, which the station
    /// believes.
    pub fn stand_by(&mut self, now_us: u64) {
        self.holding = Holding::Nothing;
        self.asked = None;
        self.idle_since_us = now_us;
        self.publish_status(now_us, true);
    }

    /// Whether the node holds a plan that was flashed and has not run yet
    /// (armed, or to resume).
    pub fn holds_plan(&self) -> bool {
        !matches!(self.holding, Holding::Nothing)
    }

    /// After the linger of a plan that ended: back to waiting for a flash,
    /// unless a flash came during the linger (a station that replans
    /// flashes the team as soon as it stopped): that plan is kept.
    pub fn end_linger(&mut self, now_us: u64) {
        if !self.holds_plan() {
            self.forget_plan(now_us);
        }
    }

    /// Drops the plan and its keys: back to waiting for a flash.
    pub fn forget_plan(&mut self, now_us: u64) {
        self.keys = None;
        self.light_rule = None;
        self.last_control = 0;
        self.last_light.clear();
        self.holding = Holding::Nothing;
        self.asked = None;
        self.status.phase = Phase::Unflashed;
        self.status.plan = 0;
        self.status.run = 0;
        self.idle_since_us = now_us;
        self.publish_status(now_us, true);
    }
}
