//! MuJoCo through mujoco-rs: compiling files and in-memory documents into models, with MuJoCo's
//! messages mapped back to file:line:col. (Tasks, vectorized environments and observations land
//! here with the simulation issue.)

pub mod compile;
pub mod stability;

pub use compile::{ModelStats, SimError, compile_doc, compile_file, stats};
pub mod env;
pub mod obs;
pub mod rollout;
pub mod task;

pub use env::{Episode, Species, VecEnv};
pub use task::{Axis, TaskConfig};
