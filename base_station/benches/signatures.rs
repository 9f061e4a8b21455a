//! The cost of authentication (`shared_proto::auth`): checking a car's
//! signature of a wait-and-leave frame and of an event, the station's of a
//! control, and a car signing a frame, for frames never seen before and
//! for copies (remembered). `docs/performance.md` reports them with the
//! machine they ran on: a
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
    // A copy of a frame already checked: the memo's answer.
    g.bench_function("check a copy of a wait-and-leave frame", |b| {
        b.iter(|| {
            auth::open_car_signed(black_box(&signed_sync), &car_pub, Context::Sync { run: 7 })
                .is_ok()
        })
    });
    g.bench_function("check a copy of an event", |b| {
        b.iter(|| {
            auth::open_car_signed(black_box(&signed_event), &car_pub, Context::Report).is_ok()
        })
    });
    g.bench_function("check a copy of a control", |b| {
        b.iter(|| auth::open_signed(black_box(&signed_control), &station_pub).is_ok())
    });
    // Frames never seen before (each iteration another run number, so
    // another signed message): the Ed25519 check itself, as a flood of
    // distinct frames costs.
    let mut run = 1_000u64;
    let mut fresh = |make: &dyn Fn(u64) -> Vec<u8>| {
        run += 1;
        (run, make(run))
    };
    g.bench_function("check a fresh wait-and-leave frame", |b| {
        b.iter_batched(
            || fresh(&|run| auth::car_signed(&frame, &car, Context::Sync { run })),
            |(run, f)| auth::open_car_signed(&f, &car_pub, Context::Sync { run }).is_ok(),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("check a fresh control", |b| {
        b.iter_batched(
            || {
                fresh(&|run| {
                    let c = Envelope {
                        mission: 9,
                        body: Body::Control(Stamp { run, seq: 1 }, Control::Abort { plan: 4 }),
                    };
                    auth::signed(&c.to_vec(), &station)
                })
            },
            |(_, f)| auth::open_signed(&f, &station_pub).is_ok(),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("sign a fresh wait-and-leave frame", |b| {
        b.iter_batched(
            || fresh(&|run| vec![run as u8]).0,
            |run| auth::car_signed(&frame, &car, Context::Sync { run }),
            criterion::BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
