//! A car lost and back: down periods, who it is asked, its re-flash from
//! the progress it reported, a car that fenced itself.

use super::*;

impl<'d> Judge<'d> {
    pub(super) fn on_alive(&mut self, now_us: u64, i: usize, present: bool) {
        let Some(w) = self.cars.get_mut(i) else { return };
        w.alive = present;
        if self.stage != Stage::Running || self.referee.done(i) {
            return;
        }
        let lost = self.referee.is_down(i);
        if !present && w.started && !lost {
            self.referee.went_down(i, now_us);
            let at = self.referee.reached(i).map_or("its start".to_owned(), |(k, v)| {
                format!("step {k} ({})", self.d.vertex_name(v))
            });
            self.log(
                now_us,
                format_args!("{} LOST (liveliness token gone) after {at}", self.name(i)),
            );
        } else if present && lost {
            // Back: the same process (it was frozen or cut off), or a new
            // one that needs its plan again. Down time ends now.
            self.referee.came_up(i, now_us);
            if w.asking == Asking::Nothing {
                w.asking = Asking::Hello;
                self.out.push_back(Output::Hello(i));
            }
        }
    }

    pub(super) fn on_hello(&mut self, now_us: u64, i: usize, boot: Option<u64>) {
        let Some(w) = self.cars.get_mut(i) else { return };
        if w.asking != Asking::Hello {
            return;
        }
        w.asking = Asking::Nothing;
        if boot.is_some() && boot == w.boot && w.fence != Fence::Stopped {
            self.log(
                now_us,
                format_args!("{} is back (the same car process: it was unreachable)", self.name(i)),
            );
            return;
        }
        if !self.opts.reflash {
            let why = format!("{} restarted and re-flashing is off", self.name(i));
            self.end_aborting(now_us, Verdict::Aborted, why, false);
            return;
        }
        match self.resume_point(i) {
            Err(why) => self.end_aborting(now_us, Verdict::Aborted, why, true),
            Ok(r) => {
                self.cars[i].asking = Asking::Flash(r);
                self.out.push_back(Output::Reflash(i, r));
            }
        }
    }

    pub(super) fn on_flashed(&mut self, now_us: u64, i: usize, outcome: FlashOutcome) {
        let Some(w) = self.cars.get_mut(i) else { return };
        let Asking::Flash(r) = w.asking else { return };
        w.asking = Asking::Nothing;
        match outcome {
            FlashOutcome::Accepted { boot, .. } => {
                // A new process numbers its events from 0; the same one
                // goes on from where it was (its earlier events stay old).
                if w.boot != Some(boot) {
                    (w.last_seq, w.named, w.gap) = (None, 0, None);
                    w.early.clear();
                }
                w.boot = Some(boot);
                if w.fence == Fence::Stopped {
                    w.fence = Fence::Reflashed;
                }
                self.reflashed.push(self.name(i).to_owned());
                self.log(
                    now_us,
                    format_args!(
                        "{} re-flashed: resuming at step {} ({}{})",
                        self.name(i),
                        r.step,
                        self.d.vertex_name(r.vertex),
                        if r.arrived { ", already there" } else { "" }
                    ),
                );
            }
            FlashOutcome::Unproven(n) => {
                // Not the robot: it gets nothing, and the run goes on
                // without it until the robot itself answers.
                w.asking = Asking::Again(now_us.saturating_add(ASK_AGAIN_US));
                self.log(
                    now_us,
                    format_args!(
                        "{}: {n} answer(s) to the station, none signed by its identity key (an impostor?): nothing sent; asking again",
                        self.name(i)
                    ),
                );
            }
            other => {
                let why = format!("{} restarted and its re-flash failed: {other}", self.name(i));
                self.end_aborting(now_us, Verdict::Aborted, why, false);
            }
        }
    }

    /// Car `i`'s process stopped its plan by itself (its fence): it is to
    /// be flashed again from its progress.
    pub(super) fn on_stopped(&mut self, now_us: u64, i: usize) {
        let w = &mut self.cars[i];
        if w.fence != Fence::Clear {
            return;
        }
        w.fence = Fence::Stopped;
        let ask = w.asking == Asking::Nothing;
        if ask {
            w.asking = Asking::Hello;
        }
        self.log(
            now_us,
            format_args!(
                "{} stopped its plan (frozen or starved past its fence, or its board restarted); flashing it again",
                self.name(i)
            ),
        );
        if ask {
            self.out.push_back(Output::Hello(i));
        }
    }

    /// Where car `i`, restarted, picks its plan up, from what it reported
    /// before it was lost; removes an interrupted private service from the
    /// word.
    pub(super) fn resume_point(&mut self, i: usize) -> Result<Resume, String> {
        let d = self.d;
        let start = d.mission.robots[i].start.to_u16();
        // With the run's time scale and lights, as in its start.
        let (time_scale_milli, light_cycle_ms, lights_since_us) =
            (self.scale_milli, self.cycle_ms as u32, self.t0_us);
        let at = |step: u16, vertex: u16, arrived: bool| Resume {
            step,
            vertex,
            arrived,
            time_scale_milli,
            light_cycle_ms,
            lights_since_us,
        };
        let Some((k, v)) = self.referee.reached(i) else { return Ok(at(0, start, false)) };
        let next = at(k.saturating_add(1), v, false);
        let again = at(k, v, true);
        match d.steps[i].get(usize::from(k)).map(|s| s.action) {
            None | Some(Action::None) => Ok(next),
            Some(Action::Serve { .. } | Action::WaitAndLeave { .. }) if self.referee.ended(i) => {
                Ok(next)
            }
            Some(Action::Serve { .. }) => {
                // The interrupted service is done again from the start.
                self.referee.redo_service(i, k);
                Ok(again)
            }
            Some(Action::WaitAndLeave { request, occurrence, .. }) => {
                let begun: Vec<&str> = self
                    .referee
                    .begun(request, occurrence)
                    .into_iter()
                    .map(|r| d.name(r))
                    .collect();
                if begun.is_empty() {
                    Ok(again)
                } else {
                    Err(format!(
                        "{} restarted during the shared service of {} (occurrence {}), which {} had begun: the plan cannot be resumed",
                        d.name(i),
                        d.request_name(request),
                        occurrence + 1,
                        begun.join(", ")
                    ))
                }
            }
        }
    }
}
