//! The judge's intake of car frames: statuses and events checked (who,
//! run, process, signature within the budget), events taken once and in
//! order, gaps asked for again and given up past the patience, and a car
//! told when every event of it is here.

use super::*;

impl<'d> Judge<'d> {
    /// Counts a frame dropped (forged, replayed, a copy, of another run),
    /// and says how many at most once a second, as the cars do (a flood
    /// is one line a second, not one a frame).
    pub(super) fn drop_frame(&mut self, now_us: u64) {
        self.dropped += 1;
        self.unreported += 1;
        if self.dropped_said_us.is_none_or(|t| now_us.saturating_sub(t) >= 1_000_000) {
            let n = std::mem::take(&mut self.unreported);
            self.dropped_said_us = Some(now_us);
            self.log(
                now_us,
                format_args!(
                    "dropped {n} frame(s) (not signed by their car, replayed, copies, or of another run)"
                ),
            );
        }
    }

    pub(super) fn on_status(&mut self, now_us: u64, i: usize, bytes: &[u8]) {
        if i >= self.cars.len() {
            return;
        }
        let d = self.d;
        // Who the status says it is from is checked first, its signature
        // (by that robot) last and within the budget: a flood costs a
        // decoding a frame.
        let claimed = match d.claimed(bytes) {
            Some((Envelope { body: Body::Status(st), .. }, who, run, _))
                if usize::from(who) == i =>
            {
                Some((st, run))
            }
            _ => None,
        };
        let Some((st, run)) =
            claimed.filter(|_| self.checks.spend(now_us) && d.signed_by(i, bytes))
        else {
            self.drop_frame(now_us);
            return;
        };
        if self.run == 0 && run != 0 && st.plan == d.plan {
            // A separate monitor learns the run from a car's status of
            // this plan.
            self.run = run;
        }
        // Of this run; else a status of before a flash, or of another run.
        let tagged = (run == self.run).then_some(st);
        if let Stage::Arming { .. } = self.stage {
            match tagged {
                Some(st) => {
                    self.cars[i].status = Some(st);
                    self.cars[i].boot = Some(st.boot);
                }
                // Before a flash a car's status is a hint.
                None if st.phase == Phase::Unflashed => {
                    let w = &mut self.cars[i];
                    if w.status.is_none_or(|s| s.phase == Phase::Unflashed) {
                        w.status = Some(st);
                    }
                }
                None => self.drop_frame(now_us),
            }
            return;
        }
        let st = match tagged {
            // Said before an event already seen: what the car was then
            // (a `fenced` status of before a re-flash, behind the resumed
            // run's start) is no news, and no reason to act.
            Some(st) if self.cars[i].last_seq.is_some_and(|l| st.next_event <= l) => return,
            Some(st) if self.cars[i].boot == Some(st.boot) => st,
            // An earlier process's (it goes quiet).
            Some(_) => return,
            // A restarted car, not yet re-flashed.
            None if st.phase == Phase::Unflashed => st,
            None => {
                self.drop_frame(now_us);
                return;
            }
        };
        if st.phase != Phase::Unflashed {
            self.cars[i].status = Some(st);
        }
        let taking = self.taking_events();
        let w = &mut self.cars[i];
        if w.boot == Some(st.boot) && st.phase != Phase::Unflashed && taking {
            w.named = w.named.max(st.next_event);
            if w.next_seq() < w.named {
                self.note_gap(now_us, i);
            } else if matches!(st.phase, Phase::Done | Phase::Aborted) {
                // Its plan ended and nothing of it is missing: it may go.
                self.say_heard(now_us, i);
            }
        }
        if matches!(self.stage, Stage::Stopping { .. })
            && matches!(st.phase, Phase::Halted | Phase::Aborted | Phase::Done | Phase::Fenced)
        {
            self.cars[i].halted = true;
        }
        // The car stopped its plan by itself (its `Aborted` event may have
        // been lost while its links came back; its status says it again,
        // tagged, every period).
        let w = &mut self.cars[i];
        if st.phase == Phase::Fenced
            && w.boot == Some(st.boot)
            && w.started
            && !self.referee.done(i)
        {
            self.on_stopped(now_us, i);
        } else if w.fence == Fence::Reflashed && st.phase != Phase::Fenced {
            w.fence = Fence::Clear;
        }
        let line = progress_line(d, i, &st);
        // A car that finished and then dropped its table (`--once`) has
        // nothing more to say about this run.
        let after_done = self.referee.done(i) && st.phase == Phase::Unflashed;
        if !after_done && self.cars[i].shown.as_ref() != Some(&line) {
            self.log(now_us, &line);
            self.cars[i].shown = Some(line);
        }
    }

    /// Whether events are taken now: while the plan runs, and while the
    /// team stops for a replan.
    pub(super) fn taking_events(&self) -> bool {
        matches!(self.stage, Stage::Running | Stage::Stopping { .. })
    }

    pub(super) fn on_event(&mut self, now_us: u64, i: usize, bytes: &[u8]) {
        if i >= self.cars.len() || !self.taking_events() {
            return;
        }
        // What the event says is checked first, its signature last (and
        // within the budget): a flood costs a decoding a frame.
        let ev: Event = match self.d.claimed(bytes) {
            Some((Envelope { body: Body::Event(ev), .. }, who, run, _))
                if usize::from(who) == i && run == self.run =>
            {
                ev
            }
            _ => {
                self.drop_frame(now_us);
                return;
            }
        };
        let w = &self.cars[i];
        let next = w.next_seq();
        if w.boot != Some(ev.boot) || ev.seq < next || w.early.contains_key(&ev.seq) {
            // An earlier process's, or a replay (or a copy of one said
            // again).
            self.drop_frame(now_us);
            return;
        }
        if !self.checks.spend(now_us) || !self.d.signed_by(i, bytes) {
            self.drop_frame(now_us);
            return;
        }
        let w = &mut self.cars[i];
        if ev.seq > next {
            // Events are missing before it: it waits for them.
            if w.early.len() < EARLY_MAX {
                w.early.insert(ev.seq, ev);
            }
            self.note_gap(now_us, i);
            return;
        }
        let last =
            matches!(ev.kind, EventKind::Done | EventKind::Aborted | EventKind::GaveUp { .. });
        self.take_event(now_us, i, ev);
        // The events it held that now follow.
        self.take_held(now_us, i);
        let w = &mut self.cars[i];
        if w.early.is_empty() && w.next_seq() >= w.named {
            w.gap = None;
            if last || self.referee.done(i) {
                // Its last word, with nothing missing before it.
                self.say_heard(now_us, i);
            }
        }
    }

    /// Car `i`'s events are missing (some later one, or a status naming
    /// later ones, came): it is asked for them at once, and again each
    /// hold-back while they do not come ([`Judge::chase_gaps`]).
    pub(super) fn note_gap(&mut self, now_us: u64, i: usize) {
        if self.cars[i].gap.is_none() {
            self.cars[i].gap = Some((now_us, 0));
            self.ask_again(now_us, i);
        }
    }

    /// Tells car `i` that every event it said up to its next one is here
    /// ([`Control::Heard`]): a car whose plan ended lingers until it hears
    /// it, to say again what the station asks for.
    pub(super) fn say_heard(&mut self, now_us: u64, i: usize) {
        let d = self.d;
        let Ok(robot) = u8::try_from(i) else { return };
        let heard = Control::Heard { plan: d.plan, robot, next: self.cars[i].next_seq() };
        let stamp = self.stamp(now_us);
        self.out.push_back(Output::Control(d.signed(Body::Control(stamp, heard))));
    }

    pub(super) fn ask_again(&mut self, now_us: u64, i: usize) {
        let d = self.d;
        let w = &mut self.cars[i];
        let from = w.next_seq();
        if let Some((_, asked)) = &mut w.gap {
            *asked = now_us;
        }
        let Ok(robot) = u8::try_from(i) else { return };
        let resend = Control::Resend { plan: d.plan, robot, from };
        let stamp = self.stamp(now_us);
        self.out.push_back(Output::Control(d.signed(Body::Control(stamp, resend))));
    }

    /// Asks again for missing events each hold-back; past the patience,
    /// what is missing is missing: the events held after the gap are
    /// taken (and the gap said).
    pub(super) fn chase_gaps(&mut self, now_us: u64) {
        let hold = u64::try_from(self.opts.hold_back.as_micros()).unwrap_or(u64::MAX);
        let patience = hold.saturating_mul(25);
        for i in 0..self.cars.len() {
            let Some((since, asked)) = self.cars[i].gap else { continue };
            if now_us.saturating_sub(since) >= patience {
                let w = &mut self.cars[i];
                let from = w.next_seq();
                let to = w.early.keys().next().copied().unwrap_or(w.named).max(from);
                w.gap = None;
                w.last_seq = to.checked_sub(1).or(w.last_seq);
                if to > from {
                    self.log(
                        now_us,
                        format_args!(
                            "events #{from} to #{} of {} never came; going on without them",
                            to - 1,
                            self.name(i)
                        ),
                    );
                }
                self.take_held(now_us, i);
            } else if now_us.saturating_sub(asked) >= hold {
                self.ask_again(now_us, i);
            }
        }
    }

    /// Takes the events car `i` held that now follow in its order.
    pub(super) fn take_held(&mut self, now_us: u64, i: usize) {
        while self.taking_events() {
            let w = &mut self.cars[i];
            let next = w.next_seq();
            let Some(ev) = w.early.remove(&next) else { break };
            self.take_event(now_us, i, ev);
        }
    }

    /// Takes car `i`'s next event, in its order.
    pub(super) fn take_event(&mut self, now_us: u64, i: usize, ev: Event) {
        let stopping = matches!(self.stage, Stage::Stopping { .. });
        let fits = self.referee.take(i, ev.seq, ev.at_us, ev.kind);
        let w = &mut self.cars[i];
        w.last_seq = Some(ev.seq);
        if !fits {
            // Its number is taken (asking for it again would bring the
            // same), what it says is not.
            self.dropped += 1;
            if !std::mem::replace(&mut w.nonsense, true) {
                self.log(
                    now_us,
                    format_args!(
                        "{}'s event #{} names what its table or the mission does not hold ({:?}): dropped, as any such event of it",
                        self.name(i),
                        ev.seq,
                        ev.kind
                    ),
                );
            }
            return;
        }
        match ev.kind {
            EventKind::Started { .. } => {
                w.started = true;
                // The new run of a re-flashed process: what it says from
                // now on is current.
                if w.fence == Fence::Reflashed {
                    w.fence = Fence::Clear;
                }
            }
            EventKind::StepTimeout { step, vertex } => {
                let v = self.d.vertex_name(vertex);
                self.log(
                    now_us,
                    format_args!("{} step {step} to {v} overran its timeout", self.name(i)),
                );
            }
            EventKind::GaveUp { step } => {
                let why = format!(
                    "{} gave the plan up at step {step} (its run timeout; event #{} of {})",
                    self.name(i),
                    ev.seq,
                    self.name(i)
                );
                self.end_aborting(now_us, Verdict::Aborted, why, true);
            }
            // Stopped for a replan.
            EventKind::Aborted if stopping => w.halted = true,
            // Before the station's abort, a car aborts only when it fences
            // itself: it is to be flashed again, from its progress.
            EventKind::Aborted if !self.referee.done(i) => self.on_stopped(now_us, i),
            // What the referee took alone.
            EventKind::Aborted
            | EventKind::Reached { .. }
            | EventKind::ServiceStart { .. }
            | EventKind::ServiceEnd { .. }
            | EventKind::Done => {}
        }
    }
}
