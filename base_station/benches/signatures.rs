//! The cost of authentication (`shared_proto::auth`): checking a car's
//! signature of a wait-and-leave frame and of an event, the station's of a
//! control, and a car signing a frame. `docs/deployment.md` ("What it
//! costs") reports them as frames a second on the machine they ran on: a
//! car checks at most `sim_hal::node::SYNC_CHECKS` and `STATION_CHECKS`
//! signatures a 100 ms window, the station's judge `CAR_CHECKS`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use shared_proto::auth::{self, CarKey, Context, StationKey};
use shared_proto::deploy::{Body, Control, Envelope, Event, EventKind, Stamp};
use shared_proto::sync::SyncMessage;
use shared_proto::table::PeerSet;

fn bench(c: &mut Criterion) {
    let car = CarKey::from_secret([1; 32]);
    let station = StationKey::from_secret([2; 32]);
    let sync = SyncMessage {
        mission: 0x06dd_3a3f_b440_b0b7,
        request: 5,
        occurrence: 0,
        sender: 1,
        present: PeerSet(0b11),
        ready: PeerSet(0b01),
    };
    let frame = sync.encode(&mut [0u8; SyncMessage::MAX_LEN]).unwrap().to_vec();
    let signed_sync = auth::car_signed(&frame, &car, Context::Sync { run: 7 });
    let event = Envelope {
        mission: 9,
        body: Body::Event(Event {
            robot: 1,
            run: 7,
            boot: 3,
            seq: 12,
            at_us: 1_800_000_000_000_000,
            kind: EventKind::ServiceStart { request: 5, occurrence: Some(0) },
        }),
    }
    .to_vec();
    let signed_event = auth::car_signed(&event, &car, Context::Report);
    let control = Envelope {
        mission: 9,
        body: Body::Control(Stamp { run: 7, seq: 1 }, Control::Abort { plan: 4 }),
    }
    .to_vec();
    let signed_control = auth::signed(&control, &station);
    let (car_pub, station_pub) = (car.public(), station.public());
    let mut g = c.benchmark_group("signatures");
    g.bench_function("check a wait-and-leave frame", |b| {
        b.iter(|| {
            auth::open_car_signed(black_box(&signed_sync), &car_pub, Context::Sync { run: 7 })
                .is_ok()
        })
    });
    g.bench_function("check an event", |b| {
        b.iter(|| {
            auth::open_car_signed(black_box(&signed_event), &car_pub, Context::Report).is_ok()
        })
    });
    g.bench_function("check a control", |b| {
        b.iter(|| auth::open_signed(black_box(&signed_control), &station_pub).is_ok())
    });
    g.bench_function("sign a wait-and-leave frame", |b| {
        b.iter(|| auth::car_signed(black_box(&frame), &car, Context::Sync { run: 7 }))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
