//! One module per subcommand.

pub mod compile;
pub mod dfa;
pub mod inspect;
pub mod sim;
