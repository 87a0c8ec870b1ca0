//! The command line (clap derive): the only place that prints for humans. Each subcommand is a
//! small function over the library; errors become one clear line on stderr and exit code 1.

mod evolve;
mod model;
mod simulate;
mod train;
mod viz;

use clap::{Parser, Subcommand};

/// nge: Neural Graph Evolution for MuJoCo robots.
///
/// Co-evolves a robot's body and its controller. Takes any MJCF file (or grows creatures from the
/// bundled templates: fish, walker, cheetah) and writes back plain MJCF.
#[derive(Debug, Parser)]
#[command(name = "nge", version, about, long_about = None, propagate_version = true)]
#[command(
    after_help = "Examples:\n  nge evolve --task fish --generations 10 --out runs/fish\n  nge view runs/fish\n  nge export runs/fish --best -o best_fish.xml --policy-out best_fish_policy\n  nge finetune my_robot.xml --task forward --generations 10\n  nge check assets/fish.xml\n  nge mutate assets/fish.xml --op add-graph --mirror --seed 3 -o fish2.xml"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Compile a model in MuJoCo and print nbody, njnt, ngeom, nu and total mass.
    #[command(after_help = "Example:\n  nge check assets/cheetah.xml --json")]
    Check(model::CheckArgs),
    /// Print the body graph: nodes (id, kind, name, parent, attributes), edges and actuators.
    #[command(after_help = "Example:\n  nge inspect assets/fish.xml --json | jq '.nodes | length'")]
    Inspect(model::InspectArgs),
    /// Write the model as one standalone file, includes inlined.
    #[command(after_help = "Example:\n  nge flatten robot/scene.xml -o scene_flat.xml")]
    Flatten(model::FlattenArgs),
    /// Apply mutations (Add-Node, Add-Graph, Del-Graph, Pert-Graph) and write the result.
    #[command(
        after_help = "Examples:\n  nge mutate assets/fish.xml --op add-node --seed 1 -o out.xml\n  nge mutate my_robot.xml --op random --count 10 --seed 7 -o out.xml\n  nge mutate assets/walker.xml --op add-graph --mirror -o out.xml"
    )]
    Mutate(model::MutateArgs),
    /// Simulate episodes of a policy (zero, random or trained) and print returns and lengths.
    #[command(
        after_help = "Examples:\n  nge rollout assets/fish.xml --task fish --episodes 3 --json\n  nge rollout my_ant.xml --task forward --axis x --policy random"
    )]
    Rollout(simulate::RolloutArgs),
    /// Train the controller of a fixed design with PPO (NerveNet++ policy).
    #[command(after_help = "Example:\n  nge train assets/cheetah.xml --task cheetah --steps 200000 --out runs/cheetah")]
    Train(train::TrainArgs),
    /// Co-evolve bodies and controllers from random graphs of a template (NGE or a baseline).
    #[command(
        after_help = "Examples:\n  nge evolve --task fish --generations 5 --out runs/fish\n  nge evolve --task walker --method ess-sims --budget-steps 2000000\n  nge evolve --task fish --out runs/fish --resume --generations 20"
    )]
    Evolve(evolve::EvolveArgs),
    /// Evolve starting from your robot (the paper's fine-tuning): its attributes, and with
    /// --keep-topology false its limbs too.
    #[command(
        after_help = "Examples:\n  nge finetune assets/cheetah.xml --task cheetah --generations 10\n  nge finetune my_ant.xml --task forward --keep-topology false --budget-steps 1000000"
    )]
    Finetune(evolve::FinetuneArgs),
    /// Log one episode of a robot (zero, random or trained policy) as a Rerun recording.
    #[command(
        after_help = "Examples:\n  nge replay assets/cheetah.xml --task cheetah -o cheetah.rrd\n  nge replay assets/fish.xml --task fish --policy runs/fish-train --rerun-spawn"
    )]
    Replay(viz::ReplayArgs),
    /// Open the Rerun viewer on a run directory, an .rrd file, or an XML robot (replayed first).
    #[command(
        after_help = "Examples:\n  nge view runs/fish\n  nge view replay.rrd\n  nge view assets/walker.xml --task walker\n  nge view runs/fish --web --port 9090   # headless machine: open the printed URL in a browser"
    )]
    View(viz::ViewArgs),
    /// Write a species of a run as standalone MJCF (and its policy with a manifest).
    #[command(
        after_help = "Examples:\n  nge export runs/fish --best -o best_fish.xml --policy-out best_fish_policy\n  nge export runs/fish --species s00012 -o s12.xml"
    )]
    Export(viz::ExportArgs),
    /// Plot fitness against environment steps for runs (PNG).
    #[command(
        after_help = "Examples:\n  nge plot runs/fish -o fitness.png\n  nge plot runs/exp/fig2-fish-* -o fig2.png --title \"fish: NGE vs baselines\""
    )]
    Plot(viz::PlotArgs),
    /// Render a still image of a robot with MuJoCo's offscreen renderer (software OpenGL).
    #[command(
        after_help = "Examples:\n  nge render best_fish.xml --task fish -o fish.png\n  nge render assets/cheetah.xml --task cheetah --policy runs/cheetah --steps 200 -o cheetah.png"
    )]
    Render(viz::RenderArgs),
    /// Benchmarks (JSON with --json).
    #[command(subcommand)]
    Bench(simulate::BenchCommand),
    /// One species job, as the cluster executors run it on a node.
    #[command(subcommand)]
    Job(evolve::JobCommand),
}

/// Runs the command line; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    crate::sim::messages::route_to_stderr();
    // Evolution may drive a Ray driver through a pipe, whose end must stay an error it reports.
    if !matches!(cli.command, Command::Evolve(_) | Command::Finetune(_)) {
        quiet_broken_pipe();
    }
    let result = match cli.command {
        Command::Check(a) => model::check(a),
        Command::Inspect(a) => model::inspect(a),
        Command::Flatten(a) => model::flatten(a),
        Command::Mutate(a) => model::mutate(a),
        Command::Rollout(a) => simulate::run_rollout(a),
        Command::Train(a) => on_pool(0, || train::run(a)),
        Command::Evolve(a) => evolve::run_evolve(a),
        Command::Replay(a) => viz::run_replay(a),
        Command::View(a) => viz::run_view(a),
        Command::Export(a) => viz::run_export(a),
        Command::Plot(a) => viz::run_plot(a),
        Command::Render(a) => viz::run_render(a),
        Command::Finetune(a) => evolve::run_finetune(a),
        Command::Bench(simulate::BenchCommand::Sim(a)) => simulate::run_bench_sim(a),
        Command::Bench(simulate::BenchCommand::Policy(a)) => simulate::run_bench_policy(a),
        Command::Bench(simulate::BenchCommand::Train(a)) => on_pool(0, || simulate::run_bench_train(a)),
        Command::Bench(simulate::BenchCommand::Mutate(a)) => model::run_bench_mutate(a),
        // A cluster job has the one core it asked for.
        Command::Job(evolve::JobCommand::Run(a)) => on_pool(1, || evolve::run_job_file(a)),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<Usage>().is_some() { 2 } else { 1 }
        }
    }
}

/// Output piped into a reader that stops early (`nge inspect robot.xml | head -1`) ends the
/// process as it ends other command-line tools, by SIGPIPE, instead of a panic in `println!`
/// (Rust ignores SIGPIPE, so the write fails and `println!` panics).
fn quiet_broken_pipe() {
    // SAFETY: called before any thread is spawned; it resets one signal's disposition.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Runs `f` on a rayon pool of `threads` threads (0: one per core) while the calling thread waits:
/// `f`'s thread is one of the pool's, so the environments' physics it hands out runs on the
/// others while it computes the policy, with no third thread competing for the cores.
fn on_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}

/// A usage error (a bad flag value or combination): exit code 2, as clap's own.
#[derive(Debug)]
pub struct Usage(pub String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// Fails with a usage error unless `ok`.
pub fn ensure_usage(ok: bool, message: impl Into<String>) -> anyhow::Result<()> {
    if ok { Ok(()) } else { Err(Usage(message.into()).into()) }
}

/// A named task (fish, walker, cheetah, forward); another name is a usage error.
pub fn named_task(name: &str, axis: Option<crate::sim::Axis>) -> anyhow::Result<crate::sim::TaskConfig> {
    crate::sim::TaskConfig::named(name, axis)
        .map_err(|_| Usage(format!("unknown --task '{name}': expected fish, walker, cheetah or forward")).into())
}

/// Writes a file atomically (a temporary file beside it, then a rename; nothing is left behind
/// on failure), creating its folder.
pub fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    anyhow::ensure!(path.file_name().is_some(), "output path has no file name");
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    crate::evolve::rundir::write_atomic(path, bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// The design space `space` of the task template `tpl` (its own, or as a fine-tuning draws it),
/// widened where the user's robot `doc` (from `file`) lies outside it, so Pert-Graph does not clamp
/// the robot's own limbs into the template's bounds; the widened bounds are said on stderr.
pub fn template_space_holding(
    tpl: &crate::templates::Template,
    space: crate::mjcf::DesignSpace,
    doc: &crate::mjcf::Document,
    file: &std::path::Path,
) -> anyhow::Result<crate::mjcf::DesignSpace> {
    let view = crate::mjcf::View::new(doc)?;
    let graph = crate::mjcf::BodyGraph::build(doc, &view)?;
    let (space, widened) = space.holding(doc, &view, &graph)?;
    if !widened.is_empty() {
        eprintln!(
            "the {} template's design space widened to hold {}: {}",
            tpl.name,
            file.display(),
            widened.join(", ")
        );
    }
    Ok(space)
}
