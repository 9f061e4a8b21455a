//! The `rule-station dfa` command, end to end: output forms and every input
//! error of the task language.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rule-station"));
    c.arg("dfa");
    c
}

fn example(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rule_city").join(file)
}

/// A scratch directory with the paper's mission and `task` as `task.re`.
fn scratch(name: &str, task: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rule-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(example("mission.toml"), dir.join("mission.toml")).unwrap();
    std::fs::write(dir.join("task.re"), task).unwrap();
    dir.join("task.re")
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    bin().args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[derive(serde::Deserialize)]
struct DfaJson {
    alphabet: Vec<String>,
    states: usize,
    initial: usize,
    accepting: Vec<usize>,
    transitions: Vec<(usize, String, usize)>,
}

impl DfaJson {
    fn accepts(&self, word: &str) -> bool {
        let mut q = self.initial;
        for s in word.split_whitespace() {
            match self.transitions.iter().find(|(f, l, _)| *f == q && l == s) {
                Some(&(_, _, t)) => q = t,
                None => return false,
            }
        }
        self.accepting.contains(&q)
    }
}

#[test]
fn json_of_the_paper_task() {
    let task = example("task.re");
    let o = run(&[task.as_os_str(), "--json".as_ref()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d: DfaJson = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(d.alphabet, ["L1", "L2", "L3", "L4", "L5", "H1", "H2"]);
    assert_eq!(d.initial, 0);
    assert!(d.transitions.iter().all(|&(f, _, t)| f < d.states && t < d.states));
    assert!(d.accepting.iter().all(|&q| q < d.states));
    for w in ["L4 L5", "H1 L1 L2 H2 L1 L3", "H1 L2 L1 H2 L3 L1"] {
        assert!(d.accepts(w), "{w}");
    }
    for w in ["", "L5 L4", "H1 L1 H2 L1 L3", "L4 L5 L4"] {
        assert!(!d.accepts(w), "{w}");
    }
    // Minimal: 10 live states (the dead state is not listed).
    assert_eq!(d.states, 10);
}

#[test]
fn text_and_dot_forms() {
    let task = example("task.re");
    let o = run(&[task.as_os_str()]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("10 states"), "{text}");
    assert!(text.contains("0 --L4--> 1"), "{text}");
    let o = run(&[task.as_os_str(), "--dot".as_ref()]);
    let dot = String::from_utf8(o.stdout).unwrap();
    assert!(dot.starts_with("digraph"), "{dot}");
    assert!(dot.contains("[label=\"H1\"]"), "{dot}");
    assert!(dot.contains("doublecircle"), "{dot}");
    let o = run(&[task.as_os_str(), "--dot".as_ref(), "--json".as_ref()]);
    assert_eq!(o.status.code(), Some(2), "--dot and --json conflict");
}

/// Runs `dfa` on a task and returns its stderr, asserting exit code 2.
fn bad_task(name: &str, task: &[u8]) -> String {
    let path = scratch(name, task);
    let o = run(&[path.as_os_str()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    stderr(&o)
}

#[test]
fn unknown_name_is_located_with_a_caret() {
    let e = bad_task("unknown", b"L1\n  L2 L9");
    assert!(e.contains("task.re:2:6: unknown request `L9`"), "{e}");
    assert!(e.contains("2 |   L2 L9"), "{e}");
    assert!(e.contains("     ^^"), "{e}");
    assert!(e.contains("did you mean `L1`?") || e.contains("did you mean"), "{e}");
}

#[test]
fn unbalanced_parentheses() {
    let e = bad_task("close", b"L1 L2)");
    assert!(e.contains("task.re:1:6: unbalanced `)`"), "{e}");
    assert!(e.contains('^'), "{e}");
    let e = bad_task("open", b"H1 (L1 + L2\n");
    assert!(e.contains("task.re:1:4: unclosed `(`"), "{e}");
}

#[test]
fn empty_operands() {
    let e = bad_task("after", b"L1 + ");
    assert!(e.contains("task.re:1:4: missing operand after `+`"), "{e}");
    let e = bad_task("before", b"(& L1)");
    assert!(e.contains("task.re:1:2: missing operand before `&`"), "{e}");
    let e = bad_task("star", b"* L1");
    assert!(e.contains("task.re:1:1: nothing to repeat before `*`"), "{e}");
}

#[test]
fn empty_and_binary_files() {
    let e = bad_task("empty", b"");
    assert!(e.contains("task.re:1:1: the file is empty"), "{e}");
    let e = bad_task("comments", b"# only a comment\n\n");
    assert!(e.contains("task.re:1:1: the task is empty"), "{e}");
    let e = bad_task("binary", b"L1 L2\n\x7fELF\x00\x01");
    assert!(e.contains("task.re:2:5: binary file"), "{e}");
    assert!(e.contains("2 | \u{7f}ELF\u{fffd}"), "the line is shown: {e}");
    assert!(e.contains("    ^"), "a caret under the NUL byte: {e}");
    let e = bad_task("latin1", b"L1 \xe9");
    assert!(e.contains("task.re:1:4: not UTF-8"), "{e}");
}

#[test]
fn missing_files_and_bad_missions() {
    let o = run(&["/nonexistent/task.re".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    // The missing task is named, not the mission beside it.
    assert!(stderr(&o).contains("/nonexistent/task.re: cannot read the file"), "{}", stderr(&o));
    // A task without a mission beside it: the path looked for and the flag.
    let lonely = std::env::temp_dir().join(format!("rule-lonely-{}", std::process::id()));
    std::fs::create_dir_all(&lonely).unwrap();
    std::fs::write(lonely.join("task.re"), "L1").unwrap();
    let o = run(&[lonely.join("task.re").as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("mission.toml: no mission file beside the task") && e.contains("--mission"),
        "{e}"
    );
    // A folder given as the task is named as such.
    let o = run(&[lonely.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("is a folder, not a task file") && e.contains("did you mean"), "{e}");
    std::fs::remove_dir_all(&lonely).unwrap();
    let path = scratch("badmission", b"L1");
    std::fs::write(path.with_file_name("mission.toml"), "[requests]\nL1 = \"P1\"\nL1 = \"P2\"\n")
        .unwrap();
    let o = run(&[path.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("mission.toml:3:1: invalid TOML"), "{}", stderr(&o));
}

#[test]
fn ten_thousand_parentheses() {
    let depth = 10_000;
    let task = format!("{}L1 L2{}", "(".repeat(depth), ")".repeat(depth));
    let path = scratch("deep", task.as_bytes());
    let o = run(&[path.as_os_str(), "--json".as_ref()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d: DfaJson = serde_json::from_slice(&o.stdout).unwrap();
    assert!(d.accepts("L1 L2"));
    assert_eq!(d.states, 3);
    // Unbalanced at that depth is an error, not a crash.
    let task = format!("{}L1", "(".repeat(depth));
    let e = bad_task("deep-open", task.as_bytes());
    assert!(e.contains("task.re:1:1: unclosed `(`"), "{e}");
}
