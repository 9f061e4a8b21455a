//! Task -> minimal DFA (parse, Thompson, subset construction, Hopcroft) for
//! the paper's task and for generated tasks of 10, 100 and 1,000 symbols;
//! formula -> minimal DFA (parse, progression, Hopcroft) for the paper's
//! task as a formula and for Dwyer's patterns; and, for 8 to 64 robots,
//! `F r0 && .. && F rN` against its regular expression form
//! `(Σ* r0 Σ*) & ..`: the explicit minimal DFA where it is small, and the
//! derivatives built along one run (what the on-demand search builds).

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rule_station::automata::compile::min_dfa;
use rule_station::automata::derive::Terms;
use rule_station::automata::regex::{Ast, parse};
use rule_station::automata::{Alphabet, Symbol};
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

/// The derivatives of `ast` along the run `r0 r1 .. rN` (each request
/// once): how many terms it took, and whether the run is accepted.
fn along_one_run(ast: &Ast, n: usize) -> (usize, bool) {
    let mut terms = Terms::new();
    let (t, _) = terms.from_ast(ast);
    let run: Vec<Symbol> = (0..n).map(|i| Symbol::new(i).unwrap()).collect();
    let ok = terms.accepts(t, &run);
    (terms.len(), ok)
}

fn bench_formulas(c: &mut Criterion) {
    let mut group = c.benchmark_group("formula_to_min_dfa");
    let paper = Alphabet::new(["L1", "L2", "L3", "L4", "L5", "H1", "H2"]).unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/rule_city/task.ltl"
    ))
    .unwrap();
    let formula = |t: &str, a: &Alphabet| {
        let ast = rule_station::automata::ltlf::parse(t, a).expect("benchmark formulas parse");
        min_dfa(&ast, a).expect("benchmark formulas translate").state_count()
    };
    group.bench_function("paper", |b| b.iter(|| formula(black_box(&text), &paper)));
    let pqrs = Alphabet::new(["p", "q", "r", "s"]).unwrap();
    let patterns: Vec<String> = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/testdata/ltlf/patterns.ltl"
    ))
    .unwrap()
    .lines()
    .map(|l| l.split('#').next().unwrap().trim().to_owned())
    .filter(|l| !l.is_empty())
    .collect();
    let states: usize = patterns.iter().map(|p| formula(p, &pqrs)).sum();
    eprintln!("{} patterns: {states} minimal DFA states in all", patterns.len());
    group.bench_function("patterns", |b| {
        b.iter(|| patterns.iter().map(|p| formula(black_box(p), &pqrs)).sum::<usize>())
    });
    group.finish();

    let mut group = c.benchmark_group("visits");
    for n in [8usize, 32, 64] {
        let names = generate::request_names(n);
        let alpha = Alphabet::new(&names).unwrap();
        let ltl = names.iter().map(|r| format!("F {r}")).collect::<Vec<_>>().join(" && ");
        let sigma = format!("({})*", names.join(" + "));
        let re =
            names.iter().map(|r| format!("({sigma} {r} {sigma})")).collect::<Vec<_>>().join(" & ");
        let (f, e) = (
            rule_station::automata::ltlf::parse(&ltl, &alpha).unwrap(),
            parse(&re, &alpha).unwrap(),
        );
        eprintln!(
            "visits {n}: along one run, formula {:?} (terms, accepted)",
            along_one_run(&f, n)
        );
        group.bench_with_input(BenchmarkId::new("formula_one_run", n), &f, |b, a| {
            b.iter(|| along_one_run(black_box(a), n))
        });
        // The expression's derivatives along one run: `Σ* & r0 & .. & rN`
        // less one request a step (unions inside others dropped).
        eprintln!("visits {n}: along one run, expression {:?}", along_one_run(&e, n));
        group.bench_with_input(BenchmarkId::new("expression_one_run", n), &e, |b, a| {
            b.iter(|| along_one_run(black_box(a), n))
        });
        if n <= 8 {
            eprintln!(
                "visits {n}: minimal DFA {} states (formula), {} (expression)",
                min_dfa(&f, &alpha).unwrap().state_count(),
                min_dfa(&e, &alpha).unwrap().state_count()
            );
            group.bench_with_input(BenchmarkId::new("formula_min_dfa", n), &f, |b, a| {
                b.iter(|| min_dfa(black_box(a), &alpha).unwrap().state_count())
            });
            group.bench_with_input(BenchmarkId::new("expression_min_dfa", n), &e, |b, a| {
                b.iter(|| min_dfa(black_box(a), &alpha).unwrap().state_count())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench, bench_formulas);
criterion_main!(benches);
