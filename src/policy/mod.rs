//! Policies on tch (libtorch): the NerveNet++ graph network whose weight shapes never depend on the
//! robot's graph, so one VarStore fits every topology of a task. (PPO, the normalizer, the MLP
//! baselines and checkpoints land here with the policy issue.)

pub mod bench;
pub mod checkpoint;
pub mod gnn;
pub mod normalize;
pub mod ppo;
pub mod train;

pub use gnn::{GnnConfig, GraphTensors, NerveNet};
pub use normalize::RunningNorm;
