//! Tasks: a world plus a reward. `fish`, `walker` and `cheetah` put a species into their bundled
//! template world; `forward` keeps the robot's own world and rewards the root's velocity along an
//! axis. Timesteps, substeps, episode lengths and rewards default to the reference
//! implementation's and can each be overridden.

use crate::mjcf::{Child, Document, Element, ElementId, ElementRef, MjcfError};
use serde::{Deserialize, Serialize};

/// The direction of progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// World x.
    X,
    /// World y.
    Y,
}

impl Axis {
    /// Index into a position vector.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
        }
    }
}

/// What is rewarded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Progress {
    /// Velocity of the root body's origin along the axis.
    RootVelocity,
    /// Velocity of the root's subtree centre of mass along the axis, clipped to ±`clip`.
    SubtreeVelocity {
        /// Clip bound (m/s).
        clip: f64,
    },
}

/// A task's settings; every field can be overridden in a config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskConfig {
    /// `fish`, `walker`, `cheetah` or `forward`.
    pub name: String,
    /// Direction of progress.
    pub axis: Axis,
    /// Simulation timestep (s); `None` keeps the model's.
    pub timestep: Option<f64>,
    /// MuJoCo steps per action.
    pub frame_skip: usize,
    /// Actions per episode (then the episode is truncated).
    pub episode_steps: usize,
    /// What is rewarded.
    pub progress: Progress,
    /// Weight of the control cost Σa².
    pub ctrl_cost: f64,
    /// Reward for every action after which the robot has not fallen (Gymnasium's healthy reward
    /// for its walkers: 1); 0 by default, so standing still earns nothing.
    #[serde(default)]
    pub alive_bonus: f64,
    /// The episode terminates when the root falls below this height (m).
    pub fall_height: Option<f64>,
    /// The episode terminates when the root's height above the floor drops below this fraction
    /// of its height in the robot's initial pose (0: never). Off without gravity or a floor.
    #[serde(default)]
    pub fall_fraction: f64,
    /// The episode terminates when the root tilts more than this many degrees away from its
    /// initial orientation's up direction (180: never). Off without gravity or a floor.
    #[serde(default = "never_tilts")]
    pub max_tilt_deg: f64,
    /// The episode terminates when a geom of the root body touches the floor: a walker whose
    /// torso is down has fallen, whatever its height (else a torso standing on its end, propped
    /// by a limb, is "healthy" and collects the alive bonus without walking).
    #[serde(default)]
    pub root_contact_falls: bool,
    /// A robot whose root still moves faster than this (m/s) after settling for a second under
    /// zero control is invalid: something launches it (a limb inside the floor, say).
    #[serde(default = "idle_speed")]
    pub max_idle_speed: f64,
    /// Half-width of the uniform noise added to qpos and qvel at reset.
    pub reset_noise: f64,
    /// The robot file already is the task's world (an exported species): it is simulated as it
    /// is, not put into the template's world again.
    #[serde(default)]
    pub own_world: bool,
}

fn never_tilts() -> f64 {
    180.0
}

fn idle_speed() -> f64 {
    0.1
}

impl TaskConfig {
    /// The default configuration of a named task.
    pub fn named(name: &str, axis: Option<Axis>) -> Result<TaskConfig, super::SimError> {
        let walk = |n: &str| TaskConfig {
            name: n.into(),
            axis: axis.unwrap_or(Axis::X),
            timestep: Some(0.0025),
            frame_skip: 10,
            episode_steps: 1000,
            progress: Progress::SubtreeVelocity { clip: 10.0 },
            ctrl_cost: 1e-3,
            alive_bonus: 0.0,
            fall_height: None,
            // A walker has fallen when its root is at half its standing height or tilts past
            // 60 degrees (gymnasium's Walker2d: z < 0.8 of 1.25, |pitch| > 1 rad).
            fall_fraction: 0.5,
            max_tilt_deg: 60.0,
            root_contact_falls: false,
            max_idle_speed: idle_speed(),
            reset_noise: 0.01,
            own_world: false,
        };
        Ok(match name {
            "fish" => TaskConfig {
                name: "fish".into(),
                axis: axis.unwrap_or(Axis::Y),
                timestep: Some(0.004),
                frame_skip: 10,
                episode_steps: 1000,
                progress: Progress::RootVelocity,
                ctrl_cost: 0.0,
                alive_bonus: 0.0,
                fall_height: None,
                fall_fraction: 0.0,
                max_tilt_deg: never_tilts(),
                root_contact_falls: false,
                max_idle_speed: 0.005,
                reset_noise: 0.01,
                own_world: false,
            },
            // A walker stands on its legs: its torso on the floor is a fall.
            "walker" => TaskConfig { root_contact_falls: true, ..walk(name) },
            // A cheetah's torso is low and level: it has failed when it flips over.
            "cheetah" => TaskConfig { fall_fraction: 0.0, max_tilt_deg: 90.0, ..walk(name) },
            "forward" => TaskConfig {
                timestep: None,
                frame_skip: 5,
                progress: Progress::RootVelocity,
                max_tilt_deg: 75.0,
                ..walk("forward")
            },
            other => {
                return Err(super::SimError::UnknownTask { name: other.to_string() });
            }
        })
    }

    /// This configuration with the keys of a TOML table replaced (e.g. `frame_skip = 4`,
    /// `episode_steps = 500`, `[progress]` ...); unknown keys are an error.
    pub fn with_overrides(self, toml_text: &str, source: &str) -> Result<TaskConfig, MjcfError> {
        let bad = |message: String| MjcfError::Invalid { pos: source.to_string(), message };
        let mut base = toml::Table::try_from(&self).map_err(|e| bad(e.to_string()))?;
        let extra: toml::Table = toml::from_str(toml_text).map_err(|e| bad(format!("task config: {e}")))?;
        for (k, v) in extra {
            if !base.contains_key(&k) && !matches!(k.as_str(), "timestep" | "fall_height") {
                return Err(bad(format!("task config: unknown key '{k}'")));
            }
            base.insert(k, v);
        }
        base.try_into().map_err(|e: toml::de::Error| bad(format!("task config: {e}")))
    }

    /// The bundled template whose world the robot goes into (none for `forward` and for a file
    /// that already is the world).
    pub fn template(&self) -> Option<&'static crate::templates::Template> {
        if self.own_world { None } else { crate::templates::get(&self.name) }
    }

    /// Simulated seconds per action, given the model's timestep.
    pub fn action_dt(&self, model_timestep: f64) -> f64 {
        self.timestep.unwrap_or(model_timestep) * self.frame_skip as f64
    }
}

/// Sections of a species that travel with its body tree into a task's world.
const CARRIED: &[&str] = &["default", "actuator", "tendon", "sensor", "contact", "equality", "keyframe", "compiler"];

/// The MJCF the task simulates: the species' body tree in the task's world (or the robot's own
/// world for `forward`), with the task's timestep.
pub fn compose(species: &Document, task: &TaskConfig) -> Result<Document, MjcfError> {
    let species = species.flattened();
    let mut doc = match task.template() {
        Some(t) => into_world(&species, &t.document()?)?,
        None => species,
    };
    if let Some(dt) = task.timestep {
        set_timestep(&mut doc, dt);
    }
    Ok(doc)
}

fn into_world(species: &Document, world: &Document) -> Result<Document, MjcfError> {
    let robot_id = root_body(species)?;
    let mut doc = world.clone();
    doc.path = species.path.clone();
    let template_root = root_body(world)?;
    let parent = doc.get(template_root).parent().map(|p| p.id()).unwrap_or(doc.root().id());
    let at = doc.get(parent).children().iter().position(|c| *c == Child::Element(template_root)).unwrap_or(0);
    doc.remove(template_root);
    keep_world_contacts(&mut doc, world, species)?;
    doc.insert(parent, at, species.extract(robot_id));
    for b in bodies_kept_beside(species, robot_id) {
        doc.append(parent, species.extract(b));
    }
    let top = doc.root().id();
    doc.retain(top, |e| !CARRIED.contains(&e.tag()));
    let wb =
        doc.root().children().iter().position(|c| matches!(c, Child::Element(e) if doc.get(*e).tag() == "worldbody"));
    let carried = species.root().elements().into_iter().filter(|e| CARRIED.contains(&e.tag()) && e.tag() != "keyframe");
    let (before, after): (Vec<_>, Vec<_>) = carried.partition(|e| matches!(e.tag(), "compiler" | "default"));
    for (at, e) in (wb.unwrap_or(0)..).zip(before) {
        doc.insert(top, at, species.extract(e.id()));
    }
    for e in after {
        doc.append(top, species.extract(e.id()));
    }
    for asset in species.sections("asset") {
        doc.insert(top, 0, species.extract(asset.id()));
    }
    Ok(doc)
}

/// MuJoCo's own values of the geom attributes a robot's `<default>` may set, for the world's
/// geoms to fall back on (those it has no value for, such as a material, only change the look).
const GEOM_BUILTINS: &[(&str, &str)] = &[
    ("contype", "1"),
    ("conaffinity", "1"),
    ("condim", "3"),
    ("group", "0"),
    ("priority", "0"),
    ("friction", "1 0.005 0.0001"),
    ("solmix", "1"),
    ("solref", "0.02 1"),
    ("solimp", "0.9 0.95 0.001 0.5 2"),
    ("margin", "0"),
    ("gap", "0"),
    ("rgba", "0.5 0.5 0.5 1"),
];

/// Pins the world's own geoms (the floor) to the template's values of every geom attribute the
/// robot's top-level `<default>` sets: the robot's defaults replace the template's in the composed
/// file, and an imported robot's default geom would otherwise become the floor's too (gymnasium's
/// Hopper sets `condim="1"`, which made the floor frictionless under it).
fn keep_world_contacts(doc: &mut Document, world: &Document, species: &Document) -> Result<(), MjcfError> {
    let ours = crate::mjcf::view::Defaults::from_doc(world)?;
    let theirs = crate::mjcf::view::Defaults::from_doc(species)?;
    let keys = theirs.set_for("main", "geom");
    let geoms: Vec<(ElementId, String)> = doc
        .sections("worldbody")
        .into_iter()
        .flat_map(|wb| wb.descendants())
        .filter(|e| e.tag() == "geom")
        .map(|e| (e.id(), e.class().to_string()))
        .collect();
    for (id, class) in geoms {
        for &key in &keys {
            if doc.get(id).attr(key).is_some() {
                continue;
            }
            let builtin = GEOM_BUILTINS.iter().find(|(k, _)| *k == key).map(|(_, v)| *v);
            if let Some(v) = ours.lookup(&class, "geom", key).or(builtin) {
                doc.set_attr(id, key, v.to_string());
            }
        }
    }
    Ok(())
}

/// The species' other top-level bodies that must come along into a task's world: those with a
/// joint (their actuators and sensors are carried) and those a carried section names.
fn bodies_kept_beside(species: &Document, robot: ElementId) -> Vec<ElementId> {
    let named: std::collections::HashSet<&str> = species
        .root()
        .elements()
        .into_iter()
        .filter(|e| CARRIED.contains(&e.tag()))
        .flat_map(|e| e.descendants())
        .flat_map(|e| e.attrs().iter().map(|(_, v)| v.as_str()))
        .collect();
    let needed = |b: &ElementRef| {
        b.descendants()
            .iter()
            .any(|e| matches!(e.tag(), "joint" | "freejoint") || e.attr("name").is_some_and(|n| named.contains(n)))
    };
    species
        .sections("worldbody")
        .into_iter()
        .flat_map(|wb| wb.elements())
        .filter(|b| b.tag() == "body" && b.id() != robot && needed(b))
        .map(|b| b.id())
        .collect()
}

/// The robot's root body.
fn root_body(doc: &Document) -> Result<ElementId, MjcfError> {
    crate::mjcf::graph::root_body(doc).ok_or_else(|| doc.invalid("no root body"))
}

fn set_timestep(doc: &mut Document, dt: f64) {
    let dt = crate::mjcf::view::fmt_num(dt);
    match doc.sections("option").first().map(|o| o.id()) {
        Some(o) => doc.set_attr(o, "timestep", dt),
        None => {
            let top = doc.root().id();
            doc.insert(top, 0, Element::new("option").with("timestep", dt));
        }
    }
}
