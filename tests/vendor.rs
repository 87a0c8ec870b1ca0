//! Robots as users have them from vendors' repositories, rebuilt here as fixtures of our own: mesh
//! geoms (generated STL and OBJ files) in a folder named by `<compiler meshdir>`, the robot file
//! included from a scene file in another folder (with its own `<worldbody>` holding the floor),
//! `<default>` classes for visual and collision geoms, and a dummy body parked beside the robot
//! with a joint, a motor and a sensor. flatten, mutate and export write into other folders; every
//! written file compiles in MuJoCo 3.17's Python bindings to the expected counts, the exported
//! fine-tuned species renders, and the parked body's actuator is kept (and held at 0).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A binary STL box of half-size `h`.
fn stl_box(h: f32) -> Vec<u8> {
    let v = |x: f32, y: f32, z: f32| [x * h, y * h, z * h];
    let faces: [[[f32; 3]; 3]; 12] = [
        [v(-1., -1., -1.), v(1., 1., -1.), v(1., -1., -1.)],
        [v(-1., -1., -1.), v(-1., 1., -1.), v(1., 1., -1.)],
        [v(-1., -1., 1.), v(1., -1., 1.), v(1., 1., 1.)],
        [v(-1., -1., 1.), v(1., 1., 1.), v(-1., 1., 1.)],
        [v(-1., -1., -1.), v(1., -1., -1.), v(1., -1., 1.)],
        [v(-1., -1., -1.), v(1., -1., 1.), v(-1., -1., 1.)],
        [v(-1., 1., -1.), v(1., 1., 1.), v(1., 1., -1.)],
        [v(-1., 1., -1.), v(-1., 1., 1.), v(1., 1., 1.)],
        [v(-1., -1., -1.), v(-1., -1., 1.), v(-1., 1., 1.)],
        [v(-1., -1., -1.), v(-1., 1., 1.), v(-1., 1., -1.)],
        [v(1., -1., -1.), v(1., 1., 1.), v(1., -1., 1.)],
        [v(1., -1., -1.), v(1., 1., -1.), v(1., 1., 1.)],
    ];
    let mut out = vec![0u8; 80];
    out.extend((faces.len() as u32).to_le_bytes());
    for f in faces {
        out.extend([0f32; 3].iter().flat_map(|x| x.to_le_bytes()));
        out.extend(f.iter().flatten().flat_map(|x| x.to_le_bytes()));
        out.extend([0u8; 2]);
    }
    out
}

const TETRAHEDRON_OBJ: &str = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

const ROBOT: &str = r#"<mujoco model="bot">
  <default>
    <default class="visual"><geom type="mesh" contype="0" conaffinity="0" group="2" density="0"/></default>
    <default class="collision"><geom group="3"/></default>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <asset><mesh name="pelvis" file="pelvis.stl"/><mesh name="foot" file="foot.obj"/></asset>
  <worldbody>
    <body name="pelvis" pos="0 0 0.55">
      <freejoint name="root"/>
      <geom class="visual" mesh="pelvis"/>
      <geom class="collision" type="box" size="0.1 0.08 0.05"/>
      <body name="left_leg" pos="0 0.06 -0.05">
        <joint name="left_hip" axis="0 1 0" range="-1 1" damping="1"/>
        <geom class="collision" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
        <geom class="visual" mesh="foot" pos="0 0 -0.45"/>
      </body>
      <body name="right_leg" pos="0 -0.06 -0.05">
        <joint name="right_hip" axis="0 1 0" range="-1 1" damping="1"/>
        <geom class="collision" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
        <geom class="visual" mesh="foot" pos="0 0 -0.45"/>
      </body>
    </body>
    <body name="not_use_body" pos="0 0 20">
      <joint name="not_use_joint" axis="0 0 1"/>
      <geom type="sphere" size="0.01" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="left_hip" joint="left_hip" gear="20"/>
    <motor name="right_hip" joint="right_hip" gear="20"/>
    <motor name="not_use" joint="not_use_joint" gear="1"/>
  </actuator>
  <sensor><jointpos name="not_use_pos" joint="not_use_joint"/></sensor>
</mujoco>"#;

/// The scene: its own `<worldbody>` (light, floor and a static box) comes before the robot's.
const SCENE: &str = r#"<mujoco model="scene">
  <compiler meshdir="robot/meshes"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="crate" pos="3 0 0.1"><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
  <include file="robot/robot.xml"/>
</mujoco>"#;

/// The fixture in `dir`: `scene.xml` (returned) including `robot/robot.xml`, meshes in
/// `robot/meshes/`.
fn vendor_robot(dir: &Path) -> PathBuf {
    let meshes = dir.join("robot/meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    std::fs::write(meshes.join("pelvis.stl"), stl_box(0.05)).unwrap();
    std::fs::write(meshes.join("foot.obj"), TETRAHEDRON_OBJ).unwrap();
    write(dir, "robot/robot.xml", ROBOT);
    write(dir, "scene.xml", SCENE)
}

fn venv_python() -> PathBuf {
    let home = PathBuf::from(std::env::var("NGE_HOME").unwrap_or_else(|_| "/opt/nge".into()));
    let py = home.join("venv/bin/python");
    assert!(py.is_file(), "{} missing: run scripts/setup.sh", py.display());
    py
}

/// What MuJoCo 3.17's Python bindings make of a file: counts and actuator names.
fn mujoco_counts(xml: &Path) -> serde_json::Value {
    let script = r#"
import json, sys, mujoco
m = mujoco.MjModel.from_xml_path(sys.argv[1])
names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
print(json.dumps({"nbody": m.nbody, "nmesh": m.nmesh, "nu": m.nu, "nsensor": m.nsensor, "actuators": names}))
"#;
    let o = Command::new(venv_python()).args(["-c", script]).arg(xml).output().unwrap();
    assert!(o.status.success(), "{} does not compile in MuJoCo: {}", xml.display(), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{:?}: {}", c, String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn flatten_and_mutate_write_into_other_folders_and_still_compile() {
    let dir = tempdir();
    let scene = vendor_robot(dir.path());
    let original = mujoco_counts(&scene);
    assert_eq!(
        (original["nbody"].as_i64(), original["nmesh"].as_i64(), original["nu"].as_i64()),
        (Some(6), Some(2), Some(3))
    );
    ok(nge().args(["check", s(&scene)]));
    let flat = dir.path().join("elsewhere/deeper/flat.xml");
    std::fs::create_dir_all(flat.parent().unwrap()).unwrap();
    ok(nge().args(["flatten", s(&scene), "-o", s(&flat)]));
    assert_eq!(mujoco_counts(&flat), original, "the flattened file is the same model");
    let mutant = dir.path().join("other/mutant.xml");
    std::fs::create_dir_all(mutant.parent().unwrap()).unwrap();
    ok(nge().args(["mutate", s(&scene), "--op", "add-node", "--seed", "3", "-o", s(&mutant)]));
    let m = mujoco_counts(&mutant);
    assert_eq!(m["nbody"].as_i64(), Some(7), "one limb more");
    assert_eq!(m["nmesh"].as_i64(), Some(2));
    assert!(m["actuators"].as_array().unwrap().iter().any(|a| a == "not_use"), "the parked body's motor is kept: {m}");
    assert_eq!(m["nsensor"].as_i64(), Some(1), "and its sensor");
    let inspect = ok(nge().args(["inspect", s(&scene)]));
    assert!(inspect.contains("held actuator not_use (joint=\"not_use_joint\")"), "{inspect}");
}

#[test]
fn a_vendor_robot_rolls_out_fine_tunes_exports_and_renders() {
    let dir = tempdir();
    let scene = vendor_robot(dir.path());
    let short = write(dir.path(), "short.toml", "episode_steps = 40\n");
    let rollout = ok(nge().args(["rollout", s(&scene), "--task", "forward", "--episodes", "1", "--json"]));
    let r: serde_json::Value = serde_json::from_str(rollout.trim()).unwrap();
    assert!(r["returns"][0].as_f64().is_some_and(f64::is_finite) && r["invalid"].is_null(), "{rollout}");
    // Composed into a task's world, the parked body and its motor come along.
    ok(nge().args(["rollout", s(&scene), "--task", "walker", "--episodes", "1"]));
    let run = dir.path().join("runs/ft");
    ok(nge()
        .args(["finetune", s(&scene), "--task", "forward", "--population", "2", "--envs", "2"])
        .args(["--steps-per-generation", "80", "--generations", "1", "--epochs", "1"])
        .args(["--task-config", s(&short), "--out", s(&run)]));
    let out = dir.path().join("export/best.xml");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    ok(nge().args(["export", s(&run), "-o", s(&out)]));
    assert!(dir.path().join("export/best_assets/pelvis.stl").is_file(), "meshes are copied beside the export");
    let m = mujoco_counts(&out);
    assert_eq!(m["nmesh"].as_i64(), Some(2));
    assert!(m["actuators"].as_array().unwrap().iter().any(|a| a == "not_use"), "{m}");
    let png = dir.path().join("best.png");
    ok(nge().args(["render", s(&out), "--task", "forward", "--steps", "3", "-o", s(&png)]));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 4000, "a picture with content");
}
