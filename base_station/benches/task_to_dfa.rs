//! Task -> minimal DFA (parse, Thompson, subset construction, Hopcroft) for
//! the paper's task and for generated tasks of 10, 100 and 1,000 symbols.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rule_station::automata::Alphabet;
use rule_station::automata::compile::min_dfa;
use rule_station::automata::regex::parse;
use rule_station::generate;

fn compile(text: &str, alpha: &Alphabet) -> usize {
    let ast = parse(text, alpha).expect("benchmark tasks parse");
    min_dfa(&ast, alpha).expect("benchmark tasks determinize").state_count()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("task_to_min_dfa");
    let paper = Alphabet::new(["L1", "L2", "L3", "L4", "L5", "H1", "H2"]).unwrap();
    let text = "L4L5 + H1(L1L2 + L2L1)H2(L1L3 + L3L1)";
    group.bench_function("paper", |b| b.iter(|| compile(black_box(text), &paper)));
    let alpha = Alphabet::new(generate::request_names(20)).unwrap();
    for n in [10, 100, 1_000] {
        let text = generate::task(n, 20, 42);
        eprintln!("generated task of {n} symbols: {} DFA states", compile(&text, &alpha));
        group.bench_with_input(BenchmarkId::new("generated", n), &text, |b, t| {
            b.iter(|| compile(black_box(t), &alpha))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
