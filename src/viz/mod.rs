//! Rerun recordings: creature replays as 3D primitives posed from MuJoCo's geom frames on a
//! simulation-time timeline, the evolution's fitness scalars and genealogy graph on a generation
//! timeline, and training curves. Recordings go to an `.rrd` file or stream to a viewer. Also
//! fitness plots (`plot`) and still images through MuJoCo's renderer (`render`).

pub mod plot;
pub mod render;

use crate::evolve::GenerationRecord;
use crate::sim::{Species, TaskConfig, VecEnv};
use mujoco_rs::wrappers::mj_model::MjModel;
use std::path::Path;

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

/// Opens a recording.
pub fn open(app: &'static str, sink: &Sink) -> Result<rerun::RecordingStream, String> {
    let b = rerun::RecordingStreamBuilder::new(app);
    let r = match sink {
        Sink::File(p) => b.save(p),
        Sink::Spawn(exe) => {
            let opts = rerun::SpawnOptions { executable_path: exe.clone(), ..Default::default() };
            b.spawn_opts(&opts)
        }
        Sink::Connect(url) => b.connect_grpc_opts(url.clone()),
    };
    r.map_err(|e| format!("cannot open the recording: {e}"))
}

/// The `rerun` viewer executable: `$NGE_RERUN`, `rerun` on PATH, or the one set-up installed.
pub fn viewer() -> Option<String> {
    if let Ok(p) = std::env::var("NGE_RERUN") {
        return Some(p);
    }
    let on_path = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).map(|d| d.join("rerun")).find(|f| f.is_file()))
        .unwrap_or(None);
    let home = std::env::var("NGE_HOME").unwrap_or_else(|_| "/opt/nge".into());
    on_path
        .or_else(|| Some(Path::new(&home).join("bin/rerun")).filter(|p| p.is_file()))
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

/// Logs each geom's shape under `prefix/geom<i>` (at the current time): primitives, meshes from
/// the compiled model's vertices, and planes as a floor. Height fields and SDFs are not drawn.
/// Returns the geoms drawn.
pub fn log_shapes(rec: &rerun::RecordingStream, prefix: &str, model: &MjModel) -> Result<Vec<usize>, String> {
    let e = |x: rerun::RecordingStreamError| x.to_string();
    let mut drawn = Vec::new();
    let (types, sizes, bodies, rgbas) = (model.geom_type(), model.geom_size(), model.geom_bodyid(), model.geom_rgba());
    for i in 0..sizes.len() {
        let s = sizes[i].map(|x| x as f32);
        let c = color(bodies[i] as usize, rgbas[i]);
        let path = format!("{prefix}/geom{i}");
        match types[i] as i32 {
            0 => {
                let half = [if s[0] > 0.0 { s[0] } else { 10.0 }, if s[1] > 0.0 { s[1] } else { 10.0 }, 0.001];
                let floor = rerun::Boxes3D::from_half_sizes([half]).with_colors([rerun::Color::from_rgb(90, 90, 100)]);
                rec.log(path.as_str(), &floor.with_fill_mode(rerun::FillMode::Solid)).map_err(e)?;
            }
            2 => rec
                .log(
                    path.as_str(),
                    &rerun::Ellipsoids3D::from_radii([s[0]]).with_colors([c]).with_fill_mode(rerun::FillMode::Solid),
                )
                .map_err(e)?,
            3 => {
                let caps = rerun::Capsules3D::from_lengths_and_radii([2.0 * s[1]], [s[0]])
                    .with_translations([[0.0, 0.0, -s[1]]]);
                rec.log(path.as_str(), &caps.with_colors([c])).map_err(e)?
            }
            4 => rec
                .log(
                    path.as_str(),
                    &rerun::Ellipsoids3D::from_half_sizes([[s[0], s[1], s[2]]])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )
                .map_err(e)?,
            5 => rec
                .log(
                    path.as_str(),
                    &rerun::Cylinders3D::from_lengths_and_radii([2.0 * s[1]], [s[0]])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )
                .map_err(e)?,
            6 => rec
                .log(
                    path.as_str(),
                    &rerun::Boxes3D::from_half_sizes([[s[0], s[1], s[2]]])
                        .with_colors([c])
                        .with_fill_mode(rerun::FillMode::Solid),
                )
                .map_err(e)?,
            7 => match mesh(model, model.geom_dataid()[i]) {
                Some(m) => rec.log(path.as_str(), &m.with_albedo_factor(c.0)).map_err(e)?,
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
fn log_poses(rec: &rerun::RecordingStream, prefix: &str, env: &VecEnv, geoms: &[usize]) -> Result<(), String> {
    let d = env.data(0);
    let (pos, mat) = (d.geom_xpos(), d.geom_xmat());
    for &i in geoms {
        let m = nalgebra::Matrix3::from_row_slice(&mat[i]);
        let q = nalgebra::UnitQuaternion::from_matrix(&m);
        let t = [pos[i][0] as f32, pos[i][1] as f32, pos[i][2] as f32];
        let r = rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
        rec.log(format!("{prefix}/geom{i}"), &rerun::Transform3D::from_translation_rotation(t, r))
            .map_err(|x| x.to_string())?;
    }
    Ok(())
}

/// In a fluid (density > 0), a translucent volume around the robot's start (ten robot sizes).
fn log_fluid(rec: &rerun::RecordingStream, prefix: &str, env: &VecEnv, geoms: &[usize]) -> Result<(), String> {
    let m = env.model();
    if m.opt().density <= 0.0 || geoms.is_empty() {
        return Ok(());
    }
    let d = env.data(0);
    let (pos, rb) = (d.geom_xpos(), m.geom_rbound());
    let size = geoms.iter().map(|&i| pos[i].iter().map(|x| x.abs()).fold(0.0, f64::max) + rb[i]).fold(0.01, f64::max);
    let half = (10.0 * size) as f32;
    let water = rerun::Boxes3D::from_half_sizes([[half, half, half]])
        .with_colors([rerun::Color::from_unmultiplied_rgba(60, 120, 200, 40)])
        .with_fill_mode(rerun::FillMode::Solid);
    rec.log(format!("{prefix}/fluid"), &water).map_err(|e| e.to_string())
}

/// Replays one episode of a species under `prefix` on the `sim_time` timeline (seconds); `act`
/// gives the actions for the current observations. Returns the episode's return.
pub fn log_replay(
    rec: &rerun::RecordingStream,
    prefix: &str,
    species: &Species,
    task: &TaskConfig,
    seed: u64,
    act: &mut dyn FnMut(&VecEnv) -> Vec<f32>,
) -> Result<f64, String> {
    let mut env = VecEnv::new(species, task, 1, seed);
    let dt = task.action_dt(species.model.opt().timestep);
    rec.set_duration_secs("sim_time", 0.0);
    let geoms = log_shapes(rec, prefix, &species.model)?;
    log_fluid(rec, prefix, &env, &geoms)?;
    let mut t = 0usize;
    while env.episodes.is_empty() && env.invalid.is_none() {
        rec.set_duration_secs("sim_time", t as f64 * dt);
        log_poses(rec, prefix, &env, &geoms)?;
        let a = act(&env);
        env.step(&a);
        t += 1;
    }
    Ok(env.episodes.first().map_or(f64::NAN, |e| e.ret))
}

/// Logs one generation: fitness scalars, the surrogate's predictions against the measured
/// fitness of the children, and the genealogy so far as a graph.
pub fn log_generation(rec: &rerun::RecordingStream, history: &[GenerationRecord]) -> Result<(), String> {
    let e = |x: rerun::RecordingStreamError| x.to_string();
    let Some(last) = history.last() else { return Ok(()) };
    rec.set_time_sequence("generation", last.generation as i64);
    rec.set_time_sequence("env_steps", last.steps_total as i64);
    if let Some((best, mean, worst)) = last.summary() {
        for (name, v) in [("best", best), ("mean", mean), ("worst", worst)] {
            rec.log(format!("fitness/{name}"), &rerun::Scalars::new([v])).map_err(e)?;
        }
    }
    let kids: Vec<_> = last.species.iter().filter(|s| s.predicted.is_some() && s.born == last.generation).collect();
    if !kids.is_empty() {
        let n = kids.len() as f64;
        let pred = kids.iter().filter_map(|s| s.predicted).sum::<f64>() / n;
        let meas: Vec<f64> = kids.iter().filter_map(|s| s.fitness).collect();
        rec.log("surrogate/predicted", &rerun::Scalars::new([pred])).map_err(e)?;
        if !meas.is_empty() {
            rec.log("surrogate/measured", &rerun::Scalars::new([meas.iter().sum::<f64>() / meas.len() as f64]))
                .map_err(e)?;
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
    rec.log("genealogy", &rerun::GraphNodes::new(ids).with_labels(labels)).map_err(e)?;
    let edges: Vec<(String, String)> =
        latest.values().filter_map(|s| s.parent.clone().map(|p| (p, s.id.clone()))).collect();
    rec.log("genealogy", &rerun::GraphEdges::new(edges).with_directed_edges()).map_err(e)?;
    Ok(())
}

/// Logs one PPO update's line of `metrics.jsonl` (return, KL, lr, speed) on an `env_steps` timeline.
pub fn log_update(rec: &rerun::RecordingStream, line: &serde_json::Value) -> Result<(), String> {
    rec.set_time_sequence("env_steps", line["steps"].as_i64().unwrap_or(0));
    for key in ["mean_return", "kl", "lr", "steps_per_s", "value_loss"] {
        if let Some(v) = line[key].as_f64() {
            rec.log(format!("train/{key}"), &rerun::Scalars::new([v])).map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}
