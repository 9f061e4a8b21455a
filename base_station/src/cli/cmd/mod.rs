//! One module per subcommand.

pub mod bench;
pub mod certs;
pub mod city;
pub mod compile;
pub mod deploy;
pub mod dfa;
pub mod docs;
pub mod flash;
pub mod generate;
pub mod inspect;
pub mod keygen;
pub mod monitor;
pub mod net;
pub mod replan;
pub mod sim;
