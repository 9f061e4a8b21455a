//! One module per subcommand.

pub mod bench;
pub mod compile;
pub mod dfa;
pub mod flash;
pub mod inspect;
pub mod sim;
