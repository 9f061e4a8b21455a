//! The word as it ripens, handed to the verdict machine, and the end of
//! the run: the report, and aborts for every car.

use super::*;

impl<'d> Judge<'d> {
    /// The word, as it grows; each shared service checked once ripe; the
    /// verdict when everyone is done; the run's time limit.
    pub(super) fn judge_word(&mut self, now_us: u64) {
        let d = self.d;
        let hold = u64::try_from(self.opts.hold_back.as_micros()).unwrap_or(u64::MAX);
        // While a car's events are missing, one of them may be a service
        // earlier than any pending, or an owner's arrival: nothing ripens
        // until they come or the judge gives them up
        // ([`Judge::chase_gaps`]). A shared service waits, past the hold,
        // until every owner's own events have caught up with it (its
        // reports of that meeting travel on its own key and may come later
        // than a peer's); never longer than the patience, after which
        // what is missing is missing.
        if self.cars.iter().all(|w| w.gap.is_none()) {
            let patience_us = hold.saturating_mul(25);
            self.referee.settle(Ripe::After { now_us, hold_us: hold, patience_us });
        }
        match self.referee.finding() {
            Some(f @ (Finding::Unsafe(_) | Finding::LeftTask(_))) => {
                let why = f.text(&self.referee);
                self.end_aborting(now_us, Verdict::Violated, why, true);
                return;
            }
            Some(f @ (Finding::Accepted | Finding::Rejected)) => {
                let why = f.text(&self.referee);
                self.end(now_us, f.verdict(), why);
                return;
            }
            None => {}
        }
        let limit = u64::try_from(self.opts.timeout.as_micros()).unwrap_or(u64::MAX);
        if now_us.saturating_sub(self.t0_us) >= limit {
            let waiting: Vec<String> = self
                .cars
                .iter()
                .enumerate()
                .filter(|&(i, _)| !self.referee.done(i))
                .map(|(i, w)| match w.status {
                    _ if self.referee.is_down(i) => format!("{} is down", d.name(i)),
                    Some(st) => progress_line(d, i, &st),
                    None => format!("{} has sent no status", d.name(i)),
                })
                .collect();
            let why = format!(
                "no verdict after {:.0} s: {}",
                self.opts.timeout.as_secs_f64(),
                waiting.join("; ")
            );
            self.end_aborting(now_us, Verdict::Timeout, why, false);
        }
    }

    /// Five signed copies of `control`, each with its own stamp (a car that
    /// connects late must still hear one).
    pub(super) fn five(&mut self, now_us: u64, control: Control) -> Vec<Vec<u8>> {
        (0..5)
            .map(|_| {
                let stamp = self.stamp(now_us);
                self.d.signed(Body::Control(stamp, control))
            })
            .collect()
    }

    /// Ends the run: signed aborts for every car, a log line when `say`,
    /// and the report.
    pub(super) fn end_aborting(&mut self, now_us: u64, verdict: Verdict, why: String, say: bool) {
        let frames = self.five(now_us, Control::Abort { plan: self.d.plan });
        self.out.push_back(Output::Abort(frames));
        if say {
            let label = if verdict == Verdict::Violated { "VIOLATED" } else { "ABORT" };
            self.log(now_us, format_args!("{label}: {why}"));
        }
        self.end(now_us, verdict, why);
    }

    pub(super) fn gone_names(&self) -> Vec<String> {
        (0..self.cars.len())
            .filter(|&i| self.gone[i] || self.losing[i])
            .map(|i| self.name(i).to_owned())
            .collect()
    }

    pub(super) fn end(&mut self, now_us: u64, verdict: Verdict, reason: String) {
        let report = MonitorReport {
            verdict,
            accepted: self.referee.accepted(),
            word: self.referee.word_names(),
            safety_violations: self.referee.violation_texts(),
            reason,
            reflashed: std::mem::take(&mut self.reflashed),
            lost: self.gone_names(),
            dropped: self.dropped,
            seconds: self.secs(now_us),
        };
        self.stage = Stage::Ended;
        self.out.push_back(Output::End(report));
    }
}
