//! `replay` (one rollout as a Rerun recording), `view` (the Rerun viewer on a run, a recording or
//! a robot) and `export` (a standalone MJCF and the policy with a manifest, for other MuJoCo users).

use super::simulate::RobotTask;
use crate::evolve::{GenerationRecord, RunDir, SpeciesRecord};
use crate::mjcf::Document;
use crate::policy::checkpoint::POLICY_FILE;
use crate::policy::{GraphTensors, checkpoint, train::Trainer};
use crate::sim::{Species, TaskConfig, VecEnv};
use crate::viz::{self, Sink};
use anyhow::{Context, Result, anyhow};
use clap::Args;
use std::path::{Path, PathBuf};

/// `nge replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// The policy: zero, random, or a folder written by `nge train` (its mean action).
    #[arg(long, default_value = "zero")]
    pub policy: String,
    /// The recording to write.
    #[arg(short = 'o', long, default_value = "replay.rrd")]
    pub output: PathBuf,
    /// Stream to a new viewer instead of writing a file.
    #[arg(long)]
    pub rerun_spawn: bool,
    /// Stream to a running viewer (`rerun+http://HOST:PORT/proxy`) instead of writing a file.
    #[arg(long)]
    pub rerun_connect: Option<String>,
    /// Seed of the reset noise (and of the random policy).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The recording's destination from the command line.
pub fn sink(file: &Path, spawn: bool, connect: &Option<String>) -> Sink {
    match (spawn, connect) {
        (_, Some(url)) => Sink::Connect(url.clone()),
        (true, None) => Sink::Spawn(viz::viewer()),
        _ => Sink::File(file.to_path_buf()),
    }
}

/// Actions for the current observations of a VecEnv.
pub type Actor = Box<dyn FnMut(&VecEnv) -> Vec<f32>>;

/// An action function for a policy name (zero, random, or a trained policy folder).
pub fn actor(policy: &str, species: &Species, seed: u64) -> Result<Actor> {
    let nu = species.graph.actuators.len();
    match policy {
        "zero" => Ok(Box::new(move |_| vec![0.0; nu])),
        "random" => {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            Ok(Box::new(move |_| (0..nu).map(|_| rng.random_range(-1.0..=1.0)).collect()))
        }
        dir => {
            let (trainer, _) = checkpoint::load(Path::new(dir))
                .with_context(|| format!("--policy '{dir}' is neither zero, random nor a trained policy folder"))?;
            trained_actor(trainer, species)
        }
    }
}

fn trained_actor(mut trainer: Trainer, species: &Species) -> Result<Actor> {
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    anyhow::ensure!(trainer.net.fits(&g), "the policy was trained on a robot of another shape");
    let mut h = trainer.net.zero_state(&g, 1);
    // The weights do not change during a replay: what the network derives from them, once.
    let plan = tch::no_grad(|| trainer.net.plan(&g));
    Ok(Box::new(move |env| {
        let (a, h2) = trainer.act(&g, Some(&plan), env, &h, false);
        h = h2;
        a
    }))
}

/// `nge replay FILE --task T`.
pub fn run_replay(a: ReplayArgs) -> Result<i32> {
    let (species, task) = a.robot.load()?;
    let mut act = actor(&a.policy, &species, a.seed)?;
    if let Some(d) = a.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let rec =
        viz::open("nge", &sink(&a.output, a.rerun_spawn, &a.rerun_connect), Some(viz::replay_blueprint("creature")))?;
    let ret = viz::log_replay(&rec, "creature", &species, &task, a.seed, &mut *act)?;
    rec.flush_blocking().map_err(|e| anyhow!("{e}"))?;
    if a.rerun_spawn || a.rerun_connect.is_some() {
        println!("streamed one episode (return {ret:.2})");
    } else {
        println!("wrote {} (one episode, return {ret:.2})", a.output.display());
    }
    Ok(0)
}

/// `nge view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// A run directory (its run.rrd), a recording (.rrd) or a robot (.xml: replayed first).
    pub target: PathBuf,
    /// For an XML robot: the task.
    #[arg(long, default_value = "forward")]
    pub task: String,
    /// For an XML robot: zero, random or a trained policy folder.
    #[arg(long, default_value = "zero")]
    pub policy: String,
    /// Serve the recording with Rerun's web viewer instead of opening a window (for machines
    /// without a display): prints the URL to open in a browser; Ctrl-C stops the server.
    #[arg(long)]
    pub web: bool,
    /// With --web: the web viewer's HTTP port; the recording is served over gRPC on the next one.
    #[arg(long, default_value_t = 9090, requires = "web")]
    pub port: u16,
}

/// `nge view RUN_DIR|FILE.rrd|FILE.xml`.
pub fn run_view(a: ViewArgs) -> Result<i32> {
    let rrd = if a.target.is_dir() {
        let p = a.target.join("run.rrd");
        anyhow::ensure!(p.is_file(), "{} has no run.rrd", a.target.display());
        p
    } else if a.target.extension().is_some_and(|e| e == "rrd") {
        a.target.clone()
    } else {
        let out = std::env::temp_dir().join(format!("nge-view-{}.rrd", std::process::id()));
        let robot = RobotTask { file: a.target.clone(), task: Some(a.task.clone()), axis: None, task_config: None };
        run_replay(ReplayArgs {
            robot,
            policy: a.policy.clone(),
            output: out.clone(),
            rerun_spawn: false,
            rerun_connect: None,
            seed: 0,
        })?;
        out
    };
    let exe = viz::viewer().context("no Rerun viewer found: run scripts/setup.sh, or set NGE_RERUN")?;
    let mut cmd = std::process::Command::new(&exe);
    if a.web {
        let grpc = a.port.checked_add(1).context("--port must be below 65535")?;
        cmd.arg("--serve-web").arg(&rrd).args(["--web-viewer-port", &a.port.to_string(), "--port", &grpc.to_string()]);
        println!("open {} in a browser", web_url(a.port, grpc));
        println!(
            "(from another machine: ssh -L {0}:localhost:{0} -L {1}:localhost:{1} this-host; Ctrl-C stops)",
            a.port, grpc
        );
    } else {
        let display = ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()));
        anyhow::ensure!(
            display || std::env::var_os("NGE_RERUN").is_some(),
            "no display to open the viewer's window on (DISPLAY and WAYLAND_DISPLAY are unset): \
             use `nge view {} --web` and open the printed URL in a browser",
            a.target.display()
        );
        cmd.arg(&rrd);
    }
    let status = cmd.status().with_context(|| format!("cannot start {exe}"))?;
    Ok(if status.success() { 0 } else { 1 })
}

/// The address a browser opens for the web viewer on `port` reading the recording served on `grpc`.
pub fn web_url(port: u16, grpc: u16) -> String {
    format!("http://localhost:{port}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy")
}

/// `nge export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The run directory.
    pub run: PathBuf,
    /// Export the best species of the run (the default): the design of the final training when
    /// the run has finished one, else the species with the best training fitness.
    #[arg(long, conflicts_with = "species")]
    pub best: bool,
    /// Export this species (its latest evaluation).
    #[arg(long)]
    pub species: Option<String>,
    /// The MJCF to write (standalone: the species in the task's world).
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Also write the policy here: policy.safetensors, stats.json and manifest.json.
    #[arg(long)]
    pub policy_out: Option<PathBuf>,
}

/// The chosen species and the generation of its evaluation.
fn choose(history: &[GenerationRecord], id: Option<&str>) -> Result<SpeciesRecord> {
    let mut all = history.iter().flat_map(|r| &r.species);
    let pick = match id {
        Some(id) => all.rfind(|s| s.id == id).cloned(),
        None => all
            .filter(|s| s.fitness.is_some())
            .max_by(|a, b| a.fitness.partial_cmp(&b.fitness).unwrap_or(std::cmp::Ordering::Equal))
            .cloned(),
    };
    pick.with_context(|| match id {
        Some(id) => format!("no species '{id}' in the run"),
        None => "the run has no valid species yet".to_string(),
    })
}

/// `s`, or its latest evaluation whose policy is still on disk when a run that keeps only each
/// generation's best policies (`--keep-policies best`) has removed `s`'s.
fn with_policy(dir: &RunDir, history: &[GenerationRecord], s: SpeciesRecord) -> SpeciesRecord {
    let has_policy = |r: &SpeciesRecord| dir.generation(r.generation).join(&r.id).join(POLICY_FILE).is_file();
    if has_policy(&s) {
        return s;
    }
    let earlier =
        history.iter().rev().flat_map(|r| &r.species).find(|r| r.id == s.id && r.fitness.is_some() && has_policy(r));
    earlier.cloned().unwrap_or(s)
}

/// The run's complete generations.
pub fn history(dir: &RunDir) -> Result<Vec<GenerationRecord>> {
    Ok(dir.complete_generations().into_iter().map(|g| dir.read_generation(g)).collect::<Result<_, _>>()?)
}

/// `nge export RUN_DIR -o OUT.xml`.
pub fn run_export(a: ExportArgs) -> Result<i32> {
    let dir = RunDir::new(&a.run);
    let cfg = dir.read_config().context("not a run directory")?;
    let history = history(&dir)?;
    let mut s = choose(&history, a.species.as_deref())?;
    if a.policy_out.is_some() {
        s = with_policy(&dir, &history, s);
    }
    let mut sdir = dir.generation(s.generation).join(&s.id);
    let mut what = format!("{} of generation {}", s.id, s.generation);
    let mut fitness = s.fitness;
    // The best design after its final training, unless a species was asked for.
    if let Some(f) = crate::evolve::finish::read_final(&dir).filter(|f| a.species.is_none() && f.complete()) {
        sdir = crate::evolve::finish::final_dir(&dir);
        what = format!("{} of generation {} after {} steps of final training", f.id, f.generation, f.steps);
        fitness = f.fitness;
    }
    let doc = Document::load(&sdir.join("species.xml"))?;
    let composed = crate::sim::task::compose(&doc, &cfg.task)?;
    // The robot's mesh and texture files go into `<stem>_assets/` beside the output.
    let mut composed = composed.bundled(&a.output)?;
    composed.path = Some(a.output.clone());
    crate::sim::compile_doc(&composed)
        .context("the exported robot does not compile (a bug in nge: please report it)")?;
    super::write_atomic(&a.output, composed.to_xml().as_bytes())?;
    let fitness = fitness.map_or("invalid".to_string(), |f| format!("{f:.3}"));
    println!("wrote {} ({what}, fitness {fitness})", a.output.display());
    if let Some(out) = &a.policy_out {
        anyhow::ensure!(
            sdir.join(POLICY_FILE).is_file(),
            "{what} has no trained policy on disk (an invalid species, or a run with --keep-policies best, which keeps \
             each generation's best and the last generation's policies)"
        );
        export_policy(&sdir, out, &doc, &cfg.task)?;
        println!("wrote the policy and its manifest to {}", out.display());
    }
    Ok(0)
}

/// Writes the policy files and `manifest.json` (schema `nge-policy-2`, in the README): the graph
/// (nodes with their MuJoCo ids and attributes, edges, which node's output slot drives which
/// actuator), how each node's observation is read from MuJoCo, the normalizer, the task (reward,
/// fall rule, steps), and, for the networks that are a plain MLP on a fixed graph (hyper, mlp),
/// that MLP's weights in `policy_mlp.safetensors`, which `python/nge_policy.py` runs.
fn export_policy(sdir: &Path, out: &Path, doc: &Document, task: &TaskConfig) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    for f in [POLICY_FILE, "stats.json"] {
        std::fs::copy(sdir.join(f), out.join(f)).with_context(|| format!("cannot copy {f}"))?;
    }
    let species = Species::new(doc, task)?;
    let (trainer, stats) = checkpoint::load(sdir).map_err(|e| anyhow!("{e}"))?;
    let g = crate::policy::GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mlp = trainer.net.as_mlp(&trainer.vs, &g);
    if let Some(m) = &mlp {
        let (layers, log_std) = (&m.layers, &m.log_std);
        let mut named: Vec<(String, tch::Tensor)> = Vec::new();
        for (i, (w, b)) in layers.iter().enumerate() {
            named.push((format!("policy.{i}.weight"), w.contiguous()));
            named.push((format!("policy.{i}.bias"), b.contiguous()));
        }
        named.push(("log_std".into(), log_std.contiguous()));
        let path = out.join("policy_mlp.safetensors");
        tch::Tensor::write_safetensors(&named, &path).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let manifest = manifest(&species, &stats, task, mlp.as_ref().map(|m| m.layers.len()));
    std::fs::write(out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?)?;
    Ok(())
}

/// `manifest.json` of an exported policy; `mlp_layers` is the MLP's layer count when
/// `policy_mlp.safetensors` is written.
fn manifest(
    species: &Species,
    stats: &checkpoint::Stats,
    task: &TaskConfig,
    mlp_layers: Option<usize>,
) -> serde_json::Value {
    use crate::mjcf::graph::NodeKind;
    let graph = &species.graph;
    let layout = &species.layout;
    let order: Vec<usize> = crate::policy::gnn::KINDS
        .iter()
        .flat_map(|&k| graph.nodes.iter().filter(move |n| n.kind == k).map(|n| n.id))
        .collect();
    let index_of = |id: usize| order.iter().position(|&x| x == id);
    let nodes = manifest_nodes(species, &order);
    let edges: Vec<[usize; 2]> =
        graph.edges.iter().filter_map(|&(a, b, _)| Some([index_of(a)?, index_of(b)?])).collect();
    let mut used = vec![0usize; graph.nodes.len()];
    let actuators: Vec<serde_json::Value> = graph
        .actuators
        .iter()
        .map(|a| {
            let slot = used[a.node];
            used[a.node] += 1;
            serde_json::json!({"index": a.index, "name": a.name, "tag": a.tag, "node": index_of(a.node), "slot": slot})
        })
        .collect();
    let geom_body_node: Vec<Option<usize>> =
        layout.geom_node.iter().map(|b| b.and_then(|bi| index_of(graph.of_kind(NodeKind::Body)[bi]))).collect();
    serde_json::json!({
        "format": "nge-policy-2",
        "nge_version": env!("CARGO_PKG_VERSION"),
        "network": stats.net,
        "mlp": mlp_layers.map(|layers| serde_json::json!({
            "file": "policy_mlp.safetensors",
            "layers": layers,
            "tensors": "policy.<i>.weight [in, out], policy.<i>.bias [out], log_std [actuators]",
            "activation": "tanh after every layer but the last",
            "input": "for each node in node order: its normalized features",
            "output": "the Gaussian mean of each actuator, in actuator (document) order",
        })),
        "node_order": nodes,
        "edges": edges,
        "actuators": actuators,
        "observation": {
            "when": "after the action's mj_step calls (and after mj_forward at reset)",
            "root_body": layout.root_body,
            "root": {"features": crate::sim::obs::ROOT_OBS, "layout": "xpos[root].z; xquat[root] (w x y z); linear velocity (3) and angular velocity (3) of the root body from mj_objectVelocity(mjOBJ_BODY, root, local = 0): world axes, at the body's frame origin"},
            "body": {"features": crate::sim::obs::BODY_OBS, "layout": "xpos[body] - xpos[root] (world axes); linear velocity (3), angular velocity (3) from mj_objectVelocity as for the root; contact: 1.0 when any active contact (d.contact[i] for i < d.ncon) involves a geom of this body, else 0.0"},
            "joint": {"features": crate::sim::obs::JOINT_OBS, "layout": "hinge: sin q, cos q, qvel, (q - range_center) / range_half_width (0 when unlimited); slide: q, 1, qvel, as hinge; ball: the 4 quaternion entries of qpos; q = qpos[qpos_address], qvel = qvel[dof_address]"},
            "tendon": {"features": crate::sim::obs::TENDON_OBS, "layout": "ten_length[id], ten_velocity[id]"},
            "geom_body_node": geom_body_node,
            "normalizer": stats.norms,
            "normalize": "per kind and feature j: x' = clip((x - mean[j]) / sqrt(max(var[j], var_floor)), -clip, clip) in float64, then float32",
        },
        "action": "ctrl = the mean, clipped to ctrlrange where ctrllimited (non-finite: 0); held for frame_skip mj_step calls",
        "task": task,
        "task_derived": task_derived(species, task),
    })
}

/// The manifest's nodes in the policy's node order, each joint with its addresses and range.
fn manifest_nodes(species: &Species, order: &[usize]) -> Vec<serde_json::Value> {
    use crate::mjcf::graph::NodeKind;
    let mut joints = species.layout.joints.iter();
    order
        .iter()
        .enumerate()
        .map(|(i, &id)| {
            let n = &species.graph.nodes[id];
            let mut v = serde_json::json!({"index": i, "kind": n.kind, "name": n.name, "mujoco_id": n.mj_id,
                "attributes": n.attributes});
            // The layout lists the joints in the graph's joint order, as `order` visits them.
            if let Some(j) = (n.kind == NodeKind::Joint).then(|| joints.next()).flatten() {
                v["qpos_address"] = j.qpos.into();
                v["dof_address"] = j.dof.into();
                v["joint_type"] = format!("{:?}", j.kind).to_lowercase().into();
                v["range_center"] = j.range.0.into();
                v["range_half_width"] = j.range.1.into();
            }
            v
        })
        .collect()
}

/// What the task derives from the robot: the action's time step, the reward, the fall rules.
fn task_derived(species: &Species, task: &TaskConfig) -> serde_json::Value {
    let health = crate::sim::health::Health::new(&species.model, task, species.layout.root_body);
    let (min_z, upright) = health.thresholds();
    serde_json::json!({
        "action_dt": task.action_dt(species.model.opt().timestep),
        "progress": "per action: (p_after - p_before) / action_dt of xpos[root] (root-velocity) or subtree_com[root] (subtree-velocity, clipped to ±clip) along the axis; reward = progress - ctrl_cost · Σ ctrl² + alive_bonus (when the step did not end in a fall)",
        "fallen_below_z": min_z,
        "upright": upright.map(|(up, cos)| serde_json::json!({"up_in_root_frame": up, "cos_limit": cos,
            "rule": "fallen when (xmat[root] · up).z < cos_limit"})),
        "root_contact": health.root_contact().map(|(root, floor)| serde_json::json!({"root_geoms": root, "floor_geoms": floor,
            "rule": "fallen when a contact d.contact[i] (i < ncon) pairs a root geom with a floor geom (geom[0], geom[1] either way)"})),
        "termination": "fallen (any rule), or unstable physics; truncated after episode_steps actions",
    })
}

/// Logs the best species of the last generation as a replay under `best` (the previous one
/// cleared), with its trained policy.
pub fn log_best(rec: &rerun::RecordingStream, dir: &RunDir, last: &GenerationRecord, task: &TaskConfig) -> Result<()> {
    let Some(best) = last.best() else { return Ok(()) };
    let sdir = dir.generation(last.generation).join(&best.id);
    let species = Species::new(&Document::load(&sdir.join("species.xml"))?, task)?;
    let mut act = actor(&sdir.display().to_string(), &species, 0)?;
    rec.set_time_sequence("generation", last.generation as i64);
    rec.log("best", &rerun::Clear::recursive()).map_err(|e| anyhow!("{e}"))?;
    viz::log_replay(rec, &format!("best/{}", best.id), &species, task, 0, &mut *act)?;
    rec.reset_time();
    Ok(())
}

/// `nge plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run directories (or `nge train` folders); runs named `<name>-s<seed>` share a color.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(short = 'o', long, default_value = "fitness.png")]
    pub output: PathBuf,
    /// The title [default: the first run's name].
    #[arg(long)]
    pub title: Option<String>,
}

/// `nge plot RUN... -o fitness.png`.
pub fn run_plot(a: PlotArgs) -> Result<i32> {
    let curves: Vec<_> = a.runs.iter().map(|r| viz::plot::curve(r)).collect::<Result<_, _>>()?;
    let title = a.title.clone().unwrap_or_else(|| curves[0].group.clone());
    if let Some(d) = a.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    viz::plot::plot(&curves, &title, &a.output)?;
    println!("wrote {} ({} runs)", a.output.display(), curves.len());
    Ok(0)
}

/// `nge render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The robot and the task.
    #[command(flatten)]
    pub robot: RobotTask,
    /// The policy moving the robot before the picture: zero, random or a trained policy folder.
    #[arg(long, default_value = "zero")]
    pub policy: String,
    /// Actions to simulate before the picture (0: the initial pose).
    #[arg(long, default_value_t = 0)]
    pub steps: usize,
    /// The PNG to write.
    #[arg(short = 'o', long, default_value = "creature.png")]
    pub output: PathBuf,
    /// Image width.
    #[arg(long, default_value_t = 960)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 640)]
    pub height: u32,
    /// Camera azimuth (degrees).
    #[arg(long, default_value_t = 135.0, allow_negative_numbers = true)]
    pub azimuth: f64,
    /// Camera elevation (degrees).
    #[arg(long, default_value_t = -25.0, allow_negative_numbers = true)]
    pub elevation: f64,
    /// Camera distance in robot sizes.
    #[arg(long, default_value_t = 3.0)]
    pub zoom: f64,
    /// Seed of the reset noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// `nge render FILE --task T -o creature.png`.
pub fn run_render(a: RenderArgs) -> Result<i32> {
    anyhow::ensure!(
        (16..=4096).contains(&a.width) && (16..=4096).contains(&a.height),
        "--width and --height must be in 16..=4096"
    );
    super::ensure_usage(a.zoom.is_finite() && a.zoom > 0.0, "--zoom must be positive")?;
    let (species, task) = a.robot.load()?;
    let mut act = actor(&a.policy, &species, a.seed)?;
    let mut env = VecEnv::new(&species, &task, 1, a.seed);
    for _ in 0..a.steps.min(task.episode_steps.saturating_sub(1)) {
        let u = act(&env);
        env.step(&u);
    }
    if let Some(d) = a.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let shot = viz::render::Shot {
        width: a.width,
        height: a.height,
        azimuth: a.azimuth,
        elevation: a.elevation,
        zoom: a.zoom,
    };
    viz::render::render(&species, &env, &shot, &a.output)?;
    println!("wrote {}", a.output.display());
    Ok(0)
}
