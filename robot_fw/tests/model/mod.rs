//! The model checker of wait-and-leave: an explorer of finite models and
//! the model of a team of executors on a faulty network.

pub mod explore;
pub mod wait_and_leave;
