//! MJCF documents: an arena of elements with stable ids, each knowing its parent and its default
//! class (`doc`), read with roxmltree with file:line:col in every error and limits against hostile
//! input (`read`), `<include>` resolution, the computed view of defaults and compiler settings
//! (`view`), writing (quick-xml), one table of what MuJoCo's attributes are (`schema`: numbers,
//! references, transmissions, mirroring, strength), file references (meshes, textures) resolved as
//! MuJoCo does, the body graph (nodes name their elements by id), the design space, the four
//! mutation operators (edits by id) and mirror twins (`twin`: a limb's mirror-image sibling, kept
//! its image under a symmetric Pert-Graph).
//!
//! The module depends on neither MuJoCo nor clap nor torch (its own crate could be cut from it):
//! MuJoCo compiles what this module writes, in `sim`; the command line lives in `cli`.
//!
//! What it supports (the README's MJCF table has the details): bodies and the primitive geoms with
//! every orientation form and `fromto`; mesh, plane, hfield and SDF geoms kept but opaque to the
//! design space; hinge, slide, ball and free joints; every actuator type on joints, tendons, sites
//! and bodies; fixed and spatial tendons; nested `<default>` classes and `childclass`; `<frame>`;
//! `<include>` (inside the model's folder); several `<worldbody>` sections and top-level bodies;
//! sensors, contacts, equalities and keyframes repaired after mutations; unknown elements and
//! attributes kept as written. Refused with a hint: `<replicate>`, `<attach>`, `<composite>`,
//! `<flexcomp>` inside bodies, `coordinate="global"`, DTDs and entities.

pub mod assets;
pub mod doc;
pub mod error;
pub mod geom;
pub mod graph;
pub mod mutate;
pub mod read;
pub mod refs;
pub mod schema;
pub mod space;
pub mod twin;
pub mod validate;
pub mod view;
pub mod write;

pub use doc::{Child, Document, Element, ElementId, ElementRef, Limits, Node};
pub use error::{MjcfError, Result, SrcPos};
pub use graph::{BodyGraph, NodeKind};
pub use mutate::{Mutation, Op, Request};
pub use space::DesignSpace;
pub use view::View;
