//! What `flash` (over the network), `monitor` and `deploy` share: the
//! station's session, flashing the team with a report per car, and a
//! monitored run with its verdict.

/// The message for a build without the `zenoh` feature.
pub const NO_ZENOH: &str = "this rule-station was built without network deployment; rebuild it with `cargo build --release -p rule-station --features zenoh`";

/// The mission and task paths for a compile output directory: the given
/// ones, else `mission.toml` and the task file in its parent that the
/// tables were compiled from: `task.re`, `task.ltl` or `task.ltlf`, the
/// one there is, or, of several, the one whose plan hash the tables
/// carry.
pub fn beside(
    outdir: &std::path::Path,
    mission: Option<&std::path::Path>,
    task: Option<&std::path::Path>,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let parent = outdir.parent().unwrap_or(std::path::Path::new(".")).to_owned();
    let mission = mission.map_or_else(|| parent.join("mission.toml"), std::path::Path::to_owned);
    let task =
        task.map_or_else(|| compiled_from(outdir, &parent, &mission), std::path::Path::to_owned);
    (mission, task)
}

/// The task file beside `outdir` its tables were compiled from (see
/// [`beside`]); `task.re` when none can be told.
fn compiled_from(
    outdir: &std::path::Path,
    parent: &std::path::Path,
    mission: &std::path::Path,
) -> std::path::PathBuf {
    let candidates: Vec<std::path::PathBuf> = ["task.re", "task.ltl", "task.ltlf"]
        .iter()
        .map(|f| parent.join(f))
        .filter(|p| p.is_file())
        .collect();
    let hash = || -> Option<u64> {
        let table = std::fs::read_dir(outdir)
            .ok()?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .find(|p| p.extension().is_some_and(|x| x == "strat"))?;
        let bytes = crate::diagnostic::read_capped(&table).ok()?;
        let t = shared_proto::table::StrategyTable::from_bytes(&bytes).ok()?;
        Some(t.header().plan_hash)
    };
    let matching = || -> Option<std::path::PathBuf> {
        let want = hash()?;
        let read = |p: &std::path::Path| crate::diagnostic::read_text(p).ok();
        let m = read(mission)?;
        candidates
            .iter()
            .find(|c| {
                read(c).is_some_and(|t| crate::synthesis::strategy::plan_hash(&m, &t) == want)
            })
            .cloned()
    };
    match candidates.len() {
        0 => parent.join("task.re"),
        1 => candidates[0].clone(),
        _ => matching().unwrap_or_else(|| candidates[0].clone()),
    }
}

#[cfg(feature = "zenoh")]
pub use imp::*;

#[cfg(feature = "zenoh")]
mod imp {
    use std::path::Path;
    use std::process::ExitCode;
    use std::time::Duration;

    use crate::cli::CliError;
    use crate::diagnostic::InputError;
    use crate::mission::Mission;
    use sim_hal::net::{AccessRules, Endpoints, Keys, Security, Tls, open_with};

    use crate::cli::args::{NetArgs, RunArgs, TlsArgs};
    use crate::deploy::{
        Deployment, Ended, FlashOutcome, MonitorOptions, MonitorReport, Verdict, monitor,
    };
    use crate::deployment::NextRun;
    use crate::synthesis::replan::Progress;

    use super::beside;

    /// The deployment of the tables in `outdir` (see [`beside`] for the
    /// mission and task), with the station's secret key and the enrolled
    /// robots the network flags name.
    ///
    /// # Errors
    /// An unreadable key, bad input or refused tables.
    pub fn deployment(
        outdir: &Path,
        mission: Option<&Path>,
        task: Option<&Path>,
        net: &crate::cli::args::NetArgs,
    ) -> Result<Deployment, CliError> {
        let (mission, task) = beside(outdir, mission, task);
        let creds = crate::keys::Credentials::load(&net.key, &net.robots)?;
        Ok(Deployment::load(outdir, &mission, &task, crate::cli::logic(&task), creds)?)
    }

    /// `s` seconds of flag `--what`, as a duration.
    ///
    /// # Errors
    /// Not a number of seconds (the flags' parsers bound them first).
    pub fn seconds(what: &str, s: f64) -> Result<Duration, CliError> {
        Duration::try_from_secs_f64(s)
            .map_err(|_| CliError::Failed(format!("--{what} {s} is not a number of seconds")))
    }

    /// The transport security the `--tls-*` flags ask for, with the
    /// mission's access rules unless `--no-access-rules`.
    pub fn security(tls: &TlsArgs, keys: &Keys, mission: &Mission) -> Option<Security> {
        let ca = tls.tls_ca.clone()?;
        let tls_files = Tls {
            ca,
            cert: tls.tls_cert.clone().unwrap_or_default(),
            key: tls.tls_key.clone().unwrap_or_default(),
        };
        let rules = (!tls.no_access_rules)
            .then(|| AccessRules::new(keys, mission.robots.iter().map(|r| r.name.clone())));
        Some(Security { tls: tls_files, rules })
    }

    /// Opens a session on `endpoints`: endpoints that do not fit the
    /// security asked for, or missing certificates, are bad input (exit 2);
    /// a port in use or a network failure exit 1.
    ///
    /// # Errors
    /// As said.
    pub fn open_checked(endpoints: &Endpoints) -> Result<zenoh::Session, CliError> {
        if let Some(sec) = &endpoints.security {
            check_tls_files(&sec.tls)?;
        }
        let c = sim_hal::net::config(endpoints).map_err(|e| {
            let flag = if endpoints.security.is_some() { "--tls-ca" } else { "--connect/--listen" };
            CliError::Input(InputError::flag(flag, e.0))
        })?;
        open_with(c, endpoints).map_err(|e| CliError::Failed(e.to_string()))
    }

    /// The TLS files, checked before zenoh reads them: each a PEM file of
    /// its kind, whole (a `BEGIN` line with its `END`), the key one that
    /// parses and that only its owner may read. Exit 2 naming the flag
    /// and the file.
    ///
    /// # Errors
    /// As said.
    pub fn check_tls_files(tls: &Tls) -> Result<(), CliError> {
        let pem = |path: &Path, flag: &str, label: &str| -> Result<String, InputError> {
            if !path.exists() {
                return Err(InputError::file(path, format!("no such file ({flag})")));
            }
            let text = crate::diagnostic::read_text(path)
                .map_err(|e| InputError::file(path, format!("{flag}: {}", e.message())))?;
            let begin = text.find("-----BEGIN ").and_then(|at| {
                let rest = &text[at + 11..];
                let end = rest.find("-----")?;
                Some(rest[..end].to_owned())
            });
            match begin {
                Some(kind) if kind.ends_with(label) => {
                    if text.contains(&format!("-----END {kind}-----")) {
                        Ok(text)
                    } else {
                        Err(InputError::file(
                            path,
                            format!(
                                "{flag}: the {kind} has no `-----END {kind}-----` line (cut short?)"
                            ),
                        ))
                    }
                }
                Some(kind) => Err(InputError::file(
                    path,
                    format!("{flag}: expects a PEM {label}, this file holds a {kind}"),
                )),
                None => Err(InputError::file(
                    path,
                    format!("{flag}: not a PEM file (no `-----BEGIN` line)"),
                )),
            }
            .map_err(|e| {
                e.with_help("make the team's files with `rule-station certs mission.toml`")
            })
        };
        pem(&tls.ca, "--tls-ca", "CERTIFICATE")?;
        pem(&tls.cert, "--tls-cert", "CERTIFICATE")?;
        let key = pem(&tls.key, "--tls-key", "PRIVATE KEY")?;
        rcgen::KeyPair::from_pem(&key).map_err(|e| {
            InputError::file(&tls.key, format!("--tls-key: the private key does not parse: {e}"))
        })?;
        crate::keys::check_private(&tls.key, "--tls-key")?;
        Ok(())
    }

    fn endpoints(d: &Deployment, net: &NetArgs) -> Endpoints {
        let security = security(&net.tls, &d.keys, &d.mission);
        Endpoints::station(net.connect.clone(), net.listen.clone(), security)
    }

    /// Opens the station's session.
    ///
    /// # Errors
    /// A bad endpoint or a port in use.
    pub fn session(d: &Deployment, net: &NetArgs) -> Result<zenoh::Session, CliError> {
        open_checked(&endpoints(d, net))
    }

    /// Flashes every car and prints a line per car.
    ///
    /// # Errors
    /// A car missing, refusing or not answering (named).
    pub fn flash(d: &mut Deployment, s: &zenoh::Session, net: &NetArgs) -> Result<(), CliError> {
        flash_without(d, s, net, &[])
    }

    /// [`flash`] for every car but those `gone` marks (lost for good, in a
    /// replan): they are neither waited for nor flashed.
    ///
    /// # Errors
    /// As for [`flash`].
    fn flash_without(
        d: &mut Deployment,
        s: &zenoh::Session,
        net: &NetArgs,
        gone: &[bool],
    ) -> Result<(), CliError> {
        let gone_at = |i: usize| gone.get(i).copied().unwrap_or(false);
        let wait = seconds("wait", net.wait)?;
        let timeout = seconds("flash-timeout", net.flash_timeout)?;
        // Say what the station waits for, where, and for how long, before
        // a silence of up to `--wait` seconds.
        let names: Vec<&str> = (0..d.mission.robots.len())
            .filter(|&i| !gone_at(i))
            .map(|i| d.mission.robots[i].name.as_str())
            .collect();
        let e = endpoints(d, net);
        let place = if e.connect.is_empty() {
            format!("listening on {}", e.listen.join(", "))
        } else {
            format!("connected to {}", e.connect.join(", "))
        };
        crate::cli::note(format!(
            "waiting up to {:.0} s for cars {} ({place}, mission {})",
            wait.as_secs_f64(),
            names.join(", "),
            d.mission.name
        ));
        let outcomes = crate::deploy::flash_team(d, s, wait, timeout, gone)
            .map_err(|e| CliError::Failed(e.to_string()))?;
        let d = &*d;
        let mut failures = Vec::new();
        let mut refused = false;
        for (i, o) in outcomes.iter().enumerate().filter(|(i, _)| !gone_at(*i)) {
            let name = &d.mission.robots[i].name;
            match o {
                FlashOutcome::Accepted { steps, elapsed, .. } => println!(
                    "{name}: took its table ({steps} steps, {} bytes) in {:.1} ms",
                    d.tables[i].len(),
                    elapsed.as_secs_f64() * 1000.0
                ),
                FlashOutcome::Refused(why) => {
                    refused = true;
                    failures.push(format!("car {name} refused its table: {why}"));
                }
                FlashOutcome::Misanswered(why) => {
                    refused = true;
                    failures.push(format!("car {name} refused its table: {why}"));
                }
                FlashOutcome::Missing => failures.push(format!(
                    "car {name} is not on the network (no liveliness token at {} within {:.1} s): is `rule-car --name {name}` running and connected to this station?",
                    d.keys.alive(name),
                    wait.as_secs_f64()
                )),
                FlashOutcome::Timeout => failures.push(format!(
                    "car {name} did not answer its flash within {:.1} s",
                    timeout.as_secs_f64()
                )),
                FlashOutcome::Unproven(n) => failures.push(format!(
                    "car {name} did not prove who it is: {n} answer(s), none signed by its enrolled identity key ({}); start it with its own key (rule-car --identity robots/{name}.key), or enroll it again (rule-station enroll --robot {name})",
                    d.enrolled.path().display()
                )),
                FlashOutcome::Duplicate(n) => failures.push(format!(
                    "{n} car processes run as {name} on this network: give every car its own name (`rule-car --name`); the team is not started"
                )),
            }
        }
        if failures.is_empty() {
            return Ok(());
        }
        let msg = failures.join("\n");
        Err(if refused {
            CliError::Input(crate::diagnostic::InputError::file(&d.mission.path, msg))
        } else {
            CliError::Failed(msg)
        })
    }

    /// Starts and watches the run; exit 0 when satisfied. With `--grace`,
    /// or when an operator asks (`rule-station replan`), robots lost for
    /// good are given up: the others stop, what is left of the task is
    /// planned for them from the services done and where they stand, they
    /// are flashed the new tables and go on, as many times as it takes;
    /// when nothing left can be done, they park and the run ends non-zero.
    ///
    /// # Errors
    /// The team not ready, a network failure.
    pub fn run(
        d: &Deployment,
        s: &zenoh::Session,
        net: &NetArgs,
        run: &RunArgs,
    ) -> Result<ExitCode, CliError> {
        let opts = MonitorOptions {
            time_scale: run.time_scale,
            timeout: seconds("timeout", run.timeout)?,
            wait: seconds("wait", net.wait)?,
            reflash: !run.no_reflash,
            light_cycle: seconds("light-cycle", run.light_cycle)?,
            flash_timeout: seconds("flash-timeout", net.flash_timeout)?,
            grace: run.grace.map(|g| seconds("grace", g)).transpose()?,
            ..MonitorOptions::default()
        };
        let json = run.json;
        let mut out = |line: &str| {
            if json {
                eprintln!("{line}");
            } else {
                println!("{line}");
            }
        };
        let failed = |e: &dyn std::fmt::Display| CliError::Failed(e.to_string());
        let mut progress = Progress::start(&d.mission);
        let mut before: Vec<MonitorReport> = Vec::new();
        let mut owned: Option<Deployment> = None;
        let mut web = match run.web {
            Some(addr) => {
                let live = crate::web::Live::start(d, addr, sim_hal::net::now_us())
                    .map_err(|e| failed(&e))?;
                out(&format!("live view: http://{}/", live.addr()));
                Some(live)
            }
            None => None,
        };
        let report = loop {
            let cur = owned.as_ref().unwrap_or(d);
            let r = match monitor(cur, s, &opts, &progress.lost, &mut out, web.as_mut())
                .map_err(|e| failed(&e))?
            {
                Ended::Report(report) => break report,
                Ended::Replan(r) => r,
            };
            before.push(r.report.clone());
            let config = crate::synthesis::Config::default();
            let mut next = match d
                .next_run(&mut progress, &r.progress, &config)
                .map_err(|e| failed(&e))?
            {
                NextRun::Plans { deployment, line } => {
                    out(&line);
                    deployment
                }
                NextRun::Park { deployment: mut park, why } => {
                    out(&format!("cannot finish the task: {why}; parking the others"));
                    flash_without(&mut park, s, net, &progress.lost)?;
                    if let Some(w) = web.as_mut() {
                        w.next_run();
                    }
                    let parked =
                        match monitor(&park, s, &opts, &progress.lost, &mut out, web.as_mut())
                            .map_err(|e| failed(&e))?
                        {
                            Ended::Report(p) => p,
                            Ended::Replan(p) => p.report,
                        };
                    let parked_ok = parked.verdict == Verdict::Satisfied;
                    before.push(parked);
                    let mut report = combine(&before);
                    report.verdict = Verdict::Aborted;
                    report.reason = format!(
                        "{why}; the others {}",
                        if parked_ok { "parked" } else { "did not all park" }
                    );
                    report.lost =
                        progress.lost_names(&d.mission).into_iter().map(str::to_owned).collect();
                    report.word = progress
                        .served
                        .iter()
                        .map(|&x| d.mission.alphabet.name(x).to_owned())
                        .collect();
                    if let Some(w) = &web {
                        w.close(&report);
                    }
                    return finish(&report, json);
                }
            };
            flash_without(&mut next, s, net, &progress.lost)?;
            if let Some(w) = web.as_mut() {
                w.next_run();
            }
            owned = Some(next);
        };
        before.push(report);
        let mut report = combine(&before);
        report.lost = progress.lost_names(&d.mission).into_iter().map(str::to_owned).collect();
        if before.len() > 1 {
            // The whole word: the services of every run, the last one's
            // judged against what was left of the task.
            let last = before.last().map_or(Verdict::Aborted, |r| r.verdict);
            report.verdict = last;
            report.accepted = crate::deployment::verdict::TaskTrack::accepts(
                &d.task,
                &report
                    .word
                    .iter()
                    .filter_map(|w| d.mission.alphabet.lookup(w))
                    .collect::<Vec<_>>(),
            );
        }
        if let Some(w) = &web {
            w.close(&report);
        }
        finish(&report, json)
    }

    /// One report of the runs of a deployment, in order: their words,
    /// re-flashes, dropped frames, time; the last one's verdict.
    fn combine(runs: &[MonitorReport]) -> MonitorReport {
        let mut all = runs.last().cloned().unwrap_or_else(|| MonitorReport {
            verdict: Verdict::Aborted,
            reason: String::new(),
            word: Vec::new(),
            accepted: false,
            safety_violations: Vec::new(),
            reflashed: Vec::new(),
            lost: Vec::new(),
            dropped: 0,
            seconds: 0.0,
        });
        all.word = runs.iter().flat_map(|r| r.word.iter().cloned()).collect();
        all.safety_violations =
            runs.iter().flat_map(|r| r.safety_violations.iter().cloned()).collect();
        all.reflashed = runs.iter().flat_map(|r| r.reflashed.iter().cloned()).collect();
        all.dropped = runs.iter().map(|r| r.dropped).sum();
        all.seconds = runs.iter().map(|r| r.seconds).sum();
        all
    }

    fn finish(report: &MonitorReport, json: bool) -> Result<ExitCode, CliError> {
        if json {
            println!("{}", serde_json::to_string(report).unwrap_or_default());
        } else {
            println!(
                "verdict: {} ({}); word: {}",
                report.verdict,
                report.reason,
                report.word.join(" ")
            );
        }
        Ok(if report.verdict == Verdict::Satisfied { ExitCode::SUCCESS } else { ExitCode::from(1) })
    }
}
