//! One-way latency of wait-and-leave messages over zenoh on loopback: two
//! peer sessions in one process (so one monotonic clock times both ends),
//! the configuration the car processes use, one `SyncMessage` frame per
//! millisecond on a `rule/<mission>/sync/<request>/<occurrence>` key.
//!
//! `cargo run --release -p sim-hal --features zenoh --example sync_latency [N]`

use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use shared_proto::sync::SyncMessage;
use shared_proto::table::PeerSet;
use sim_hal::net::{Endpoints, Keys, open};
use zenoh::Wait;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5_000);
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let listen = format!("tcp/127.0.0.1:{port}");
    let a =
        open(&Endpoints { connect: vec![], listen: vec![listen.clone()], security: None }).unwrap();
    let b = open(&Endpoints::car(vec![listen], vec![], None)).unwrap();
    let keys = Keys::new("latency").unwrap();
    let key = keys.sync("H1", 0);
    let t0 = Instant::now();
    let arrivals: Arc<Mutex<Vec<(u16, Duration)>>> = Arc::default();
    let sink = Arc::clone(&arrivals);
    let _sub = b
        .declare_subscriber(keys.every_sync())
        .callback(move |s| {
            let at = t0.elapsed();
            if let Ok(m) = SyncMessage::decode(&s.payload().to_bytes()) {
                sink.lock().unwrap().push((m.occurrence, at));
            }
        })
        .wait()
        .unwrap();
    let publisher = a.declare_publisher(key).wait().unwrap();
    while !publisher.matching_status().wait().unwrap().matching() {
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut sent = Vec::with_capacity(n);
    let mut buf = [0u8; SyncMessage::MAX_LEN];
    for i in 0..n {
        let m = SyncMessage {
            mission: 0x1234_5678,
            request: 0,
            occurrence: i as u16,
            sender: 0,
            present: PeerSet(0b11),
            ready: PeerSet(0b01),
        };
        let frame = m.encode(&mut buf).unwrap().to_vec();
        sent.push(t0.elapsed());
        publisher.put(frame).wait().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(200));
    let got = arrivals.lock().unwrap().clone();
    let mut lat: Vec<f64> = got
        .iter()
        .filter_map(|&(i, at)| sent.get(usize::from(i)).map(|&s| (at - s).as_secs_f64() * 1e6))
        .collect();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize];
    println!(
        "sync messages over zenoh on loopback: {} sent, {} received; one-way latency p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        n,
        lat.len(),
        q(0.5),
        q(0.99),
        q(1.0)
    );
}
