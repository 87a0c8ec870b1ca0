//! Rerun recordings: creature replays as 3D primitives posed from MuJoCo's geom frames on a
//! simulation-time timeline, the evolution's fitness scalars and genealogy graph on a generation
//! timeline, and training curves. Recordings go to an `.rrd` file or stream to a viewer. Also
//! fitness plots (`plot`) and still images through MuJoCo's renderer (`render`).

pub mod error;
pub mod plot;
pub mod render;

pub use error::VizError;

use crate::evolve::GenerationRecord;
use crate::sim::{Species, TaskConfig, VecEnv};
use mujoco_rs::prelude::MjtGeomBase;
use mujoco_rs::wrappers::mj_model::MjModel;

/// Where a recording goes.
#[derive(Debug, Clone)]
pub enum Sink {
    /// An `.rrd` file.
    File(std::path::PathBuf),
    /// A viewer started for it (the `rerun` executable given, or found on PATH).
    Spawn(Option<String>),
    /// A running viewer at a gRPC address (`rerun+http://HOST:PORT/proxy`).
    Connect(String),
}

/// Opens a recording, with a blueprint (the viewer's layout) if given.
pub fn open(
    app: &'static str,
    sink: &Sink,
    blueprint: Option<rerun::blueprint::Blueprint>,
) -> Result<rerun::RecordingStream, VizError> {
    let b = rerun::RecordingStreamBuilder::new(app);
    let b = match blueprint {
        Some(bp) => b.with_blueprint(bp),
        None => b,
    };
    let r = match sink {
        Sink::File(p) => b.save(p),
        Sink::Spawn(exe) => {
            let opts = rerun::SpawnOptions { executable_path: exe.clone(), ..Default::default() };
            b.spawn_opts(&opts)
        }
        Sink::Connect(url) => b.connect_grpc_opts(url.clone()),
    };
    Ok(r?)
}

/// The entity a creature's 3D view follows: `<top>/follow`, moved with the root body along the
/// floor (x, y; z stays 0). The floor is drawn under it, so it travels with the creature.
pub fn follow_path(top: &str) -> String {
    format!("{top}/follow")
}

/// The 3D view of the creature replayed under `top`: its origin follows the creature's root, so
/// the camera starts framed on the creature and stays with it; everything logged is shown.
pub fn creature_view(top: &str) -> rerun::blueprint::Spatial3DView {
    rerun::blueprint::Spatial3DView::new("creature").with_origin(follow_path(top)).with_contents(["/**"])
}

/// The layout of a replay (`nge replay`): the creature's view alone.
pub fn replay_blueprint(top: &str) -> rerun::blueprint::Blueprint {
    rerun::blueprint::Blueprint::new(creature_view(top))
}

/// The layout of a run's recording: the best creature's view beside the fitness and surrogate
/// curves and the genealogy.
pub fn run_blueprint(top: &str) -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{GraphView, Horizontal, TimeSeriesView, Vertical};
    let plots = Vertical::new([
        TimeSeriesView::new("fitness").with_origin("/fitness").into(),
        TimeSeriesView::new("surrogate").with_origin("/surrogate").into(),
        GraphView::new("genealogy").with_origin("/genealogy").into(),
    ]);
    rerun::blueprint::Blueprint::new(Horizontal::new([creature_view(top).into(), plots.into()]))
}

/// The `rerun` viewer executable: `$NGE_RERUN`, `rerun` on PATH, or the set-up's venv's.
pub fn viewer() -> Option<String> {
    if let Ok(p) = std::env::var("NGE_RERUN") {
        return Some(p);
    }
    let on_path = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).map(|d| d.join("rerun")).find(|f| f.is_file()))
        .unwrap_or(None);
    on_path
        .or_else(|| crate::install::venv().map(|v| v.join("bin/rerun")).filter(|p| p.is_file()))
        .map(|p| p.display().to_string())
}

fn color(body: usize, rgba: [f32; 4]) -> rerun::Color {
    const PALETTE: [[u8; 3]; 6] =
        [[230, 159, 0], [86, 180, 233], [0, 158, 115], [240, 228, 66], [0, 114, 178], [213, 94, 0]];
    let default = rgba == [0.5, 0.5, 0.5, 1.0];
    let c = if default {
        PALETTE[body % PALETTE.len()]
    } else {
        [(rgba[0] * 255.0) as u8, (rgba[1] * 255.0) as u8, (rgba[2] * 255.0) as u8]
    };
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], (rgba[3].clamp(0.1, 1.0) * 255.0) as u8)
}

/// Logs each geom's shape under `prefix/geom<i>` (at the current time): primitives and meshes from
/// the compiled model's vertices. A plane becomes a floor under `floor.0` (the follow entity), no
/// larger than `floor.1` on each side. Height fields and SDFs are not drawn. Returns the geoms
/// drawn that move (planes excluded).
pub fn log_shapes(
    rec: &rerun::RecordingStream,
    prefix: &str,
    model: &MjModel,
    floor: (&str, f32),
) -> Result<Vec<usize>, VizError> {
    let mut drawn = Vec::new();
    let (types, sizes, bodies, rgbas) = (model.geom_type(), model.geom_size(), model.geom_bodyid(), model.geom_rgba());
    for i in 0..sizes.len() {
        let s = sizes[i].map(|x| x as f32);
        let c = color(bodies[i] as usize, rgbas[i]);
        let path = format!("{prefix}/geom{i}");
        match types[i] {
            MjtGeomBase::mjGEOM_PLANE => {
                let side = |x: f32| if x > 0.0 { x.min(floor.1) } else { floor.1 };
                let half = [side(s[0]), side(s[1]), 0.001];
                let plane = rerun::Boxes3D::from_half_sizes([half])
                    .with_centers([[0.0, 0.0, -0.001]])
                    .with_colors([rerun::Color::from_rgb(90, 90, 100)]);
                rec.log(format!("{}/floor{i}", floor.0), &plane.with_fill_mode(rerun::FillMode::Solid))?;
                continue;
            }
            MjtGeomBase::mjGEOM_SPHERE => rec.log(
                path.as_str(),
                &rerun::Ellipsoids3D::from_radii([s[0]]).with_colors([c]).with_fill_mode(rerun::FillMode::Solid),
            )?,
            MjtGeomBase::mjGEOM_CAPSULE => {
                let caps = rerun::Capsules3D::from_lengths_and_radii([2.0 * s[1]], [s[0]])
                    .with_translations([[0.0, 0.0, -s[1]]]);
                rec.log(path.as_str(), &caps.with_colors([c]))?
            }
            MjtGeomBase::mjGEOM_ELLIPSOID => rec.log(
                path.as_str(),
                &rerun::Ellipsoids3D::from_half_sizes([[s[0], s[1], s[2]]])
                    .with_colors([c])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?,
            MjtGeomBase::mjGEOM_CYLINDER => rec.log(
                path.as_str(),
                &rerun::Cylinders3D::from_lengths_and_radii([2.0 * s[1]], [s[0]])
                    .with_colors([c])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?,
            MjtGeomBase::mjGEOM_BOX => rec.log(
                path.as_str(),
                &rerun::Boxes3D::from_half_sizes([[s[0], s[1], s[2]]])
                    .with_colors([c])
                    .with_fill_mode(rerun::FillMode::Solid),
            )?,
            MjtGeomBase::mjGEOM_MESH => match mesh(model, model.geom_dataid()[i]) {
                Some(m) => rec.log(path.as_str(), &m.with_albedo_factor(c.0))?,
                None => continue,
            },
            _ => continue,
        }
        drawn.push(i);
    }
    Ok(drawn)
}

/// A compiled mesh (vertices in the geom's frame, as MuJoCo stores them) as a Rerun mesh.
fn mesh(model: &MjModel, id: i32) -> Option<rerun::Mesh3D> {
    let id = usize::try_from(id).ok()?;
    let (va, vn) = (model.mesh_vertadr()[id] as usize, model.mesh_vertnum()[id] as usize);
    let (fa, fnum) = (model.mesh_faceadr()[id] as usize, model.mesh_facenum()[id] as usize);
    let verts = model.mesh_vert().get(va..va + vn)?.to_vec();
    let faces: Vec<[u32; 3]> = model.mesh_face().get(fa..fa + fnum)?.iter().map(|f| f.map(|x| x as u32)).collect();
    Some(rerun::Mesh3D::new(verts).with_triangle_indices(faces))
}

/// Logs the poses of the drawn geoms of environment 0 at the current time.
fn log_poses(rec: &rerun::RecordingStream, prefix: &str, env: &VecEnv, geoms: &[usize]) -> Result<(), VizError> {
    let d = env.data(0);
    let (pos, mat) = (d.geom_xpos(), d.geom_xmat());
    for &i in geoms {
        let m = nalgebra::Matrix3::from_row_slice(&mat[i]);
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        let t = [pos[i][0] as f32, pos[i][1] as f32, pos[i][2] as f32];
        let r = rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
        rec.log(format!("{prefix}/geom{i}"), &rerun::Transform3D::from_translation_rotation(t, r))?;
    }
    Ok(())
}

/// The robot's size at its start: the largest distance of a geom's bounding sphere from the
/// root body.
fn robot_size(env: &VecEnv) -> f64 {
    let (m, d) = (env.model(), env.data(0));
    let root = d.xpos()[env.layout.root_body];
    let (pos, rb, body) = (d.geom_xpos(), m.geom_rbound(), m.geom_bodyid());
    let dist = |i: usize| (0..3).map(|k| (pos[i][k] - root[k]).powi(2)).sum::<f64>().sqrt();
    (0..rb.len()).filter(|&i| body[i] != 0).map(|i| dist(i) + rb[i]).fold(0.01, f64::max)
}

/// In a fluid (density > 0), the water around the creature as the edges of a box three robot
/// sizes across, travelling with it: it shows the medium without hiding the creature.
fn log_fluid(rec: &rerun::RecordingStream, follow: &str, env: &VecEnv) -> Result<(), VizError> {
    if env.model().opt().density <= 0.0 {
        return Ok(());
    }
    let half = (1.5 * robot_size(env)) as f32;
    let water = rerun::Boxes3D::from_half_sizes([[half, half, half]])
        .with_colors([rerun::Color::from_unmultiplied_rgba(60, 120, 200, 120)])
        .with_fill_mode(rerun::FillMode::MajorWireframe);
    Ok(rec.log(format!("{follow}/fluid"), &water)?)
}

/// Moves the follow entity to the root body's place along the floor (z kept at 0 on land, the
/// root's height in a fluid, where there is no floor).
fn log_follow(rec: &rerun::RecordingStream, follow: &str, env: &VecEnv) -> Result<(), VizError> {
    let p = env.data(0).xpos()[env.layout.root_body];
    let z = if env.model().opt().density > 0.0 { p[2] } else { 0.0 };
    Ok(rec.log(follow, &rerun::Transform3D::from_translation([p[0] as f32, p[1] as f32, z as f32]))?)
}

/// Replays one episode of a species under `prefix` on the `sim_time` timeline (seconds); `act`
/// gives the actions for the current observations. The follow entity of the views
/// ([`follow_path`] of `prefix`'s first segment) moves with the root. Returns the episode's return.
pub fn log_replay(
    rec: &rerun::RecordingStream,
    prefix: &str,
    species: &Species,
    task: &TaskConfig,
    seed: u64,
    act: &mut dyn FnMut(&VecEnv) -> Vec<f32>,
) -> Result<f64, VizError> {
    let mut env = VecEnv::new(species, task, 1, seed);
    let dt = task.action_dt(species.model.opt().timestep);
    rec.set_duration_secs("sim_time", 0.0);
    let follow = follow_path(prefix.split('/').next().unwrap_or(prefix));
    let floor = (5.0 * robot_size(&env)).max(1.0) as f32;
    let geoms = log_shapes(rec, prefix, &species.model, (&follow, floor))?;
    log_fluid(rec, &follow, &env)?;
    let mut t = 0usize;
    while env.episodes.is_empty() && env.invalid.is_none() {
        rec.set_duration_secs("sim_time", t as f64 * dt);
        log_follow(rec, &follow, &env)?;
        log_poses(rec, prefix, &env, &geoms)?;
        let a = act(&env);
        env.step(&a);
        t += 1;
    }
    Ok(env.episodes.first().map_or(f64::NAN, |e| e.ret))
}

/// Logs one generation: fitness scalars (best, mean and worst fitness, the best training return,
/// the best species' mean-action evaluation), the surrogate's predictions against the measured
/// fitness of the children, and the genealogy so far as a graph.
pub fn log_generation(rec: &rerun::RecordingStream, history: &[GenerationRecord]) -> Result<(), VizError> {
    let Some(last) = history.last() else { return Ok(()) };
    rec.set_time_sequence("generation", last.generation as i64);
    rec.set_time_sequence("env_steps", last.steps_total as i64);
    if let Some((best, mean, worst)) = last.summary() {
        for (name, v) in [("best", best), ("mean", mean), ("worst", worst)] {
            rec.log(format!("fitness/{name}"), &rerun::Scalars::new([v]))?;
        }
    }
    let train = last.species.iter().filter_map(|s| s.train_return).fold(f64::NEG_INFINITY, f64::max);
    if train.is_finite() {
        rec.log("fitness/best_train_return", &rerun::Scalars::new([train]))?;
    }
    if let Some(e) = &last.best_eval {
        rec.log("fitness/best_mean_action", &rerun::Scalars::new([e.mean_return]))?;
    }
    let kids: Vec<_> = last.species.iter().filter(|s| s.predicted.is_some() && s.born == last.generation).collect();
    if !kids.is_empty() {
        let n = kids.len() as f64;
        let pred = kids.iter().filter_map(|s| s.predicted).sum::<f64>() / n;
        let meas: Vec<f64> = kids.iter().filter_map(|s| s.fitness).collect();
        rec.log("surrogate/predicted", &rerun::Scalars::new([pred]))?;
        if !meas.is_empty() {
            rec.log("surrogate/measured", &rerun::Scalars::new([meas.iter().sum::<f64>() / meas.len() as f64]))?;
        }
    }
    let mut latest = std::collections::BTreeMap::new();
    for r in history {
        for s in &r.species {
            latest.insert(s.id.clone(), s);
        }
    }
    let ids: Vec<String> = latest.keys().cloned().collect();
    let labels: Vec<String> = latest
        .values()
        .map(|s| match s.fitness {
            Some(f) => format!("{} {f:.2}", s.id),
            None => format!("{} invalid", s.id),
        })
        .collect();
    rec.log("genealogy", &rerun::GraphNodes::new(ids).with_labels(labels))?;
    let edges: Vec<(String, String)> =
        latest.values().filter_map(|s| s.parent.clone().map(|p| (p, s.id.clone()))).collect();
    rec.log("genealogy", &rerun::GraphEdges::new(edges).with_directed_edges())?;
    Ok(())
}

/// Logs one PPO update's line of `metrics.jsonl` (return, KL, lr, speed) on an `env_steps` timeline.
pub fn log_update(rec: &rerun::RecordingStream, line: &serde_json::Value) -> Result<(), VizError> {
    rec.set_time_sequence("env_steps", line["steps"].as_i64().unwrap_or(0));
    for key in ["mean_return", "kl", "lr", "steps_per_s", "value_loss"] {
        if let Some(v) = line[key].as_f64() {
            rec.log(format!("train/{key}"), &rerun::Scalars::new([v]))?;
        }
    }
    Ok(())
}
