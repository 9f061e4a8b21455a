//! The fuzz targets' bodies (`fuzz/src/lib.rs`: strategy tables,
//! wait-and-leave frames, deployment messages off the network, a board's
//! link frames and flash slots, task texts) on stable, bounded: each runs
//! on its seeds (`fuzz/testdata/`, and valid inputs built here from the
//! bundled examples) and on a fixed number of seeded mutations of them
//! (bit flips, bytes changed, cuts, insertions, repeats, splices of two
//! seeds). A body asserts what must hold for every input; each target
//! must also have decoded a share of its mutated inputs, so the mutations
//! reach past the checksums into the decoders. Deeper runs are the
//! libFuzzer targets' (`fuzz/README.md`, nightly, by hand).

#[path = "../../fuzz/src/lib.rs"]
mod bodies;

use std::path::Path;

use rule_station::deployment::Deployment;
use rule_station::keys::Credentials;
use rule_tests::load_example;
use shared_proto::deploy::{Body, Control, Envelope, Event, EventKind, Light, Stamp};
use shared_proto::link::{self, Down, FlashHeader, Up};
use shared_proto::sync::SyncMessage;
use shared_proto::table::PeerSet;

/// Mutated inputs tried per target.
const MUTATIONS: usize = 400_000;

/// A small, seeded generator (xorshift64*): the runs are the same on every
/// machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One mutation of `seeds[k]` (another seed may be spliced in).
fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut b = seeds[rng.below(seeds.len())].clone();
    for _ in 0..=rng.below(3) {
        let at = rng.below(b.len() + 1);
        match rng.below(6) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] ^= 1 << rng.below(8);
            }
            1 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] = rng.next() as u8;
            }
            2 => b.truncate(at),
            3 => b.insert(at, rng.next() as u8),
            4 if !b.is_empty() => {
                let from = rng.below(b.len());
                let len = rng.below(b.len() - from + 1).min(64);
                let chunk = b[from..from + len].to_vec();
                b.splice(at..at, chunk);
            }
            _ => {
                let other = &seeds[rng.below(seeds.len())];
                let cut = rng.below(other.len() + 1);
                b.truncate(at);
                b.extend_from_slice(&other[cut..]);
            }
        }
    }
    b
}

/// Runs `body` on every seed, then on [`MUTATIONS`] mutations of them;
/// how many mutated inputs it said it decoded.
fn run(name: &str, seeds: &[Vec<u8>], body: fn(&[u8]) -> bool) -> usize {
    assert!(!seeds.is_empty(), "{name}: no seeds");
    let whole = seeds.iter().filter(|s| body(s)).count();
    let mut rng = Rng(0x5eed_0000 ^ name.len() as u64 ^ (seeds.len() as u64) << 20);
    let decoded = (0..MUTATIONS).filter(|_| body(&mutate(&mut rng, seeds))).count();
    println!(
        "{name}: {whole} of {} seeds and {decoded} of {MUTATIONS} mutations decoded",
        seeds.len()
    );
    decoded
}

fn testdata(dir: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/testdata").join(dir);
    let mut out: Vec<Vec<u8>> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| std::fs::read(e.expect("an entry").path()).expect("a file"))
        .collect();
    out.sort();
    out
}

/// The paper's case, compiled and deployed (nothing on a network).
fn paper() -> (Deployment, Vec<Vec<u8>>) {
    let (mission, task) = load_example("rule_city");
    let s = rule_station::synthesis::synthesize(&mission, &task, &Default::default()).unwrap();
    let tables: Vec<Vec<u8>> = s.robots.iter().map(|p| p.table.clone()).collect();
    let (creds, _) = Credentials::from_seed(&mission, 5);
    let dir = rule_tests::example("rule_city");
    let mut d = Deployment::new(mission, &task, tables.clone(), &dir, creds).unwrap();
    d.run = 0x0b5e_55ed;
    (d, tables)
}

#[test]
fn strategy_tables() {
    let (_, tables) = paper();
    let mut seeds = testdata("table_decode");
    seeds.extend(tables);
    assert!(run("table_decode", &seeds, bodies::table_decode) > MUTATIONS / 1000);
}

#[test]
fn wait_and_leave_frames() {
    let seeds: Vec<Vec<u8>> = (0..8u8)
        .map(|k| {
            let m = SyncMessage {
                mission: 0x1234_5678_9abc_def0 ^ u64::from(k),
                request: u16::from(k) * 3,
                occurrence: u16::from(k % 3),
                sender: k,
                present: PeerSet(0b1011 << k),
                ready: PeerSet(1 << k),
            };
            let mut buf = [0u8; SyncMessage::MAX_LEN];
            m.encode(&mut buf).unwrap().to_vec()
        })
        .collect();
    assert!(run("sync_decode", &seeds, bodies::sync_decode) > MUTATIONS / 1000);
}

#[test]
fn deployment_messages() {
    let (d, _) = paper();
    let m = d.mission_file;
    let stamp = Stamp { run: d.run, seq: 9 };
    let env = |body| Envelope { mission: m, body }.to_vec();
    let event = |kind| Event { robot: 1, run: d.run, boot: 7, seq: 3, at_us: 1_000_000, kind };
    let seeds = vec![
        d.hello_request(),
        d.flash_request(0, d.run, &[1; 32], None),
        d.replan_request(d.run, 4, d.plan, PeerSet(0b10)),
        env(Body::Event(event(EventKind::Reached { step: 4, vertex: 12 }))),
        env(Body::Event(event(EventKind::ServiceStart { request: 5, occurrence: Some(1) }))),
        env(Body::Control(stamp, Control::Abort { plan: d.plan })),
        env(Body::Control(stamp, Control::Heard { plan: d.plan, robot: 1, next: 40 })),
        env(Body::Control(stamp, Control::Present { plan: d.plan, alive: PeerSet(3) })),
        env(Body::Light(stamp, Light { vertex: 3, east_west: true })),
    ];
    assert!(run("envelope_decode", &seeds, bodies::envelope_decode) > MUTATIONS / 1000);
}

#[test]
fn link_frames() {
    let frame = |m: &Down<'_>| {
        let mut out = [0u8; link::MAX_FRAME];
        link::encode(m, &mut out).unwrap().to_vec()
    };
    let up = |m: &Up<'_>| {
        let mut out = [0u8; link::MAX_FRAME];
        link::encode(m, &mut out).unwrap().to_vec()
    };
    let header = FlashHeader { robot: 1, mission: 77, plan: 99, len: 130, crc: 0xdead_beef };
    let seeds = vec![
        frame(&Down::Start),
        frame(&Down::Tick { now_ms: 123_456 }),
        frame(&Down::Sensor(3)),
        frame(&Down::Radio(&[9, 8, 7, 6, 5, 4])),
        frame(&Down::FlashBegin(header)),
        frame(&Down::FlashChunk { offset: 96, data: &[0xa5; 40] }),
        frame(&Down::FlashEnd),
        frame(&Down::Resume { step: 7, arrived: true }),
        frame(&Down::Absent(0b100)),
        frame(&Down::Reset),
        up(&Up::Stop),
        up(&Up::Broadcast(&[1, 2, 3, 4])),
        up(&Up::NoTable),
    ];
    assert!(run("link_decode", &seeds, bodies::link_decode) > MUTATIONS / 1000);
}

#[test]
fn task_texts() {
    let mut seeds: Vec<Vec<u8>> = [
        "a b + b a",
        "(a & b) c*",
        "H1 (L1 & (a + b)?) c+",
        "G(a -> F b) & !c U H1",
        "X(a) | WX(b) R L1",
        "((((((a))))))",
        "a b # a comment\n c",
        "é ( a",
        "",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    for ex in ["rule_city/task.re", "rule_city/task.ltl", "cover/task.re", "five_cars/task.re"] {
        seeds.push(std::fs::read(rule_tests::example(ex)).unwrap());
    }
    assert!(run("task_parse", &seeds, bodies::task_parse) > MUTATIONS / 1000);
    // Deep nesting and long texts, whole: no stack overflow, no panic.
    for deep in [
        format!("{}a{}", "(".repeat(100_000), ")".repeat(100_000)),
        format!("{}a", "!".repeat(100_000)),
        format!("{}a{}", "X(".repeat(50_000), ")".repeat(50_000)),
        "(".repeat(200_000),
        "a ".repeat(100_000),
    ] {
        bodies::task_parse(deep.as_bytes());
    }
}
