//! Task -> minimal DFA, for the paper's task and generated tasks.
fn main() {}
