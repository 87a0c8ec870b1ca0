//! The bundled task templates (`mjcf_templates/<task>/`): each a world with a root body, and the
//! design space creatures of that task grow in. Built into the binary so `nge` runs anywhere.

use crate::mjcf::{DesignSpace, Document, MjcfError};
use std::path::PathBuf;

/// One bundled template.
#[derive(Debug, Clone, Copy)]
pub struct Template {
    /// Task name.
    pub name: &'static str,
    /// The world and root body, as MJCF.
    pub world: &'static str,
    /// The design space, as TOML.
    pub design: &'static str,
}

/// Every bundled template.
pub const TEMPLATES: &[Template] = &[
    Template {
        name: "fish",
        world: include_str!("../mjcf_templates/fish/world.xml"),
        design: include_str!("../mjcf_templates/fish/design.toml"),
    },
    Template {
        name: "walker",
        world: include_str!("../mjcf_templates/walker/world.xml"),
        design: include_str!("../mjcf_templates/walker/design.toml"),
    },
    Template {
        name: "cheetah",
        world: include_str!("../mjcf_templates/cheetah/world.xml"),
        design: include_str!("../mjcf_templates/cheetah/design.toml"),
    },
];

/// The names of the bundled templates.
pub fn names() -> Vec<&'static str> {
    TEMPLATES.iter().map(|t| t.name).collect()
}

/// A template by name.
pub fn get(name: &str) -> Option<&'static Template> {
    TEMPLATES.iter().find(|t| t.name == name)
}

impl Template {
    /// The template's world as a document.
    pub fn document(&self) -> Result<Document, MjcfError> {
        let mut doc = Document::parse_str(self.world, &format!("mjcf_templates/{}/world.xml", self.name))?;
        doc.path = None;
        Ok(doc)
    }

    /// The template's design space.
    pub fn space(&self) -> Result<DesignSpace, MjcfError> {
        let path = PathBuf::from(format!("mjcf_templates/{}/design.toml", self.name));
        let space: DesignSpace = toml::from_str(self.design)
            .map_err(|e| MjcfError::DesignSpace { path: path.clone(), message: e.to_string() })?;
        space.check().map_err(|message| MjcfError::DesignSpace { path, message })?;
        Ok(space)
    }
}
