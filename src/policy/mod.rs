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
pub mod precision;
pub mod train;
pub mod transformer;

pub use gnn::{GnnConfig, GraphTensors, NerveNet};

/// A tensor's values as f32. nge makes every tensor it reads an f32 (or, for [`ints`], i64) CPU
/// tensor, so a failed read is a bug in nge: it stops loudly instead of going on with an empty
/// vector (no actions, missing values).
pub fn floats(t: &tch::Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t).unwrap_or_else(|e| panic!("a tensor is not f32 on the CPU (a bug in nge): {e}"))
}

/// A tensor's values as i64 (indices); see [`floats`].
pub fn ints(t: &tch::Tensor) -> Vec<i64> {
    Vec::<i64>::try_from(t).unwrap_or_else(|e| panic!("a tensor is not i64 on the CPU (a bug in nge): {e}"))
}
pub use net::{Net, NetConfig};
pub use normalize::RunningNorm;
pub use precision::Precision;
pub use transformer::{GraphTransformer, TransformerConfig};
