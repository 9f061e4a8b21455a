//! Seeded generators of synthetic inputs, for benchmarks and scale tests.
//!
//! Generated tasks look like real ones: a sequence of stages, each a chain of
//! requests, a choice between chains, an unordered pair or triple (`&`), or
//! an optional or repeated chain. The same seed gives the same text on every
//! machine (SplitMix64, no external randomness).

/// SplitMix64 (Steele, Lea and Flood, 2014): a small, seedable generator.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// The request names `R0, R1, ...` used by generated tasks.
pub fn request_names(count: usize) -> Vec<String> {
    (0..count).map(|i| format!("R{i}")).collect()
}

/// A task of exactly `symbols` request occurrences over `requests` names
/// (see [`request_names`]), from `seed`.
pub fn task(symbols: usize, requests: usize, seed: u64) -> String {
    let mut rng = SplitMix64::new(seed);
    let names = request_names(requests.max(1));
    let mut pick = |rng: &mut SplitMix64| names[rng.below(names.len())].clone();
    let mut out = String::new();
    let mut left = symbols;
    while left > 0 {
        let kind = rng.below(6);
        let want = match kind {
            0 | 1 => 1 + rng.below(4),
            2 => 2 + rng.below(3),
            3 => 2 + rng.below(2),
            _ => 1 + rng.below(3),
        }
        .min(left);
        let chain =
            |rng: &mut SplitMix64, n: usize, pick: &mut dyn FnMut(&mut SplitMix64) -> String| {
                (0..n).map(|_| pick(rng)).collect::<Vec<_>>().join(" ")
            };
        let stage = match (kind, want) {
            (_, 1) | (0 | 1, _) => chain(&mut rng, want, &mut pick),
            (2, _) => {
                let first = want / 2;
                let a = chain(&mut rng, first, &mut pick);
                let b = chain(&mut rng, want - first, &mut pick);
                format!("({a} + {b})")
            }
            (3, _) => {
                let parts: Vec<String> = (0..want).map(|_| pick(&mut rng)).collect();
                format!("({})", parts.join(" & "))
            }
            (4, _) => format!("({})?", chain(&mut rng, want, &mut pick)),
            _ => format!("({})*", chain(&mut rng, want, &mut pick)),
        };
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(&stage);
        left -= want;
    }
    out
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::automata::Alphabet;
    use crate::automata::regex::parse;

    #[test]
    fn tasks_are_deterministic_and_have_the_asked_size() {
        for n in [1, 10, 100] {
            let t = task(n, 12, 7);
            assert_eq!(t, task(n, 12, 7));
            let alpha = Alphabet::new(request_names(12)).unwrap();
            let ast = parse(&t, &alpha).unwrap();
            assert_eq!(ast.symbol_count(), n, "{t}");
        }
        assert_ne!(task(50, 12, 1), task(50, 12, 2));
    }
}
