//! `check`, `inspect`, `flatten` and `mutate`: commands on one model file.

use super::write_atomic;
use crate::mjcf::{BodyGraph, DesignSpace, Document, Op, Request, View, mutate::mutate_chain};
use crate::sim;
use anyhow::{Context, Result};
use clap::Args;
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// `nge check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The MJCF file.
    pub file: PathBuf,
    /// Print one JSON object (nbody, njnt, ngeom, nu, total_mass).
    #[arg(long)]
    pub json: bool,
}

/// `nge inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MJCF file.
    pub file: PathBuf,
    /// Print JSON (nodes, edges, actuators, root_kind, root_joints).
    #[arg(long)]
    pub json: bool,
}

/// `nge flatten`.
#[derive(Debug, Args)]
pub struct FlattenArgs {
    /// The MJCF file.
    pub file: PathBuf,
    /// Where to write the standalone file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `nge mutate`.
#[derive(Debug, Args)]
pub struct MutateArgs {
    /// The MJCF file (a bundled asset, a template species or any robot).
    pub file: PathBuf,
    /// The operator: add-node, add-graph, del-graph, pert-graph, or random (the design space's mix).
    #[arg(long, default_value = "random")]
    pub op: String,
    /// Seed of the random choices (same seed, same result).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Apply a chain of this many mutations.
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Add-Graph mirrors its copy about the symmetry plane onto the source's own parent.
    #[arg(long)]
    pub mirror: bool,
    /// Design space TOML; default: the --task template's (widened where FILE lies outside it),
    /// else design.toml beside FILE, else inferred from the robot's own limbs (0.5x-2x their sizes).
    #[arg(long)]
    pub space: Option<PathBuf>,
    /// Use a bundled template's design space (fish, walker, cheetah), and judge plausibility in
    /// that task's world (default: the robot's own world).
    #[arg(long)]
    pub task: Option<String>,
    /// Skip the plausibility check (a new limb inside the floor or on another limb, a robot that
    /// moves on its own): write whatever the operator proposes.
    #[arg(long)]
    pub no_check: bool,
    /// Where to write the mutated robot.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print what was done as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Reads a model with our parser (limits, includes, numbers) before MuJoCo sees it.
fn load(path: &Path) -> Result<Document> {
    let doc = Document::load(path)?;
    View::new(&doc)?;
    Ok(doc)
}

/// `nge check FILE`.
pub fn check(a: CheckArgs) -> Result<i32> {
    load(&a.file)?;
    let model = sim::compile_file(&a.file)?;
    let s = sim::stats(&model);
    if a.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        println!("{}: ok", a.file.display());
        println!(
            "  nbody {}  njnt {}  ngeom {}  nu {}  total mass {:.4} kg",
            s.nbody, s.njnt, s.ngeom, s.nu, s.total_mass
        );
    }
    Ok(0)
}

/// `nge inspect FILE`.
pub fn inspect(a: InspectArgs) -> Result<i32> {
    let doc = load(&a.file)?.flattened();
    let view = View::new(&doc)?;
    let graph = BodyGraph::build(&doc, &view)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&graph)?);
        return Ok(0);
    }
    println!(
        "{}: {} nodes, {} edges, {} actuators, root {:?}",
        a.file.display(),
        graph.nodes.len(),
        graph.edges.len(),
        graph.actuators.len(),
        graph.root_kind
    );
    for n in &graph.nodes {
        let parent = n.parent.map_or("-".to_string(), |p| p.to_string());
        let acts: Vec<String> = graph
            .actuators
            .iter()
            .filter(|x| x.node == n.id)
            .map(|x| x.name.clone().unwrap_or(format!("#{}", x.index)))
            .collect();
        let attrs: Vec<String> = n.attributes.iter().map(|x| format!("{x:.2}")).collect();
        println!(
            "  {:>3} {:<6} {:<20} parent {:>3}  actuators [{}]  A = [{}]",
            n.id,
            format!("{:?}", n.kind).to_lowercase(),
            n.name,
            parent,
            acts.join(", "),
            attrs.join(" ")
        );
    }
    for (a, b, k) in &graph.edges {
        println!("  edge {a} - {b} {k:?}");
    }
    for h in &graph.held {
        let name = h.name.clone().unwrap_or(format!("#{}", h.index));
        println!("  held actuator {name} ({}): not on the robot; kept, its control stays 0", h.target);
    }
    Ok(0)
}

/// The folder a written file's references are relative to.
fn output_dir(output: &Path) -> &Path {
    output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// `nge flatten FILE -o OUT`.
pub fn flatten(a: FlattenArgs) -> Result<i32> {
    let doc = load(&a.file)?;
    let before = sim::stats(&sim::compile_file(&a.file)?);
    let flat = doc.relocated(Some(output_dir(&a.output)));
    write_atomic(&a.output, flat.to_xml().as_bytes())?;
    let after = sim::compile_file(&a.output)
        .map(|m| sim::stats(&m))
        .context("the flattened file does not compile (a bug in nge: please report it)")?;
    anyhow::ensure!(
        (before.nbody, before.njnt, before.ngeom, before.nu) == (after.nbody, after.njnt, after.ngeom, after.nu),
        "the flattened file compiles to another model (a bug in nge: please report it)"
    );
    println!("wrote {}", a.output.display());
    Ok(0)
}

fn parse_op(s: &str) -> Result<Option<Op>> {
    Ok(Some(match s {
        "random" => return Ok(None),
        "add-node" => Op::AddNode,
        "add-graph" => Op::AddGraph,
        "del-graph" => Op::DelGraph,
        "pert-graph" => Op::PertGraph,
        other => {
            return Err(super::Usage(format!(
                "unknown --op '{other}': expected add-node, add-graph, del-graph, pert-graph or random"
            ))
            .into());
        }
    }))
}

/// The design space for a file: --space, --task, design.toml beside it, or inferred.
fn design_space(doc: &Document, file: &Path, space: Option<&Path>, task: Option<&str>) -> Result<DesignSpace> {
    if let Some(p) = space {
        return Ok(DesignSpace::load(p)?);
    }
    if let Some(t) = task {
        let names = crate::templates::names().join(", ");
        let tpl = crate::templates::get(t).with_context(|| format!("unknown task '{t}': expected one of {names}"))?;
        return super::template_space_holding(tpl, tpl.space()?, doc, file);
    }
    let beside = file.parent().unwrap_or(Path::new(".")).join("design.toml");
    if beside.is_file() {
        return Ok(DesignSpace::load(&beside)?);
    }
    let flat = doc.flattened();
    let view = View::new(&flat)?;
    let graph = BodyGraph::build(&flat, &view)?;
    Ok(DesignSpace::infer(&flat, &view, &graph)?)
}

/// `nge mutate FILE --op OP -o OUT`.
pub fn mutate(a: MutateArgs) -> Result<i32> {
    let op = parse_op(&a.op)?;
    super::ensure_usage(!a.mirror || a.op == "add-graph", "--mirror applies to --op add-graph only")?;
    super::ensure_usage((1..=1000).contains(&a.count), "--count must be in 1..=1000")?;
    let doc = load(&a.file)?;
    let space = design_space(&doc, &a.file, a.space.as_deref(), a.task.as_deref())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    let req = Request { op, mirror: if a.mirror { Some(true) } else { None }, keep_topology: false };
    let (out, log) = if a.no_check {
        mutate_chain(&doc, &space, req, a.count, &mut rng)?
    } else {
        let task = super::named_task(a.task.as_deref().unwrap_or("forward"), None)?;
        crate::sim::plausible::mutate_chain_plausibly(&doc, &space, req, a.count, &task, &mut rng)?
    };
    sim::compile_doc(&out).context("the mutated robot does not compile (a bug in nge: please report it)")?;
    write_atomic(&a.output, out.relocated(Some(output_dir(&a.output))).to_xml().as_bytes())?;
    if a.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "output": a.output, "mutations": log }))?);
    } else {
        for m in &log {
            let extra = if m.mirrored { " (mirrored)" } else { "" };
            println!("{:?}{extra} on {}: added {:?} removed {:?}", m.op, m.target, m.added, m.removed);
        }
        println!("wrote {}", a.output.display());
    }
    Ok(0)
}

/// `nge bench mutate`.
#[derive(Debug, Args)]
pub struct BenchMutateArgs {
    /// The MJCF file.
    pub file: PathBuf,
    /// The template whose design space and world are used (fish, walker, cheetah); default: the
    /// robot's own world and the space `nge mutate` would use.
    #[arg(long)]
    pub task: Option<String>,
    /// The operator (as `nge mutate --op`).
    #[arg(long, default_value = "random")]
    pub op: String,
    /// Mutations to time, each made from the robot itself (as a generation's children are).
    #[arg(long, default_value_t = 16)]
    pub count: usize,
    /// Seed of the random choices.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// What `nge bench mutate` measured.
#[derive(Debug, serde::Serialize)]
struct MutateBench {
    /// The robot.
    file: PathBuf,
    /// One compile of the robot in its world, ms (mean over the compiles timed).
    compile_ms: f64,
    /// One plausibility-checked mutation, redraws included, ms (mean).
    mutation_ms: f64,
    /// The same without the check, ms (mean).
    unchecked_ms: f64,
    /// Mutations timed (each way).
    count: usize,
    /// Of them, how many found no plausible proposal.
    implausible: usize,
}

/// Mean wall time of `n` calls, ms.
fn mean_ms(n: usize, mut f: impl FnMut()) -> f64 {
    let t = std::time::Instant::now();
    (0..n).for_each(|_| f());
    t.elapsed().as_secs_f64() * 1e3 / n as f64
}

/// `nge bench mutate FILE`: the driver's cost per child, with and without the plausibility check.
pub fn run_bench_mutate(a: BenchMutateArgs) -> Result<i32> {
    let op = parse_op(&a.op)?;
    super::ensure_usage((1..=10_000).contains(&a.count), "--count must be in 1..=10000")?;
    let doc = load(&a.file)?.flattened();
    let space = design_space(&doc, &a.file, None, a.task.as_deref())?;
    let task = super::named_task(a.task.as_deref().unwrap_or("forward"), None)?;
    let composed = crate::sim::task::compose(&doc, &task)?;
    sim::compile_doc(&composed)?;
    let compile_ms = mean_ms(a.count.min(16), || {
        let _ = sim::compile_doc(&composed);
    });
    let req = Request { op, mirror: None, keep_topology: false };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    let mut implausible = 0;
    let mutation_ms = mean_ms(a.count, || {
        implausible +=
            usize::from(crate::sim::plausible::mutate_plausibly(&doc, &space, req, &task, &mut rng).is_err());
    });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
    let unchecked_ms = mean_ms(a.count, || {
        let _ = crate::mjcf::mutate::mutate(&doc, &space, req, &mut rng);
    });
    let b = MutateBench { file: a.file, compile_ms, mutation_ms, unchecked_ms, count: a.count, implausible };
    if a.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!("compile in the task's world: {:.1} ms", b.compile_ms);
        println!("mutation, checked by MuJoCo: {:.1} ms ({} of {} implausible)", b.mutation_ms, implausible, b.count);
        println!("mutation, unchecked: {:.2} ms", b.unchecked_ms);
    }
    Ok(0)
}
