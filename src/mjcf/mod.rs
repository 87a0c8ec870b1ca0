//! MJCF documents: reading (roxmltree, with file:line:col in every error and limits against hostile
//! input), `<include>` resolution, the computed view of defaults and compiler settings, writing
//! (quick-xml), file references (meshes, textures) resolved as MuJoCo does, the body graph, the design space and the four mutation operators. Knows nothing of
//! MuJoCo or torch: MuJoCo compiles what this module writes, in `sim`.

pub mod assets;
pub mod doc;
pub mod error;
pub mod geom;
pub mod graph;
pub mod mutate;
pub mod refs;
pub mod space;
pub mod validate;
pub mod view;
pub mod write;

pub use doc::{Document, Element, Limits, Node};
pub use error::{MjcfError, Result, SrcPos};
pub use graph::{BodyGraph, NodeKind};
pub use mutate::{Mutation, Op, Request};
pub use space::DesignSpace;
pub use view::View;
