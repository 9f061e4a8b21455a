//! The station's controls, lights and presence, each fresh and signed,
//! the team's liveliness, and what an idle car does next.

use super::*;

impl<'c> CarNode<'c> {
    /// A team member's liveliness token appeared or went: a peer whose car
    /// process is gone is absent, and no meeting with it starts its service.
    pub fn on_alive(&mut self, name: &str, present: bool) {
        let Some(i) = self.cfg.world.cars.iter().position(|c| c.name == name) else { return };
        if i >= 64 || i == usize::from(self.cfg.robot) {
            return;
        }
        let bit = 1u64 << i;
        if present {
            self.absent.0 &= !bit;
        } else {
            self.log(Level::Info, format!("peer {name} is gone"));
            self.absent.0 |= bit;
            if let Some(v) = self.vouch_from.get_mut(i) {
                *v = None;
            }
        }
    }

    /// The station's [`Control::Present`], stamped `stamp`.
    pub(super) fn on_present(&mut self, now_us: u64, stamp: u64, alive: PeerSet) {
        for i in 0..self.vouch_from.len() {
            // Named while this car has lost it: from the first such stamp.
            let named = self.absent.contains(i) && alive.contains(i);
            self.vouch_from[i] = named.then(|| self.vouch_from[i].unwrap_or(stamp));
        }
        let before = self.absent(now_us);
        self.present = Some((stamp, alive, now_us));
        let after = self.absent(now_us);
        for i in 0..self.vouch_from.len() {
            if before.contains(i) && !after.contains(i) {
                let name = self.cfg.world.cars[i].name.clone();
                self.log(
                    Level::Info,
                    format!("peer {name}: the station still reaches it (our link to it dropped)"),
                );
            }
        }
    }

    /// `true` for a stamp of the plan's run, later than the last one taken
    /// on its key (`light`: an intersection's, else the control key's).
    pub(super) fn fresh(&self, stamp: Stamp, light: Option<u16>) -> bool {
        let Some(k) = &self.keys else { return false };
        let last = match light {
            Some(v) => self.last_light.get(&v).copied().unwrap_or(0),
            None => self.last_control,
        };
        stamp.run == k.run && stamp.seq > last
    }

    /// Takes a fresh stamp on its key: later ones only, from now on.
    pub(super) fn take(&mut self, stamp: Stamp, light: Option<u16>) {
        match light {
            Some(v) => *self.last_light.entry(v).or_insert(0) = stamp.seq,
            None => self.last_control = stamp.seq,
        }
    }

    /// A frame on a light key: taken if the station signed it for this
    /// run, later than the intersection's last.
    pub fn on_light(&mut self, now_us: u64, bytes: &[u8]) {
        let fresh_light = |n: &Self, b: &Body<'_>| matches!(b, Body::Light(stamp, l) if n.fresh(*stamp, Some(l.vertex)));
        let what = "on a light key (unsigned, stale or misplaced)";
        let Some(env) = self.signed(now_us, bytes, what, true, fresh_light) else { return };
        if let Body::Light(stamp, Light { vertex, east_west }) = env.body {
            self.take(stamp, Some(vertex));
            self.lights.insert(vertex, east_west);
            self.light_heard.insert(vertex, now_us);
        }
    }

    /// A frame on the control key: a start or an abort, taken if the
    /// station signed it for this run, later than the last, and (a start)
    /// with a time scale and light cycle cars accept.
    pub fn on_control(&mut self, now_us: u64, bytes: &[u8]) {
        let fresh_control =
            |n: &Self, b: &Body<'_>| matches!(b, Body::Control(stamp, _) if n.fresh(*stamp, None));
        let what = "on the control key (unsigned, stale or replayed)";
        let Some(env) = self.signed(now_us, bytes, what, false, fresh_control) else { return };
        let Body::Control(stamp, control) = env.body else { return };
        self.take(stamp, None);
        match control {
            Control::Start { plan, time_scale_milli, light_cycle_ms, lights_since_us } => {
                if !TIME_SCALE_MILLI.contains(&time_scale_milli)
                    || !LIGHT_CYCLE_MS.contains(&light_cycle_ms)
                {
                    self.log(
                        Level::Warn,
                        format!(
                            "refused a start: time scale {time_scale_milli}/1000 or light cycle {light_cycle_ms} ms out of range"
                        ),
                    );
                    return;
                }
                self.asked = Some(Asked::Start {
                    plan,
                    scale: time_scale_milli,
                    cycle: light_cycle_ms,
                    since_us: lights_since_us,
                    heard_us: now_us,
                });
            }
            Control::Abort { plan } => self.asked = Some(Asked::Abort { plan }),
            Control::Halt { plan } => self.asked = Some(Asked::Halt { plan }),
            Control::Resend { plan, robot, from } => {
                if robot == self.cfg.robot && self.keys.is_some() && plan == self.status.plan {
                    self.resend(from);
                }
            }
            Control::Present { plan, alive } => {
                if plan == self.status.plan {
                    self.on_present(now_us, stamp.seq, alive);
                }
            }
            Control::Heard { plan, robot, next } => {
                if robot == self.cfg.robot && plan == self.status.plan {
                    self.heard = Some((stamp.run, next));
                }
            }
        }
    }

    /// Between plans: the plan to run (armed and started, or resumed),
    /// still waiting, or timed out (the idle limit passed). An abort of the
    /// armed plan drops it.
    pub fn poll_idle(&mut self, now_us: u64) -> Idle {
        match std::mem::replace(&mut self.holding, Holding::Nothing) {
            Holding::Resumed(p) => return Idle::Run(p),
            Holding::Armed(mut p) => match self.asked.take() {
                Some(Asked::Start { plan, heard_us, .. })
                    if plan == p.plan && now_us.saturating_sub(heard_us) >= self.fence_us() =>
                {
                    // Heard before the car froze: the run may be over (its
                    // abort missed). A start of a run still on comes again.
                    let ago = now_us.saturating_sub(heard_us) as f64 / 1e6;
                    self.log(Level::Warn, format!("dropped a start heard {ago:.1} s ago"));
                    self.holding = Holding::Armed(p);
                }
                Some(Asked::Start { plan, scale, cycle, since_us, .. }) if plan == p.plan => {
                    p.scale = scale;
                    self.light_rule = Some((u64::from(cycle), since_us, u64::from(scale)));
                    return Idle::Run(p);
                }
                Some(Asked::Abort { plan } | Asked::Halt { plan }) if plan == p.plan => {
                    self.forget_plan(now_us);
                }
                _ => self.holding = Holding::Armed(p),
            },
            Holding::Nothing => self.asked = None,
        }
        let limit = self.cfg.idle_limit.map(|l| u64::try_from(l.as_micros()).unwrap_or(u64::MAX));
        if limit.is_some_and(|l| now_us.saturating_sub(self.idle_since_us) >= l) {
            return Idle::TimedOut;
        }
        self.publish_status(now_us, false);
        Idle::Waiting
    }

    /// Whether intersection `v` is green at `now_us` for an approach from
    /// `from`: the station's last light, or, when it has been silent for
    /// `lights_silence`, the lights' rule of the start.
    pub fn green(&self, now_us: u64, v: u16, from: u16) -> bool {
        let silence = u64::try_from(self.cfg.lights_silence.as_micros()).unwrap_or(u64::MAX);
        let heard = self.light_heard.get(&v).is_some_and(|&t| now_us.saturating_sub(t) < silence);
        let east_west = match (heard, self.light_rule) {
            (true, _) | (false, None) => self.lights.get(&v).copied(),
            (false, Some((cycle, since_us, scale))) => {
                let sim_ms = (u128::from(now_us.saturating_sub(since_us)) * u128::from(scale)
                    / 1_000_000) as u64;
                Some(light_east_west(v, sim_ms, cycle))
            }
        };
        east_west.is_some_and(|ew| green_for_axis(&self.pos, v, from, ew))
    }
}
