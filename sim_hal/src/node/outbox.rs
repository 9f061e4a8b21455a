//! What a car says: its status, its numbered events (kept to be said
//! again when the station asks), and what its firmware reported.

use super::*;

impl<'c> CarNode<'c> {
    /// Says the status when `force`, or when its period has passed.
    pub fn publish_status(&mut self, now_us: u64, force: bool) {
        let every = u64::try_from(self.cfg.status_every.as_micros()).unwrap_or(u64::MAX);
        let due = self.last_status_us.is_none_or(|t| now_us.saturating_sub(t) >= every);
        if force || due {
            let plain = self.envelope(Body::Status(self.status())).to_vec();
            let bytes = auth::car_signed(&plain, &self.cfg.identity, Context::Report);
            self.out.push_back(NodeOutput::Status(bytes));
            self.last_status_us = Some(now_us);
        }
    }

    pub(super) fn event(&mut self, at_us: u64, kind: EventKind) {
        let Some(keys) = &self.keys else { return };
        let ev = Event {
            robot: self.cfg.robot,
            run: keys.run,
            boot: self.status.boot,
            seq: self.seq,
            at_us,
            kind,
        };
        let plain = self.envelope(Body::Event(ev)).to_vec();
        let bytes = auth::car_signed(&plain, &self.cfg.identity, Context::Report);
        self.seq = self.seq.wrapping_add(1);
        if self.sent.len() == EVENT_LOG {
            self.sent.pop_front();
            self.sent_from = self.sent_from.wrapping_add(1);
        }
        self.sent.push_back(bytes.clone());
        self.out.push_back(NodeOutput::Event(bytes));
    }

    /// Says this run's events again from number `from`, at most
    /// [`RESEND_MAX`] of them (the station asks again for more).
    pub(super) fn resend(&mut self, from: u32) {
        let skip = from.saturating_sub(self.sent_from) as usize;
        let again: Vec<Vec<u8>> = self.sent.iter().skip(skip).take(RESEND_MAX).cloned().collect();
        self.out.extend(again.into_iter().map(NodeOutput::Event));
    }

    /// Whether the station has said it holds every event this car said in
    /// its run ([`Control::Heard`]): a car whose plan ended lingers until
    /// then (within its bound), to say again what was lost on the way.
    pub fn all_heard(&self) -> bool {
        self.heard.is_some_and(|(run, next)| run == self.seq_run && next >= self.seq)
    }

    /// Whether a car whose plan ended at `ended_us` with `exit` still
    /// lingers at `now_us`: its final status stays on the network for
    /// [`CarConfig::linger`]; a car that did its plan stays on until the
    /// station says it holds every event of it ([`CarNode::all_heard`]: one
    /// lost on the way is asked for again while the car is still there to
    /// say it), at most [`LINGER_MAX`] (a station that is gone says
    /// nothing). A plan aborted or given up ended the run: the station has
    /// judged it.
    pub fn lingers(&self, now_us: u64, ended_us: u64, exit: CarExit) -> bool {
        let us = |d: WallDuration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let since = now_us.saturating_sub(ended_us);
        since < us(self.cfg.linger)
            || (exit == CarExit::Done && !self.all_heard() && since < us(LINGER_MAX))
    }

    /// Turns what the firmware reported into events and status, the
    /// firmware being `at` after them; `true` if the status changed (of
    /// whom it waits for at a meeting, only that it begins to wait).
    /// [`PlanRun`] calls it each pass; a model of the car's body may call it
    /// with reports of its own.
    pub fn firmware_said(&mut self, at_us: u64, reports: Vec<Report>, at: FirmwareAt) -> bool {
        let before = self.status;
        let world = &self.cfg.world;
        let vertex_name =
            |v: u16| world.vertices.get(usize::from(v)).map_or("?".to_owned(), |x| x.name.clone());
        let request_name =
            |r: u16| world.requests.get(usize::from(r)).cloned().unwrap_or_else(|| format!("#{r}"));
        let car_names = |mask: u64| -> String {
            let names: Vec<&str> = (0..world.cars.len())
                .filter(|&i| i < 64 && mask & (1 << i) != 0)
                .map(|i| world.cars[i].name.as_str())
                .collect();
            names.join(", ")
        };
        for r in reports {
            if let Some(kind) = r.event() {
                self.event(at_us, kind);
            }
            match r {
                Report::Progress(step, vertex) => {
                    self.log(Level::Info, format!("step {step}: at {}", vertex_name(vertex)));
                    self.status.vertex = vertex;
                }
                Report::Begin(request, occurrence) => {
                    let what = match occurrence {
                        // For people the first meeting is occurrence 1.
                        Some(k) => format!(
                            "meeting for {} (occurrence {}): every owner is here, serving",
                            request_name(request),
                            k + 1
                        ),
                        None => format!("serving {}", request_name(request)),
                    };
                    self.log(Level::Info, what);
                }
                Report::End(request) => {
                    self.log(Level::Debug, format!("served {}", request_name(request)));
                }
                Report::Waiting(request, occurrence, missing) => {
                    if missing != 0 && self.status.waiting_on != PeerSet(missing) {
                        let line = format!(
                            "at the meeting for {} (occurrence {}): waiting for {}",
                            request_name(request),
                            occurrence + 1,
                            car_names(missing)
                        );
                        self.log(Level::Info, line);
                    }
                    self.status.waiting_on = PeerSet(missing);
                }
                Report::Fault(robot_fw::Fault::StepTimeout { step, vertex }) => {
                    self.log(
                        Level::Warn,
                        format!("step {step} (to vertex {vertex}) overran its timeout"),
                    );
                }
                Report::Fault(f) => self.log(Level::Warn, format!("firmware fault: {f:?}")),
            }
        }
        self.status.step = at.step;
        self.status.phase = at.phase;
        if !at.waiting {
            self.status.waiting_on = PeerSet::default();
        }
        // Whom it waits for at a meeting changes with every peer heard
        // (presence is first-hand): that goes out with the next periodic
        // status, not in a status of its own each time (24 owners at one
        // meeting would say 23 each, all at once).
        CarStatus { waiting_on: before.waiting_on, ..self.status } != before
            || (self.status.waiting_on != before.waiting_on && before.waiting_on.0 == 0)
    }
}
