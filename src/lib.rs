#![warn(missing_docs)]
//! `nge`: Neural Graph Evolution for MuJoCo robots. Modules: `mjcf` (documents, graph, mutations),
//! `sim` (MuJoCo), and the command line in `cli`.

pub mod cli;
pub mod mjcf;
pub mod policy;
pub mod sim;
pub mod templates;
