//! Runs N executor steps (a lane-following step: one `on_road` interrupt
//! completes the step and begins the next) and nothing else, so that an
//! instruction counter (`valgrind --tool=callgrind`) run with two values of
//! N gives the cost of one step: the difference divided by the difference
//! of N. Usage: `step_cost N` (N <= 1000).

use robot_fw::time::Instant;
use robot_fw::{Config, Executor, Input, Sensor};
use shared_proto::table::{Action, Header, Interrupts, Primitive, Step, encode};

fn main() {
    let n: u16 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(100).min(1000);
    // The table is the same whatever N: only the steps run differ.
    let steps: Vec<Step> = (0..=1000u16)
        .map(|k| Step {
            vertex: k % 50,
            primitive: if k == 0 { Primitive::Hold } else { Primitive::FollowRoad },
            until: if k == 0 { Interrupts::NONE } else { Interrupts::ON_ROAD },
            action: Action::None,
        })
        .collect();
    let header = Header { plan_hash: 1, robot: 0, team: 1, requests: 1, vertices: 50, steps: 1001 };
    let mut buf = vec![0u8; 64 + steps.len() * 8];
    let bytes = encode(&header, &steps, &mut buf).expect("the table fits").to_vec();
    let mut exec = Executor::new(&bytes, 1, 0, Config::default()).expect("a valid table");
    let mut outputs = 0usize;
    outputs += exec.handle(Input::Start, Instant::ZERO).len();
    outputs += exec.handle(Input::Tick, Instant::ZERO).len();
    for k in 0..u64::from(n) {
        outputs += std::hint::black_box(
            exec.handle(Input::Sensor(Sensor::OnRoad), Instant::from_millis(k)),
        )
        .len();
    }
    assert_eq!(exec.is_done(), n == 1000);
    println!("{n} steps, {outputs} outputs");
}
