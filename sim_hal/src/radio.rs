//! The simulated radio: broadcast within a vertex where robots can talk,
//! with seeded fault injection (loss, duplication, delay and so reordering),
//! in the spirit of smoltcp's `FaultInjector`.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::RngCore;

/// Counts of what happened on the air.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MessageStats {
    /// Frames the cars broadcast.
    pub sent: u64,
    /// Copies delivered to a receiver.
    pub delivered: u64,
    /// Copies lost.
    pub lost: u64,
    /// Extra copies delivered.
    pub duplicated: u64,
    /// Frames sent where nobody could hear them (not a communication vertex).
    pub out_of_range: u64,
}

/// A uniform number in [0, 1).
pub(crate) fn unit(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// A frame in flight: arrival time (ms), sequence number (ties in sending
/// order), receiver, bytes.
type InFlight = (u64, u64, usize, Vec<u8>);

/// Frames in flight, delivered in order of arrival time.
#[derive(Debug, Default)]
pub struct Air {
    queue: BinaryHeap<Reverse<InFlight>>,
    seq: u64,
    /// The counts so far.
    pub stats: MessageStats,
}

impl Air {
    /// Schedules `frame` for `receiver` at `at_ms`.
    pub fn schedule(&mut self, at_ms: u64, receiver: usize, frame: Vec<u8>) {
        self.seq += 1;
        self.queue.push(Reverse((at_ms, self.seq, receiver, frame)));
    }

    /// Broadcasts `frame` to `receivers` at `now_ms` with the fault model.
    #[allow(clippy::too_many_arguments)]
    pub fn broadcast(
        &mut self,
        rng: &mut ChaCha8Rng,
        now_ms: u64,
        frame: &[u8],
        receivers: &[usize],
        loss: f64,
        dup: f64,
        max_delay_ms: u64,
    ) {
        self.stats.sent += 1;
        for &r in receivers {
            if unit(rng) < loss {
                self.stats.lost += 1;
                continue;
            }
            let copies = if unit(rng) < dup { 2 } else { 1 };
            for c in 0..copies {
                let delay = if max_delay_ms == 0 {
                    0
                } else {
                    rng.next_u64() % max_delay_ms.saturating_add(1)
                };
                self.schedule(now_ms + delay, r, frame.to_vec());
                self.stats.delivered += 1;
                if c == 1 {
                    self.stats.duplicated += 1;
                }
            }
        }
    }

    /// The next frame due at or before `now_ms`.
    pub fn due(&mut self, now_ms: u64) -> Option<(usize, Vec<u8>)> {
        match self.queue.peek() {
            Some(Reverse((at, ..))) if *at <= now_ms => {
                self.queue.pop().map(|Reverse((_, _, r, f))| (r, f))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use rand_chacha::rand_core::SeedableRng;

    #[test]
    fn fault_rates_follow_the_configuration() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut air = Air::default();
        let receivers = [1usize, 2, 3, 4];
        for t in 0..5_000u64 {
            air.broadcast(&mut rng, t, &t.to_le_bytes(), &receivers, 0.3, 0.2, 50);
        }
        let s = air.stats;
        let copies = 5_000 * receivers.len() as u64;
        assert_eq!(s.sent, 5_000);
        let lost = s.lost as f64 / copies as f64;
        assert!((lost - 0.3).abs() < 0.02, "loss {lost}");
        let kept = copies - s.lost;
        let dup = s.duplicated as f64 / kept as f64;
        assert!((dup - 0.2).abs() < 0.02, "duplication {dup}");
        assert_eq!(s.delivered, kept + s.duplicated);
        // Delays stay within the bound and reorder frames.
        let mut last_sent = [0u64; 5];
        let mut reordered = 0;
        let mut delivered = 0;
        for now in 0..=5_050u64 {
            while let Some((r, f)) = air.due(now) {
                let sent = u64::from_le_bytes(f.try_into().unwrap());
                assert!(sent <= now && now - sent <= 50, "sent {sent}, delivered {now}");
                if sent < last_sent[r] {
                    reordered += 1;
                }
                last_sent[r] = last_sent[r].max(sent);
                delivered += 1;
            }
        }
        assert_eq!(delivered, s.delivered);
        assert!(reordered > 100, "{reordered} frames overtaken");
    }

    #[test]
    fn no_faults_means_every_copy_arrives_at_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut air = Air::default();
        air.broadcast(&mut rng, 10, b"x", &[0, 1], 0.0, 0.0, 0);
        assert_eq!(air.due(9), None);
        assert_eq!(air.due(10), Some((0, b"x".to_vec())));
        assert_eq!(air.due(10), Some((1, b"x".to_vec())));
        assert_eq!(air.due(10), None);
        assert_eq!(air.stats, MessageStats { sent: 1, delivered: 2, ..MessageStats::default() });
    }
}
