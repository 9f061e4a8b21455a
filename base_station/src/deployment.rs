//! A deployment, without the network: the compiled mission and tables,
//! the station's keys and the messages it signs and checks (hellos,
//! flashes and their answers, the cars' signed frames), and the station's
//! judge of a run (`judge`, sans-IO). `crate::deploy` (feature `zenoh`)
//! carries all of it over zenoh; tests and model checks drive it directly.

use std::path::Path;
use std::time::Duration;

use shared_proto::auth::{self, CarPublic, Context, StationKey};
use shared_proto::deploy::{Body, Envelope, FlashReply, Refusal, Resume};
use shared_proto::table::{Step, StrategyTable};
use sim_hal::node::Keys;

use crate::automata::regex::Ast;
use crate::diagnostic::{InputError, read_text};
use crate::keys::{Credentials, Enrolled};
use crate::mission::Mission;
use crate::synthesis::strategy::{mission_file_hash, plan_hash};
use crate::task::Task;

mod judge;
pub mod verdict;
pub mod view;
pub use judge::{Input, Judge, MonitorReport, Output, Replanning, Seen};
pub use verdict::Verdict;

/// A compiled mission, ready to be flashed: the tables and what the
/// station needs to watch them run.
#[derive(Debug)]
pub struct Deployment {
    /// The mission.
    pub mission: Mission,
    /// The task's expression, to judge the team's word as it grows, by
    /// derivatives: a task synthesized on demand may have no DFA small
    /// enough to build.
    pub task: Ast,
    /// The task's text (with the mission's, what the plan hash is of).
    pub task_source: String,
    /// Each robot's table, in robot order.
    pub tables: Vec<Vec<u8>>,
    /// Each robot's steps, decoded.
    pub steps: Vec<Vec<Step>>,
    /// The plan's identity (the tables' plan hash: mission and task).
    pub plan: u64,
    /// The hash of the mission file.
    pub mission_file: u64,
    /// The mission's keys.
    pub keys: Keys,
    /// The station's signing key.
    pub station: StationKey,
    /// The robots enrolled with the station (kept for the deployments of
    /// replans).
    pub enrolled: Enrolled,
    /// Each robot's public identity key, in robot order: a car's frames
    /// are believed under its own key only.
    pub identities: Vec<CarPublic>,
    /// The run: fresh for each flash of the team (`flash_team` draws it),
    /// 0 until then; the judge of a separate `monitor` learns it from the
    /// cars' authenticated status ([`Judge::run`](judge::Judge::run)).
    pub run: u64,
}

impl Deployment {
    /// Loads the tables `compile` wrote into `outdir` for the mission and
    /// task, and checks each as its car will.
    ///
    /// # Errors
    /// Unreadable or refused tables, a bad mission or task, a mission name
    /// that cannot be a key expression.
    pub fn load(
        outdir: &Path,
        mission_path: &Path,
        task_path: &Path,
        logic: crate::task::Logic,
        creds: Credentials,
    ) -> Result<Self, InputError> {
        let mission = Mission::load(mission_path)?;
        let task_src = read_text(task_path)?;
        let task = Task::for_mission_as(task_path, task_src, &mission, logic)?;
        let mut tables = Vec::new();
        for r in &mission.robots {
            let path = outdir.join(format!("{}.strat", r.name));
            let bytes = crate::diagnostic::read_capped(&path)?;
            tables.push(bytes);
        }
        Self::new(mission, &task, tables, outdir, creds)
    }

    /// A deployment of tables already in memory (`deploy` after `compile`).
    ///
    /// # Errors
    /// As for [`Deployment::load`]; `origin` names where the tables are.
    pub fn new(
        mission: Mission,
        task: &Task,
        tables: Vec<Vec<u8>>,
        origin: &Path,
        creds: Credentials,
    ) -> Result<Self, InputError> {
        let identities = creds.enrolled.of(&mission)?;
        let plan = plan_hash(&mission.source, &task.source);
        let mut steps = Vec::new();
        for (i, (r, bytes)) in mission.robots.iter().zip(&tables).enumerate() {
            let path = origin.join(format!("{}.strat", r.name));
            let t = StrategyTable::from_bytes(bytes)
                .and_then(|t| t.check_owner(plan, i as u8).map(|()| t))
                .map_err(|e| {
                    InputError::file(&path, format!("refused for robot {}: {e}", r.name))
                })?;
            steps.push(t.steps().collect());
        }
        let keys =
            Keys::new(&mission.name).map_err(|e| InputError::file(&mission.path, e.to_string()))?;
        for r in &mission.robots {
            sim_hal::node::check_chunk("robot name", &r.name)
                .map_err(|e| InputError::file(&mission.path, e.to_string()))?;
        }
        Ok(Deployment {
            mission_file: mission_file_hash(&mission.source),
            mission,
            task: task.ast.clone(),
            task_source: task.source.clone(),
            tables,
            steps,
            plan,
            keys,
            station: creds.station,
            enrolled: creds.enrolled,
            identities,
            run: 0,
        })
    }

    pub(crate) fn envelope<'a>(&self, body: Body<'a>) -> Vec<u8> {
        Envelope { mission: self.mission_file, body }.to_vec()
    }

    /// A message signed by the station.
    pub(crate) fn signed(&self, body: Body<'_>) -> Vec<u8> {
        auth::signed(&self.envelope(body), &self.station)
    }

    /// The credentials the deployment was made with (for the deployment
    /// of a replan).
    fn credentials(&self) -> Credentials {
        Credentials { station: self.station.clone(), enrolled: self.enrolled.clone() }
    }

    /// What a car's signed frame (status, event) says, before its
    /// signature is checked: the message, and the robot, run and boot id
    /// it claims.
    pub(crate) fn claimed<'b>(&self, bytes: &'b [u8]) -> Option<(Envelope<'b>, u8, u64, u64)> {
        let (inner, _) = auth::split(bytes).ok()?;
        let env = Envelope::decode(inner, self.mission_file).ok()?;
        let (who, run, boot) = match env.body {
            Body::Status(st) => (st.robot, st.run, st.boot),
            Body::Event(ev) => (ev.robot, ev.run, ev.boot),
            _ => return None,
        };
        Some((env, who, run, boot))
    }

    /// Whether robot `robot` signed the car frame (status, event) `bytes`:
    /// the check after [`Deployment::claimed`], whose robot it is given.
    pub(crate) fn signed_by(&self, robot: usize, bytes: &[u8]) -> bool {
        self.identities
            .get(robot)
            .is_some_and(|key| auth::open_car_signed(bytes, key, Context::Report).is_ok())
    }

    /// The sender a signed wait-and-leave frame of this plan names, before
    /// its signature is checked.
    pub fn sync_sender(&self, bytes: &[u8]) -> Option<usize> {
        sim_hal::node::sync_sender(bytes, self.plan)
    }

    /// A wait-and-leave frame of this run, if the owner it names as its
    /// sender signed it (the station passes on such frames only).
    pub fn sync_is_signed(&self, bytes: &[u8], run: u64) -> bool {
        let Some(sender) = self.sync_sender(bytes) else {
            return false;
        };
        self.identities
            .get(sender)
            .is_some_and(|key| auth::open_car_signed(bytes, key, Context::Sync { run }).is_ok())
    }

    /// What a run of this deployment is judged by: its mission, its task
    /// and its tables' steps.
    pub fn rules(&self) -> verdict::Rules<'_> {
        verdict::Rules { mission: &self.mission, task: &self.task, steps: &self.steps }
    }

    pub(crate) fn name(&self, robot: usize) -> &str {
        self.rules().name(robot)
    }

    pub(crate) fn vertex_name(&self, v: u16) -> &str {
        self.mission.city.vertices().nth(usize::from(v)).map_or("?", |v| self.mission.city.name(v))
    }

    pub(crate) fn request_name(&self, r: u16) -> &str {
        self.rules().request_name(r)
    }
}

/// A signed answer of a car that is not one to what it was asked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Misanswer {
    /// It says it is robot `said` of the mission, not robot `asked`.
    OtherRobot {
        /// The robot it says it is.
        said: u8,
        /// The robot asked.
        asked: usize,
    },
    /// It says it loaded another plan.
    OtherPlan(u64),
    /// It answered with another kind of message.
    OtherMessage,
    /// Its answer does not decode.
    Unreadable(shared_proto::deploy::DecodeError),
}

impl std::fmt::Display for Misanswer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Misanswer::OtherRobot { said, asked } => {
                write!(f, "it says it is robot {said} of the mission, not robot {asked}")
            }
            Misanswer::OtherPlan(plan) => write!(f, "it loaded another plan ({plan:016x})"),
            Misanswer::OtherMessage => f.write_str("it answered with something else than asked"),
            Misanswer::Unreadable(e) => write!(f, "its answer is unreadable: {e}"),
        }
    }
}

impl std::fmt::Display for FlashOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FlashOutcome::Accepted { steps, .. } => write!(f, "it took its table ({steps} steps)"),
            FlashOutcome::Refused(r) => write!(f, "it refused its table: {r}"),
            FlashOutcome::Misanswered(m) => m.fmt(f),
            FlashOutcome::Missing => f.write_str("it is not on the network"),
            FlashOutcome::Timeout => f.write_str("it did not answer in time"),
            FlashOutcome::Unproven(n) => {
                write!(f, "{n} answer(s), none signed by its robot's identity key")
            }
            FlashOutcome::Duplicate(n) => write!(f, "{n} car processes run as this robot"),
        }
    }
}

/// What one car said to its flash.
#[derive(Clone, Debug, PartialEq)]
pub enum FlashOutcome {
    /// It took the table.
    Accepted {
        /// Steps in the table.
        steps: u16,
        /// From the query to the answer.
        elapsed: Duration,
        /// The boot key id of the car process that took it.
        boot: u64,
    },
    /// It refused it, saying why.
    Refused(Refusal),
    /// Its answer, signed by the robot, is not an answer to this hello or
    /// flash of this plan.
    Misanswered(Misanswer),
    /// No car process of that name is on the network.
    Missing,
    /// It did not answer in time.
    Timeout,
    /// This many answers came, none signed by the robot's identity key
    /// (an impostor, or a car started with another robot's key).
    Unproven(usize),
    /// At least this many car processes run as this robot: they answered,
    /// or the car refused because it sees another of its name. The team is
    /// not started.
    Duplicate(usize),
}

impl Deployment {
    /// An operator's signed request to the station running `plan` in run
    /// `run` to give the robots `drop` up and replan (`rule-station
    /// replan`); `seq` orders requests (later ones only are taken).
    pub fn replan_request(
        &self,
        run: u64,
        seq: u64,
        plan: u64,
        drop: shared_proto::table::PeerSet,
    ) -> Vec<u8> {
        let stamp = shared_proto::deploy::Stamp { run, seq };
        self.signed(Body::Replan(stamp, shared_proto::deploy::ReplanRequest { plan, drop }))
    }

    /// A car process's setup for robot `robot` of this deployment, signing
    /// with `identity` (the robot's enrolled key), with
    /// `rule-car`'s timings (a service of 2 s, broadcasts every 200 ms, an
    /// 8 s linger, a 5 s fence), a 2 ms loop, one plan and no limits: the
    /// car that the sans-IO tests run.
    pub fn car_config(&self, robot: usize, identity: auth::CarKey) -> sim_hal::node::CarConfig {
        use std::time::Duration as Wall;
        sim_hal::node::CarConfig {
            name: self.mission.robots[robot].name.clone(),
            robot: robot as u8,
            mission: self.mission_file,
            station: self.station.public(),
            identity,
            keys: self.keys.clone(),
            world: crate::simulation::city_spec(&self.mission),
            speed: 0.25,
            park: robot_fw::time::Duration::from_millis(800),
            executor: robot_fw::Config::new(
                robot_fw::time::Duration::from_millis(2000),
                robot_fw::time::Duration::from_millis(200),
                robot_fw::time::Duration::from_secs(8),
            ),
            tick: Wall::from_millis(2),
            status_every: Wall::from_millis(500),
            once: true,
            idle_limit: None,
            run_limit: None,
            linger: Wall::from_millis(500),
            lights_silence: Wall::from_secs(3),
            fence: Wall::from_secs(5),
        }
    }

    /// The signed hello that asks a car process for its boot key.
    pub fn hello_request(&self) -> Vec<u8> {
        self.signed(Body::Hello)
    }

    /// What the answers to a hello on robot `robot`'s table key say: the
    /// boot key of the one car process that answered with the robot's
    /// signature, or why there is none (no answer, several, a refusal,
    /// another robot). An answer the robot did not sign is no answer: an
    /// impostor on the network neither gets a flash nor hides the car.
    ///
    /// # Errors
    /// As said, as the flash's outcome.
    pub fn hello_answer(
        &self,
        robot: usize,
        answers: &[Vec<u8>],
    ) -> Result<[u8; 32], FlashOutcome> {
        let key = self.identities.get(robot);
        let signed: Vec<&[u8]> = answers
            .iter()
            .filter_map(|a| key.and_then(|k| auth::open_car_signed(a, k, Context::Hello).ok()))
            .collect();
        if signed.len() > 1 {
            return Err(FlashOutcome::Duplicate(signed.len()));
        }
        let Some(answer) = signed.first() else {
            return Err(if answers.is_empty() {
                FlashOutcome::Timeout
            } else {
                FlashOutcome::Unproven(answers.len())
            });
        };
        match Envelope::decode(answer, self.mission_file) {
            Ok(Envelope { body: Body::HelloReply(h), .. }) if usize::from(h.robot) == robot => {
                Ok(h.boot)
            }
            Ok(Envelope { body: Body::HelloReply(h), .. }) => {
                Err(FlashOutcome::Misanswered(Misanswer::OtherRobot {
                    said: h.robot,
                    asked: robot,
                }))
            }
            Ok(Envelope { body: Body::FlashReply(FlashReply::Refused(r)), .. }) => {
                Err(FlashOutcome::Refused(r))
            }
            Ok(_) => Err(FlashOutcome::Misanswered(Misanswer::OtherMessage)),
            Err(e) => Err(FlashOutcome::Misanswered(Misanswer::Unreadable(e))),
        }
    }

    /// The signed flash of robot `robot`'s table in run `run` (with a
    /// resume point for a car that restarted mid-run) for the car process
    /// of boot key `boot`, with the team's identity keys.
    pub fn flash_request(
        &self,
        robot: usize,
        run: u64,
        boot: &[u8; 32],
        resume: Option<Resume>,
    ) -> Vec<u8> {
        let identities: Vec<u8> = self.identities.iter().flat_map(|k| k.to_bytes()).collect();
        self.signed(Body::Flash {
            robot: robot as u8,
            run,
            boot: *boot,
            resume,
            table: &self.tables[robot],
            identities: &identities,
        })
    }

    /// What the answers to the flash `request` of robot `robot`'s process
    /// of boot key `boot` say. Only an answer the robot signed for this
    /// very flash counts; several such answers are several processes of
    /// one name.
    pub fn flash_answer(
        &self,
        robot: usize,
        boot: &[u8; 32],
        request: &[u8],
        answers: &[Vec<u8>],
        elapsed: Duration,
    ) -> FlashOutcome {
        let Ok((_, flash_sig)) = auth::split(request) else {
            // Not a signed flash of the station's: no answer can be one
            // to it.
            return FlashOutcome::Unproven(answers.len());
        };
        let key = self.identities.get(robot);
        let signed: Vec<&[u8]> = answers
            .iter()
            .filter_map(|a| {
                key.and_then(|k| auth::open_car_signed(a, k, Context::Flash(flash_sig)).ok())
            })
            .collect();
        if signed.len() > 1 {
            return FlashOutcome::Duplicate(signed.len());
        }
        let Some(inner) = signed.first() else {
            return if answers.is_empty() {
                FlashOutcome::Timeout
            } else {
                FlashOutcome::Unproven(answers.len())
            };
        };
        match Envelope::decode(inner, self.mission_file) {
            Ok(Envelope {
                body: Body::FlashReply(FlashReply::Accepted { plan, steps }), ..
            }) if plan == self.plan => {
                FlashOutcome::Accepted { steps, elapsed, boot: auth::boot_id(boot) }
            }
            Ok(Envelope { body: Body::FlashReply(FlashReply::Accepted { plan, .. }), .. }) => {
                FlashOutcome::Misanswered(Misanswer::OtherPlan(plan))
            }
            Ok(Envelope {
                body: Body::FlashReply(FlashReply::Refused(Refusal::DuplicateName)),
                ..
            }) => FlashOutcome::Duplicate(2),
            Ok(Envelope { body: Body::FlashReply(FlashReply::Refused(r)), .. }) => {
                FlashOutcome::Refused(r)
            }
            Ok(_) => FlashOutcome::Misanswered(Misanswer::OtherMessage),
            Err(e) => FlashOutcome::Misanswered(Misanswer::Unreadable(e)),
        }
    }
}

/// What follows a run that stopped for a replan ([`Output::Replan`]).
#[derive(Debug)]
pub enum NextRun {
    /// The survivors' plans for what is left of the task: flash them to
    /// the robots not lost, and judge the run without the lost ones.
    Plans {
        /// The deployment of the new tables (its mission: the team where
        /// it stopped; its task: what is left).
        deployment: Deployment,
        /// The replan in words (its word and who serves what).
        line: String,
    },
    /// Nothing left can be done: these tables park the survivors.
    Park {
        /// The deployment of the parking tables (task `()`).
        deployment: Deployment,
        /// Why nothing left can be done (which requests only lost robots
        /// could serve, and by whom they could have been served).
        why: String,
    },
}

impl Deployment {
    /// The run after `stopped` (the progress of one run that stopped for a
    /// replan): folds it into `progress` (the services done, positions and
    /// losses since the first run of this deployment, whose mission and
    /// task `self` holds), then plans what is left of the task for the
    /// robots not lost, or, when nothing is left that they can do, parks
    /// them.
    ///
    /// # Errors
    /// What is left of the task cannot be written down, the synthesis of
    /// it or of the parking fails, or a table it makes is refused.
    pub fn next_run(
        &self,
        progress: &mut crate::synthesis::replan::Progress,
        stopped: &crate::synthesis::replan::Progress,
        config: &crate::synthesis::Config,
    ) -> Result<NextRun, NextRunError> {
        use crate::synthesis::replan::{park, replan};
        progress.served.extend_from_slice(&stopped.served);
        for i in 0..progress.at.len() {
            if let Some(v) = stopped.at.get(i).copied().flatten() {
                progress.at[i] = Some(v);
            }
            progress.lost[i] |= stopped.lost.get(i).copied().unwrap_or(false);
        }
        let task = Task { source: self.task_source.clone(), ast: self.task.clone() };
        let rp = replan(&self.mission, &task, progress, config)??;
        let origin = self.mission.path.clone();
        match (&rp.residual, rp.synthesis.status) {
            (Some(res), crate::synthesis::Status::Ok) => {
                let word = rp.synthesis.word.as_deref().unwrap_or(&[]);
                let alloc =
                    crate::synthesis::allocation::allocation(&self.mission, word, Some(progress));
                let who: Vec<String> = alloc
                    .iter()
                    .map(|a| format!("{} #{} by {}", a.request, a.occurrence, a.by.join("+")))
                    .collect();
                let line = format!(
                    "replanned what is left: {}{}",
                    self.mission.alphabet.format_word(word),
                    if who.is_empty() { String::new() } else { format!(" ({})", who.join(", ")) }
                );
                let tables = rp.synthesis.robots.iter().map(|p| p.table.clone()).collect();
                let deployment = Deployment::new(
                    res.mission.clone(),
                    &res.task,
                    tables,
                    &origin,
                    self.credentials(),
                )?;
                Ok(NextRun::Plans { deployment, line })
            }
            _ => {
                let why = rp.synthesis.reason.clone().unwrap_or_else(|| "no plan".into());
                let (m, t, tables) = park(&self.mission, progress)?;
                let deployment = Deployment::new(m, &t, tables, &origin, self.credentials())?;
                Ok(NextRun::Park { deployment, why })
            }
        }
    }
}

/// Why the run after a replan could not be made ([`Deployment::next_run`]).
#[derive(Debug, thiserror::Error)]
pub enum NextRunError {
    /// What is left of the task cannot be written down.
    #[error("{0}")]
    Residual(#[from] crate::synthesis::replan::ResidualError),
    /// The synthesis of what is left, or of the parking, failed.
    #[error("{0}")]
    Synthesis(#[from] crate::synthesis::SynthesisError),
    /// A table it made was refused (a bug: please report).
    #[error("{0}")]
    Table(#[from] InputError),
}

/// Knobs of the station's judge (and of `deploy::monitor`).
#[derive(Clone, Debug)]
pub struct MonitorOptions {
    /// Simulated time runs this many times as fast as the wall clock.
    pub time_scale: f64,
    /// Give the run up after this long (wall time).
    pub timeout: Duration,
    /// How long to wait for the team to be flashed and on the network.
    pub wait: Duration,
    /// The traffic-light cycle in simulated time (half east-west green).
    pub light_cycle: Duration,
    /// Services are put into the word in time order once they are this old
    /// (events of different cars travel separately).
    pub hold_back: Duration,
    /// Re-flash a car that restarted mid-run (else abort the run).
    pub reflash: bool,
    /// How long a flash may take.
    pub flash_timeout: Duration,
    /// A car down longer than this is lost for good: the others stop and
    /// the rest of the task is replanned for them (`None`: wait for it to
    /// come back, however long).
    pub grace: Option<Duration>,
}

impl Default for MonitorOptions {
    fn default() -> Self {
        MonitorOptions {
            time_scale: 1.0,
            timeout: Duration::from_secs(3600),
            wait: Duration::from_secs(10),
            light_cycle: Duration::from_secs(8),
            hold_back: Duration::from_millis(200),
            reflash: true,
            flash_timeout: Duration::from_secs(5),
            grace: None,
        }
    }
}
