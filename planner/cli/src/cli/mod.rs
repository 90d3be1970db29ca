//! The `prophet` command line: subcommands print JSON on stdout (for people, scripts and tests),
//! and exit 0 on success, 1 when there is no answer (no IK solution, no plan, unsafe), 2 on bad
//! input, with `{"error": {"kind": ..., "message": ...}}` on stdout for 1 and 2.

pub mod bench;
pub mod check;
pub mod client;
pub mod common;
pub mod experiment;
pub mod fk;
pub mod ik;
pub mod plan;
pub mod policy;
pub mod scenes;
pub mod serve;
pub mod train;
