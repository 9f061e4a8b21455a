//! Robots lost for good (past the grace, or dropped by the operator's
//! signed request): the team told to stop, waited for, and the replan
//! handed over with what was served and where each car stands.

use super::*;

impl<'d> Judge<'d> {
    /// With `--grace`, a car down longer than the grace is lost for good:
    /// the team stops to replan without it. `true` if that began.
    pub(super) fn past_grace(&mut self, now_us: u64) -> bool {
        let Some(grace) = self.opts.grace else { return false };
        let grace_us = u64::try_from(grace.as_micros()).unwrap_or(u64::MAX);
        let lost: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                !self.referee.done(i)
                    && self
                        .referee
                        .down_since(i)
                        .is_some_and(|from| now_us.saturating_sub(from) >= grace_us)
            })
            .collect();
        if lost.is_empty() {
            return false;
        }
        let names: Vec<&str> = lost.iter().map(|&i| self.name(i)).collect();
        let why = format!(
            "{} lost for good (down longer than the grace of {:.1} s)",
            names.join(", "),
            grace.as_secs_f64()
        );
        self.begin_replan(now_us, &lost, why);
        true
    }

    /// An operator's replan request on the station's key: taken when the
    /// station signed it for this run and plan, later than the last.
    pub(super) fn on_replan_request(&mut self, now_us: u64, bytes: &[u8]) {
        let d = self.d;
        // What the request says is checked before its signature (a flood
        // of requests of another run, plan or an old stamp costs no
        // verification), and only then the signature.
        let req = auth::split(bytes)
            .ok()
            .and_then(|(m, _)| Envelope::decode(m, d.mission_file).ok())
            .and_then(|env| match env.body {
                Body::Replan(stamp, req) => Some((stamp, req)),
                _ => None,
            });
        let n = self.cars.len();
        let Some((stamp, req)) = req
            .filter(|(stamp, req)| {
                stamp.run == self.run
                    && stamp.seq > self.last_request
                    && req.plan == d.plan
                    && req.drop.0 != 0
                    && (n >= 64 || req.drop.0 >> n == 0)
            })
            .filter(|_| self.replan_checks.spend(now_us))
            .filter(|_| auth::open_signed(bytes, &d.station.public()).is_ok())
        else {
            self.drop_frame(now_us);
            return;
        };
        self.last_request = stamp.seq;
        if self.stage != Stage::Running {
            return;
        }
        let lost: Vec<usize> = (0..n).filter(|&i| req.drop.contains(i) && !self.gone[i]).collect();
        if lost.is_empty() || (0..n).all(|i| self.gone[i] || req.drop.contains(i)) {
            self.log(now_us, "refused a replan request: it drops nobody left, or everybody");
            return;
        }
        let names: Vec<&str> = lost.iter().map(|&i| self.name(i)).collect();
        let why = format!("the operator dropped {}", names.join(", "));
        self.begin_replan(now_us, &lost, why);
    }

    /// Robots `lost` are lost for good: every car is told to stop (a halt
    /// of the plan: it then waits for a new table), and the judge waits for the others to stop
    /// before it hands over the replan.
    pub(super) fn begin_replan(&mut self, now_us: u64, lost: &[usize], why: String) {
        if self.stage != Stage::Running {
            return;
        }
        for &i in lost {
            self.losing[i] = true;
        }
        let left: Vec<&str> = (0..self.cars.len())
            .filter(|&i| !self.gone[i] && !self.losing[i])
            .map(|i| self.name(i))
            .collect();
        self.log(
            now_us,
            format_args!("{why}: stopping the team to replan for {}", left.join(", ")),
        );
        self.why_losing = why;
        let frames = self.five(now_us, Control::Halt { plan: self.d.plan });
        self.out.push_back(Output::Abort(frames));
        let wait = u64::try_from(self.opts.flash_timeout.as_micros()).unwrap_or(u64::MAX);
        self.stage = Stage::Stopping { until_us: now_us.saturating_add(wait) };
    }

    /// Waiting for the team to stop for a replan: every car that is on
    /// the network and still has a part stops (its `Aborted` event or a
    /// final status), or the wait ends; a car still down then is lost
    /// too, one still running ends the run.
    pub(super) fn tick_stopping(&mut self, now_us: u64, until_us: u64) {
        self.chase_gaps(now_us);
        let running: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                let w = &self.cars[i];
                let stopped =
                    self.gone[i] || self.referee.done(i) || w.halted || self.referee.is_down(i);
                !stopped && (w.alive || !self.losing[i])
            })
            .collect();
        let down: Vec<usize> = (0..self.cars.len())
            .filter(|&i| {
                !self.gone[i] && !self.losing[i] && !self.referee.done(i) && self.referee.is_down(i)
            })
            .collect();
        if running.is_empty() && down.is_empty() {
            self.finish_replan(now_us);
            return;
        }
        if now_us < until_us {
            return;
        }
        if let Some(&i) = running.first() {
            let why = format!(
                "{} did not stop for the replan within {:.1} s",
                self.name(i),
                self.opts.flash_timeout.as_secs_f64()
            );
            self.end_aborting(now_us, Verdict::Aborted, why, true);
            return;
        }
        for i in down {
            self.losing[i] = true;
            self.log(now_us, format_args!("{} is still down: lost for good too", self.name(i)));
        }
        self.finish_replan(now_us);
    }

    /// The team has stopped: what it served, where each car stands, and
    /// who is lost, for the replan.
    pub(super) fn finish_replan(&mut self, now_us: u64) {
        let d = self.d;
        let served = self.referee.served_so_far();
        let at = (0..self.cars.len())
            .map(|i| {
                self.referee
                    .reached(i)
                    .map(|(_, v)| crate::mission::Vertex::from_usize(usize::from(v)))
            })
            .collect();
        // A car process that is not on the network (lost, or one that
        // ended after its plan) cannot take a new table.
        let lost = (0..self.cars.len())
            .map(|i| self.gone[i] || self.losing[i] || !self.cars[i].alive)
            .collect();
        let progress = Progress { served: served.clone(), at, lost };
        let why = std::mem::take(&mut self.why_losing);
        let report = MonitorReport {
            verdict: Verdict::Aborted,
            reason: why.clone(),
            word: served.iter().map(|&s| d.mission.alphabet.name(s).to_owned()).collect(),
            accepted: false,
            safety_violations: self.referee.violation_texts(),
            reflashed: std::mem::take(&mut self.reflashed),
            lost: self.gone_names(),
            dropped: self.dropped,
            seconds: self.secs(now_us),
        };
        self.stage = Stage::Ended;
        self.out.push_back(Output::Replan(Box::new(Replanning { progress, why, report })));
    }
}
