//! One module per subcommand.

pub mod dfa;
