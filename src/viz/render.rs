//! A still image of a robot through MuJoCo's own offscreen renderer on Mesa's software OpenGL
//! (OSMesa): nge poses the robot (optionally after some steps of a policy), then the MuJoCo 3.17
//! Python bindings of the set-up's virtual environment render it and write the PNG. No GPU and no
//! display are needed.

use super::error::{VizError, file_error};
use crate::sim::{Species, VecEnv};
use mujoco_rs::prelude::MjtGeomBase;
use std::path::{Path, PathBuf};

/// The renderer script: reads the model, the pose and the camera, writes a PNG (zlib, no PIL).
const SCRIPT: &str = r#"
import os, sys, json, struct, zlib
os.environ.setdefault("MUJOCO_GL", "osmesa")
import mujoco
a = json.load(open(sys.argv[1]))
m = mujoco.MjModel.from_xml_path(a["model"]); d = mujoco.MjData(m)
w, h = a["width"], a["height"]
m.vis.global_.offwidth = max(m.vis.global_.offwidth, w)
m.vis.global_.offheight = max(m.vis.global_.offheight, h)
d.qpos[:] = a["qpos"]
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, h, w)
cam = mujoco.MjvCamera()
mujoco.mjv_defaultFreeCamera(m, cam)
cam.lookat[:] = a["lookat"]; cam.distance = a["distance"]
cam.azimuth = a["azimuth"]; cam.elevation = a["elevation"]
r.update_scene(d, cam)
px = r.render()
raw = b"".join(b"\x00" + px[y].tobytes() for y in range(h))
def chunk(t, b):
    return struct.pack(">I", len(b)) + t + b + struct.pack(">I", zlib.crc32(t + b) & 0xFFFFFFFF)
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
open(a["output"], "wb").write(png)
"#;

/// What to render.
#[derive(Debug, Clone)]
pub struct Shot {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera azimuth (degrees).
    pub azimuth: f64,
    /// Camera elevation (degrees).
    pub elevation: f64,
    /// Camera distance as a multiple of the robot's size.
    pub zoom: f64,
}

/// The robot's centre and size (radius around its root body) in environment 0's current pose.
fn framing(env: &VecEnv) -> ([f64; 3], f64) {
    let m = env.model();
    let d = env.data(0);
    let root = if m.nbody() > 1 { 1 } else { 0 };
    let c = d.xpos()[root];
    let (pos, rb) = (d.geom_xpos(), m.geom_rbound());
    let types = m.geom_type();
    let mut size: f64 = 0.05;
    for i in 0..pos.len() {
        if types[i] == MjtGeomBase::mjGEOM_PLANE {
            continue;
        }
        let r = ((pos[i][0] - c[0]).powi(2) + (pos[i][1] - c[1]).powi(2) + (pos[i][2] - c[2]).powi(2)).sqrt();
        size = size.max(r + rb[i]);
    }
    (c, size)
}

/// Renders the species (composed in its task) in environment 0's current pose to `output`.
pub fn render(species: &Species, env: &VecEnv, shot: &Shot, output: &Path) -> Result<(), VizError> {
    let dir = tempfile_dir()?;
    let model = dir.join("model.xml");
    std::fs::write(&model, species.doc.relocated(None).to_xml()).map_err(|e| file_error(&model, e))?;
    let (lookat, size) = framing(env);
    let args = serde_json::json!({
        "model": model, "output": output, "width": shot.width, "height": shot.height,
        "qpos": env.data(0).qpos(), "lookat": lookat, "distance": size * shot.zoom,
        "azimuth": shot.azimuth, "elevation": shot.elevation,
    });
    let args_path = dir.join("args.json");
    std::fs::write(&args_path, args.to_string()).map_err(|e| file_error(&args_path, e))?;
    let py = crate::install::python();
    let out = std::process::Command::new(&py).args(["-c", SCRIPT]).arg(&args_path).output().map_err(|e| {
        VizError::Render { message: format!("cannot run {} (run scripts/setup.sh): {e}", py.display()) }
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    if !out.status.success() || !output.is_file() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("no message");
        return Err(VizError::Render { message: format!("MuJoCo's renderer failed: {last}") });
    }
    Ok(())
}

fn tempfile_dir() -> Result<PathBuf, VizError> {
    let d = std::env::temp_dir().join(format!("nge-render-{}-{}", std::process::id(), rand::random::<u32>()));
    std::fs::create_dir_all(&d).map_err(|e| file_error(&d, e))?;
    Ok(d)
}
