//! Policies on tch (libtorch): the graph transformer (the default) and the paper's NerveNet++,
//! whose weight shapes never depend on the robot's graph, so one VarStore fits every topology of a
//! task; the MLP baseline; PPO, the running normalizer, checkpoints and the policy benchmarks.

pub mod adam;
pub mod bench;
pub mod checkpoint;
pub mod flops;
pub mod gnn;
pub mod hyper;
pub mod mlp;
pub mod net;
pub mod normalize;
pub mod ppo;
pub mod train;
pub mod transformer;

pub use gnn::{GnnConfig, GraphTensors, NerveNet};
pub use net::{Net, NetConfig};
pub use normalize::RunningNorm;
pub use transformer::{GraphTransformer, TransformerConfig};
