#![warn(missing_docs)]
//! `nge`: Neural Graph Evolution for MuJoCo robots. Modules: `mjcf` (documents, graph, mutations),
//! `sim` (MuJoCo), `policy` (networks and PPO on libtorch), `evolve` (the search and its run
//! directory), and the command line in `cli`.

pub mod cli;
pub mod evolve;
pub mod mjcf;
pub mod policy;
pub mod sim;
pub mod templates;
pub mod viz;
