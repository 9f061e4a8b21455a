//! The whole synthesis (Algorithm 1, plans, tables) on the bundled examples.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rule_station::mission::Mission;
use rule_station::synthesis::{Config, Status, synthesize};
use rule_station::task::Task;

fn load(name: &str) -> (Mission, Task) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples").join(name);
    let mission = Mission::load(&dir.join("mission.toml")).expect("example mission");
    let task = Task::load(&dir.join("task.re"), &mission.alphabet).expect("example task");
    (mission, task)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("compile");
    for name in ["rule_city", "five_cars"] {
        let (mission, task) = load(name);
        group.bench_function(name, |b| {
            b.iter(|| {
                let s = synthesize(black_box(&mission), black_box(&task), &Config::default())
                    .expect("examples synthesize");
                assert_eq!(s.status, Status::Ok);
                s.robots.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
