//! One fuzz case through everything that reads a user's robot: parse (with includes), the view,
//! flatten and write back (round trip), the body graph, the inferred design space, every mutation
//! operator, MuJoCo's compiler, the VecEnv with hostile actions, the idle check and a plausible
//! mutation. Errors are expected answers; what is not an answer (a panic, a hang, a crash, XML
//! written that nge cannot read back) is a finding.

use nge::mjcf::mutate::mutate;
use nge::mjcf::{BodyGraph, DesignSpace, Document, Op, Request, View};
use nge::sim::{Species, TaskConfig, VecEnv, compile_doc, plausible};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// How far a case went: the last stage reached and how it ended there.
pub struct Outcome {
    /// e.g. `parse:Xml`, `compile:ok`.
    pub signature: String,
    /// A broken invariant (not a panic): what nge wrote it cannot read, or reads differently.
    pub violation: Option<String>,
}

impl Outcome {
    /// The stage, the error's variant and the first words of its message (no numbers, names or
    /// positions): a coarse stand-in for the code path the case took.
    fn at(stage: &str, e: impl std::fmt::Debug + std::fmt::Display) -> Outcome {
        let debug = format!("{e:?}");
        let kind = debug.split(|c: char| !c.is_alphanumeric()).next().unwrap_or("");
        let text = e.to_string();
        let message = text.rsplit(".xml:").next().unwrap_or(&text);
        let words: Vec<&str> =
            message.split_whitespace().filter(|w| w.chars().all(|c| c.is_ascii_alphabetic())).take(4).collect();
        Outcome { signature: format!("{stage}:{kind}:{}", words.join(" ")), violation: None }
    }

    fn broken(stage: &str, what: String) -> Outcome {
        Outcome { signature: format!("{stage}:violation"), violation: Some(what) }
    }
}

/// Runs the case in `file` (beside it: the include targets the snippets name).
pub fn run(file: &Path, rng: &mut ChaCha8Rng) -> Outcome {
    let doc = match Document::load(file) {
        Ok(d) => d,
        Err(e) => return Outcome::at("parse", e),
    };
    if let Err(e) = View::new(&doc) {
        return Outcome::at("view", e);
    }
    let flat = doc.flattened();
    if let Some(v) = round_trip(&flat) {
        return Outcome::broken("flatten", v);
    }
    let _ = doc.relocated(Some(&std::env::temp_dir()));
    let view = match View::new(&flat) {
        Ok(v) => v,
        Err(e) => return Outcome::broken("flatten", format!("the flattened model no longer reads: {e}")),
    };
    let graph = match BodyGraph::build(&flat, &view) {
        Ok(g) => g,
        Err(e) => return Outcome::at("graph", e),
    };
    let space = match DesignSpace::infer(&flat, &view, &graph) {
        Ok(s) => s,
        Err(e) => return Outcome::at("space", e),
    };
    let mut children = Vec::new();
    for op in [Op::AddNode, Op::AddGraph, Op::DelGraph, Op::PertGraph] {
        let req = Request { op: Some(op), mirror: Some(rng.random_bool(0.5)), keep_topology: false };
        if let Ok((child, _)) = mutate(&flat, &space, req, rng) {
            if let Some(v) = round_trip(&child) {
                return Outcome::broken("mutate", format!("{op:?}: {v}"));
            }
            children.push(child);
        }
    }
    simulate(&flat, &children, &space, rng)
}

/// What nge writes must read back, and write again to the same bytes.
fn round_trip(doc: &Document) -> Option<String> {
    let xml = doc.to_xml();
    match Document::parse_str(&xml, "written.xml") {
        Err(e) => Some(format!("nge wrote XML it cannot read: {e}")),
        Ok(again) if again.to_xml() != xml => Some("writing the written model again changes it".into()),
        Ok(again) => View::new(&again).err().map(|e| format!("the written model no longer reads: {e}")),
    }
}

fn simulate(flat: &Document, children: &[Document], space: &DesignSpace, rng: &mut ChaCha8Rng) -> Outcome {
    if let Err(e) = compile_doc(flat) {
        return Outcome::at("compile", e);
    }
    for child in children {
        let _ = compile_doc(child);
    }
    let task = TaskConfig::named("forward", None).expect("the forward task exists");
    let species = match Species::new(flat, &task) {
        Ok(s) => s,
        Err(e) => return Outcome::at("species", e),
    };
    step(&species, &task, rng);
    let idle = species.check_idle(&task).is_ok();
    let req = Request { op: None, mirror: None, keep_topology: false };
    let plausible = plausible::mutate_plausibly(flat, space, req, &task, rng).is_ok();
    Outcome { signature: format!("sim:idle={idle},plausible={plausible},children={}", children.len()), violation: None }
}

/// Steps two environments with actions that include NaN, infinities and huge values.
fn step(species: &Species, task: &TaskConfig, rng: &mut ChaCha8Rng) {
    let mut env = VecEnv::new(species, task, 2, rng.random());
    let nu = env.nu();
    for _ in 0..40 {
        let actions: Vec<f32> = (0..2 * nu).map(|_| hostile_action(rng)).collect();
        env.step(&actions);
    }
}

fn hostile_action(rng: &mut ChaCha8Rng) -> f32 {
    match rng.random_range(0..20) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => -1e30,
        _ => rng.random_range(-1.5..1.5),
    }
}
