//! MuJoCo through mujoco-rs: compiling files and in-memory documents into models (MuJoCo's
//! messages mapped back to file:line:col), tasks and their worlds, the vectorized environment and
//! its per-node observations, when a robot has fallen, and the physical checks of a design
//! (unstable physics, a robot that moves on its own); MuJoCo's own messages routed to stderr.

pub mod compile;
pub mod health;
pub mod messages;
pub mod stability;

pub use compile::{ModelStats, SimError, compile_doc, compile_file, stats};
pub mod env;
pub mod obs;
pub mod plausible;
pub mod rollout;
pub mod task;

pub use env::{Episode, Species, VecEnv};
pub use task::{Axis, TaskConfig};
