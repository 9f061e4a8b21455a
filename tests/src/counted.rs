//! Property runs that count what they checked. A property that must skip
//! some cases (a construction past its bound, a search that gave up, a
//! premise that does not hold) says so by answering `Ok(false)`, and the
//! run fails when too few cases checked anything: it cannot pass by
//! skipping. Shared by `rule-tests` (`rule_tests::counted`) and
//! `rule-station`'s own tests (`#[path]`).

use std::cell::Cell;
use std::fmt::Debug;

use proptest::strategy::Strategy;
use proptest::test_runner::{Config, TestCaseError, TestError, TestRunner};

/// Runs `property` on `cases` values of `strategy` as `proptest!` does (the
/// failures recorded beside `source_file` first, a failure shrunk) and
/// returns how many cases checked something (answered `Ok(true)`).
///
/// # Panics
/// On a failing case (with the smallest input found), or when fewer than
/// `at_least` cases checked something.
pub fn counted<S>(
    source_file: &'static str,
    name: &str,
    cases: u32,
    at_least: u32,
    strategy: S,
    property: impl Fn(S::Value) -> Result<bool, TestCaseError>,
) -> u32
where
    S: Strategy,
    S::Value: Debug,
{
    let config = Config { cases, source_file: Some(source_file), ..Config::default() };
    let mut runner = TestRunner::new(config);
    let (ran, checked) = (Cell::new(0u32), Cell::new(0u32));
    let result = runner.run(&strategy, |value| {
        ran.set(ran.get() + 1);
        if property(value)? {
            checked.set(checked.get() + 1);
        }
        Ok(())
    });
    match result {
        Ok(()) => {}
        Err(TestError::Fail(why, value)) => {
            panic!("{name}: {why}\nsmallest failing input: {value:?}")
        }
        Err(TestError::Abort(why)) => panic!("{name}: aborted: {why}"),
    }
    eprintln!("{name}: {} of {} cases checked", checked.get(), ran.get());
    assert!(
        checked.get() >= at_least,
        "{name}: only {} of {} cases checked something (at least {at_least} must)",
        checked.get(),
        ran.get()
    );
    checked.get()
}
