//! `nge`: Neural Graph Evolution for MuJoCo robots. Modules: `mjcf` (documents, graph, mutations),
//! `sim` (MuJoCo), and the command line in `cli`.

pub mod mjcf;
