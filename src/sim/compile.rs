//! Compiling MJCF with MuJoCo: from a file (MuJoCo reads includes and assets itself) or from a
//! [`Document`] (written to XML with asset folders made absolute, so meshes still resolve).

use crate::mjcf::{Document, MjcfError};
use mujoco_rs::prelude::*;
use serde::Serialize;
use std::path::Path;

/// Errors of the `sim` module.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// MuJoCo refused the model.
    #[error("{pos}: MuJoCo: {message}")]
    Compile {
        /// file:line:col (or the file alone when MuJoCo gives no line).
        pos: String,
        /// MuJoCo's message.
        message: String,
    },
    /// The document itself is invalid.
    #[error(transparent)]
    Mjcf(#[from] MjcfError),
    /// The physics blew up under zero control.
    #[error("after {steps} steps ({seconds:.3} s) under zero control: {reason}")]
    Unstable {
        /// Steps taken before it happened.
        steps: usize,
        /// Simulated seconds.
        seconds: f64,
        /// MuJoCo's warning or the runaway quantity.
        reason: String,
    },
    /// The robot keeps moving under zero control after settling (something launches it).
    #[error(
        "it moves on its own: after {settle} s under zero control its root still moves at {speed:.3} m/s \
         horizontally (the task allows {allowed} m/s)"
    )]
    MovesOnItsOwn {
        /// Settling time, s.
        settle: f64,
        /// Measured horizontal speed, m/s.
        speed: f64,
        /// The task's limit, m/s.
        allowed: f64,
    },
    /// The model's timestep is too small to simulate a few seconds in reasonable time.
    #[error(
        "the timestep {timestep:e} s needs more than {max} steps to simulate {seconds} s: use a timestep of \
         at least {min:e} s (MuJoCo's default is 0.002)",
        max = super::stability::MAX_IDLE_STEPS,
        min = seconds / super::stability::MAX_IDLE_STEPS as f64
    )]
    TimestepTooSmall {
        /// The model's timestep, s.
        timestep: f64,
        /// Simulated seconds asked for.
        seconds: f64,
    },
    /// No task of this name.
    #[error("unknown task '{name}': expected fish, walker, cheetah or forward")]
    UnknownTask {
        /// The name asked for.
        name: String,
    },
    /// No proposal of a mutation was physically plausible.
    #[error("no plausible mutation in {tries} proposals; the last: {last}")]
    Implausible {
        /// Proposals tried.
        tries: usize,
        /// What the last proposal ran into.
        last: String,
    },
}

/// The numbers `nge check` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelStats {
    /// Bodies, the world included.
    pub nbody: usize,
    /// Joints.
    pub njnt: usize,
    /// Geoms.
    pub ngeom: usize,
    /// Actuators (controls).
    pub nu: usize,
    /// Total mass, kg.
    pub total_mass: f64,
}

/// The statistics of a compiled model.
pub fn stats(m: &MjModel) -> ModelStats {
    ModelStats {
        nbody: m.nbody() as usize,
        njnt: m.njnt() as usize,
        ngeom: m.ngeom() as usize,
        nu: m.nu() as usize,
        total_mass: m.totalmass(),
    }
}

/// Compiles a model file.
pub fn compile_file(path: &Path) -> Result<MjModel, SimError> {
    let fail = |message: String| SimError::Compile { pos: locate(path, &message), message: tidy(&message) };
    if path.to_str().is_none_or(|s| s.contains('\0')) {
        return Err(fail("the path is not valid UTF-8".into()));
    }
    MjModel::from_xml(path).map_err(|e| fail(error_text(e)))
}

/// The `<size>` attributes that set the size of MuJoCo's arena (memory, and the older ways).
const ARENA_SIZES: &[&str] = &["memory", "nstack", "njmax", "nconmax"];

/// Compiles an in-memory document (includes must be flattened; asset paths resolve against the
/// document's own folder). A model whose `<size>` gives MuJoCo less arena than MuJoCo's own
/// default for it is compiled with the default instead: an arena that overflows ends the whole
/// process (MuJoCo's fatal "mj_stackAlloc: out of memory"), not just this robot's episode. The
/// document itself keeps what its author wrote.
pub fn compile_doc(doc: &Document) -> Result<MjModel, SimError> {
    let model = compile_as_written(doc)?;
    let sized: Vec<_> = doc
        .root()
        .descendants()
        .into_iter()
        .filter(|e| e.tag() == "size" && ARENA_SIZES.iter().any(|a| e.attr(a).is_some()))
        .map(|e| e.id())
        .collect();
    if sized.is_empty() {
        return Ok(model);
    }
    let mut default = doc.clone();
    for id in sized {
        for a in ARENA_SIZES {
            default.remove_attr(id, a);
        }
    }
    match compile_as_written(&default) {
        Ok(d) if d.narena() > model.narena() => Ok(d),
        _ => Ok(model),
    }
}

fn compile_as_written(doc: &Document) -> Result<MjModel, SimError> {
    let mut written = doc.relocated(None);
    shrink_builtin_textures(&mut written);
    let xml = written.to_xml();
    MjModel::from_xml_string(&xml).map_err(|e| {
        let message = error_text(e);
        let pos = number_after(&message, "line ").and_then(|l| origin_of_line(&written, &xml, l));
        let pos = pos.unwrap_or_else(|| doc.path.as_ref().map_or("<generated>".into(), |p| p.display().to_string()));
        SimError::Compile { pos, message: tidy(&message) }
    })
}

/// The side, in pixels, of a procedural texture in the models nge compiles.
const TEXTURE_PIXELS: u32 = 8;

/// Shrinks every procedural (`builtin`) texture to [`TEXTURE_PIXELS`] a side. Nothing nge simulates,
/// checks or logs looks at a texture, and drawing them dominated a compile: dm_control's 800-pixel
/// skybox with random dots took 90% of the time of a mutation's plausibility check (0.6 s of
/// 0.7). Files the user renders (`nge export`, `nge render`) keep the author's textures.
fn shrink_builtin_textures(doc: &mut Document) {
    let procedural: Vec<_> = doc
        .root()
        .descendants()
        .into_iter()
        .filter(|e| e.tag() == "texture" && e.attr("builtin").is_some_and(|b| b != "none"))
        .map(|e| e.id())
        .collect();
    for id in procedural {
        for side in ["width", "height"] {
            let written = doc.get(id).attr(side).and_then(|v| v.trim().parse::<u32>().ok());
            if written.is_none_or(|w| w > TEXTURE_PIXELS) {
                doc.set_attr(id, side, TEXTURE_PIXELS.to_string());
            }
        }
    }
}

/// Maps a line of the XML we wrote back to the source position of the element written there.
fn origin_of_line(written: &Document, xml: &str, line: u32) -> Option<String> {
    let reparsed = Document::parse_str(xml, "<generated>").ok()?;
    let order = reparsed.root().descendants();
    let idx = order.iter().position(|e| e.pos().is_some_and(|p| p.line == line))?;
    let original = written.root().descendants();
    original.get(idx).and_then(|e| e.pos()).map(ToString::to_string)
}

fn error_text(e: mujoco_rs::error::MjModelError) -> String {
    match e {
        mujoco_rs::error::MjModelError::LoadFailed(m) => m,
        other => format!("{other:?}"),
    }
}

fn tidy(message: &str) -> String {
    message.trim().replace('\n', "; ")
}

/// `file:line:col` for a MuJoCo message that names a line (the column comes from our own parse
/// of the same line when there is one).
fn locate(path: &Path, message: &str) -> String {
    let Some(line) = number_after(message, "line ") else { return format!("{}", path.display()) };
    let col = column_in_file(path, line).unwrap_or(1);
    format!("{}:{line}:{col}", path.display())
}

fn number_after(text: &str, key: &str) -> Option<u32> {
    let at = text.rfind(key)? + key.len();
    let digits: String = text[at..].chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// The column of the first `<` on a line of a file.
fn column_in_file(path: &Path, line: u32) -> Option<u32> {
    let text = std::fs::read_to_string(path).ok()?;
    let l = text.lines().nth(line.checked_sub(1)? as usize)?;
    l.find('<').map(|c| c as u32 + 1)
}
