//! The examples of the README and of `docs/` run: every `console` block is
//! a command with the output it prints (`trycmd`; `[..]` and `...` stand
//! for timings and elided lines), so a command shown is a command that
//! works and an output shown is an output that is printed.

#[test]
fn the_readme_and_docs_examples_run() {
    // The commands are written as a user types them at the workspace root.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    std::env::set_current_dir(&root).expect("the workspace root");
    // A fresh tour every time: the examples write into target/tour.
    let _ = std::fs::remove_dir_all(root.join("target/tour"));
    trycmd::TestCases::new()
        .register_bin("rule-station", std::path::PathBuf::from(env!("CARGO_BIN_EXE_rule-station")))
        .case("README.md")
        .case("docs/*.md");
}
