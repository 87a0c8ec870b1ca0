#![warn(missing_docs)]
//! `nge`: Neural Graph Evolution for MuJoCo robots. Modules: `mjcf` (documents, graph, mutations),
//! `sim` (MuJoCo), `policy` (networks and PPO on libtorch), `evolve` (the search and its run
//! directory), `viz` (recordings, plots, stills), the command line in `cli`; `templates` and
//! `install` are leaves every layer may use. Each layer uses only those before it in that list.

pub mod cli;
pub mod evolve;
pub mod install;
pub mod mjcf;
pub mod policy;
pub mod sim;
pub mod templates;
pub mod viz;
