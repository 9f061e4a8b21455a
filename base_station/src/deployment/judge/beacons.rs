//! The judge's clock: the wait for the team, the start repeated, the
//! lights and presence said on change and every second, and when it next
//! needs the clock (`Judge::poll_at`).

use super::*;

impl<'d> Judge<'d> {
    /// When, at the latest, the judge next needs [`Judge::tick`] if
    /// nothing arrives (Unix µs; `None` once it has ended): now when it
    /// has something to say; else the earliest of the end of the wait for
    /// the team, the next start or lights to repeat, the next change of a
    /// light, a gap to chase, a car to ask again, a service to ripen, a
    /// car past its grace and the run's time limit. A driver sleeps until
    /// then or until the network delivers something, as
    /// `robot_fw::Executor::poll_at` lets a board's run loop sleep.
    pub fn poll_at(&self, now_us: u64) -> Option<u64> {
        if !self.out.is_empty() {
            return Some(now_us);
        }
        let us = |d: std::time::Duration| u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let hold = us(self.opts.hold_back);
        let patience = hold.saturating_mul(25);
        let gaps =
            self.cars.iter().filter_map(|w| w.gap).map(|(since, asked)| {
                asked.saturating_add(hold).min(since.saturating_add(patience))
            });
        match self.stage {
            Stage::Ended => None,
            Stage::Arming { until_us } => Some(until_us),
            Stage::Stopping { until_us } => gaps.chain([until_us]).min(),
            Stage::Running => {
                let mut at = self.t0_us.saturating_add(us(self.opts.timeout));
                let mut soon = |t: u64| at = at.min(t);
                if self.cars.iter().any(|w| !w.started) {
                    soon(self.last_start_us.map_or(now_us, |t| t.saturating_add(200_000)));
                }
                soon(self.last_lights_us.map_or(now_us, |t| t.saturating_add(1_000_000)));
                if let Some(t) = self.next_light_change(now_us) {
                    soon(t);
                }
                gaps.for_each(&mut soon);
                for w in &self.cars {
                    if let Asking::Again(t) = w.asking {
                        soon(t);
                    }
                }
                if let Some(t) = self.referee.ripens_at(now_us, hold, patience) {
                    soon(t);
                }
                if let Some(grace) = self.opts.grace {
                    (0..self.cars.len())
                        .filter(|&i| !self.referee.done(i))
                        .filter_map(|i| self.referee.down_since(i))
                        .for_each(|from| soon(from.saturating_add(us(grace))));
                }
                Some(at)
            }
        }
    }

    /// When the first intersection's light next changes, after `now_us`:
    /// the first time [`Judge::tick`] reads the simulated millisecond at
    /// which it changes (as `tick_running` reads the time).
    pub(super) fn next_light_change(&self, now_us: u64) -> Option<u64> {
        let scale = self.opts.time_scale.max(1e-9);
        let sim_ms = (now_us.saturating_sub(self.t0_us) as f64 / 1000.0 * scale) as u64;
        let to_change = self
            .intersections
            .iter()
            .map(|&(v, _)| shared_proto::deploy::light_changes_in(v, sim_ms, self.cycle_ms))
            .min()?;
        let at_sim_ms = sim_ms.saturating_add(to_change) as f64;
        let at = self.t0_us.saturating_add((at_sim_ms * 1000.0 / scale).ceil() as u64);
        Some(at.max(now_us.saturating_add(1)))
    }

    pub(super) fn tick_arming(&mut self, now_us: u64, until_us: u64) {
        let d = self.d;
        let armed =
            |w: &Watch| w.status.is_some_and(|s| s.plan == d.plan && s.phase == Phase::Armed);
        let gone = &self.gone;
        if self.cars.iter().enumerate().all(|(i, w)| gone[i] || armed(w)) {
            self.stage = Stage::Running;
            self.t0_us = now_us;
            self.out.push_back(Output::Log(format!(
                "{}: {} cars armed with plan {:016x}; starting (time x{})",
                d.mission.name,
                self.gone.iter().filter(|g| !**g).count(),
                d.plan,
                self.opts.time_scale
            )));
            self.tick_running(now_us);
            return;
        }
        if now_us < until_us {
            return;
        }
        let mut why = String::new();
        for (i, w) in self.cars.iter().enumerate().filter(|(i, w)| !gone[*i] && !armed(w)) {
            let state = match (w.alive, w.status) {
                (false, _) => "is not on the network".to_owned(),
                (true, None) => "has sent no status".to_owned(),
                (true, Some(s)) if s.plan != d.plan => {
                    format!("has not taken this plan ({})", s.phase)
                }
                (true, Some(s)) => format!("is {}", s.phase),
            };
            let sep = if why.is_empty() { "" } else { "; " };
            let _ = write!(why, "{sep}car {} {state}", d.name(i));
        }
        self.stage = Stage::Ended;
        self.out.push_back(Output::NotReady(format!(
            "the team is not ready after {:.1} s: {why} (run `rule-car` for each robot and `rule-station flash` first)",
            self.opts.wait.as_secs_f64()
        )));
    }

    pub(super) fn tick_running(&mut self, now_us: u64) {
        let d = self.d;
        self.chase_gaps(now_us);
        for i in 0..self.cars.len() {
            let w = &mut self.cars[i];
            if matches!(w.asking, Asking::Again(t) if now_us >= t) {
                w.asking = if w.alive { Asking::Hello } else { Asking::Nothing };
                if w.alive {
                    self.out.push_back(Output::Hello(i));
                }
            }
        }
        // Start, repeated until every car has started (a put can precede a
        // subscriber's arrival); lights on change and every second.
        if self.cars.iter().any(|w| !w.started)
            && self.last_start_us.is_none_or(|t| now_us.saturating_sub(t) >= 200_000)
        {
            let start = Control::Start {
                plan: d.plan,
                time_scale_milli: self.scale_milli,
                light_cycle_ms: self.cycle_ms as u32,
                lights_since_us: self.t0_us,
            };
            let stamp = self.stamp(now_us);
            self.out.push_back(Output::Control(d.signed(Body::Control(stamp, start))));
            self.last_start_us = Some(now_us);
        }
        let sim_ms =
            (now_us.saturating_sub(self.t0_us) as f64 / 1000.0 * self.opts.time_scale) as u64;
        let refresh = self.last_lights_us.is_none_or(|l| now_us.saturating_sub(l) >= 1_000_000);
        for k in 0..self.intersections.len() {
            let v = self.intersections[k].0;
            let ew = shared_proto::deploy::light_east_west(v, sim_ms, self.cycle_ms);
            if refresh || self.light_state.get(&v) != Some(&ew) {
                self.light_state.insert(v, ew);
                let stamp = self.stamp(now_us);
                let bytes = d.signed(Body::Light(stamp, Light { vertex: v, east_west: ew }));
                let chunk = self.intersections[k].1.clone();
                self.out.push_back(Output::Light { chunk, bytes });
            }
        }
        // Who is on the network, as the station sees it, on each change and
        // with the lights: a car whose own link to a peer dropped goes on
        // taking it as there (the station passes their frames on).
        let alive = PeerSet(
            (0..self.cars.len().min(64))
                .filter(|&i| self.cars[i].alive && !self.gone[i])
                .fold(0, |m, i| m | 1 << i),
        );
        if refresh || self.last_present != Some(alive) {
            self.last_present = Some(alive);
            let stamp = self.stamp(now_us);
            let present = Control::Present { plan: d.plan, alive };
            self.out.push_back(Output::Control(d.signed(Body::Control(stamp, present))));
        }
        if refresh {
            self.last_lights_us = Some(now_us);
        }
        if self.past_grace(now_us) {
            return;
        }
        self.judge_word(now_us);
    }
}
