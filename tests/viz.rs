//! Recordings, the viewer command and export, checked with the tools users have: the Rerun
//! viewer's own CLI (`rerun rrd verify` / `rrd print`), MuJoCo 3.17's Python bindings and Debian's
//! MuJoCo 2.2.2 compiler, all installed by scripts/setup.sh.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

fn rerun_cli(args: &[&str], file: &Path) -> String {
    let out = Command::new(rerun_exe()).args(args).arg(file).output().expect("the rerun CLI");
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// A tiny fish run (short episodes) in `dir/run`.
fn tiny_run(dir: &Path) -> PathBuf {
    let short = write(dir, "short.toml", "episode_steps = 50\n");
    let run = dir.join("run");
    ok(nge()
        .args(["evolve", "--task", "fish", "--population", "3", "--envs", "2", "--steps-per-generation", "100"])
        .args(["--generations", "2", "--epochs", "1", "--task-config", short.to_str().unwrap()])
        .args(["--out", run.to_str().unwrap()]));
    run
}

#[test]
fn replay_logs_the_creature_as_primitives_the_viewer_reads() {
    let dir = tempdir();
    let out = dir.path().join("sub/cheetah.rrd");
    ok(nge().args(["replay", assets()[2].to_str().unwrap(), "--task", "cheetah", "-o", out.to_str().unwrap()]));
    assert!(rerun_cli(&["rrd", "verify"], &out).contains("1 file verified"));
    let printed = rerun_cli(&["rrd", "print", "--verbose"], &out);
    for what in ["Capsules3D", "Transform3D", "/creature/geom"] {
        assert!(printed.contains(what), "the recording lacks {what}");
    }
}

#[test]
fn an_evolution_run_records_fitness_genealogy_and_the_best_creature() {
    let dir = tempdir();
    let run = tiny_run(dir.path());
    let rrd = run.join("run.rrd");
    assert!(rerun_cli(&["rrd", "verify"], &rrd).contains("1 file verified"));
    let printed = rerun_cli(&["rrd", "print", "--verbose"], &rrd);
    let scalars = ["/fitness/best", "/fitness/mean", "/fitness/best_train_return", "/fitness/best_mean_action"];
    for what in scalars.into_iter().chain(["GraphNodes", "GraphEdges", "/best/", "Ellipsoids3D", "/fluid"]) {
        assert!(printed.contains(what), "run.rrd lacks {what}");
    }
    let tables = rerun_cli(&["rrd", "print", "-vvv"], &rrd);
    for what in ["ViewBlueprint:space_origin", "[/best/follow]", "[/fitness]", "[/genealogy]"] {
        assert!(tables.contains(what), "run.rrd's blueprint lacks {what}");
    }
}

#[test]
fn a_replays_view_follows_the_creature_and_its_floor_is_sized_to_it() {
    let dir = tempdir();
    let out = dir.path().join("cheetah.rrd");
    ok(nge().args(["replay", assets()[2].to_str().unwrap(), "--task", "cheetah", "-o", out.to_str().unwrap()]));
    let tables = rerun_cli(&["rrd", "print", "-vvv"], &out);
    // The blueprint: one 3D view whose origin is the follow entity, showing everything.
    assert!(tables.contains("StoreId(Blueprint") && tables.contains("make_active: true"), "a blueprint comes first");
    assert!(tables.contains("[/creature/follow]") && tables.contains("[/**]"), "the 3D view follows the creature");
    // The follow entity moves with the root (its translations change over the episode), and the
    // floor travels with it, a few robot sizes across instead of the template's 40 m.
    let at = tables.find("entity_path: /creature/follow ").expect("the follow entity");
    let rows: Vec<&str> = tables[at..].lines().filter(|l| l.contains("row_")).take(50).collect();
    let xs: std::collections::BTreeSet<&str> = rows.iter().filter_map(|r| r.rsplit('[').next()).collect();
    assert!(xs.len() > 10, "the follow entity moves: {} distinct translations", xs.len());
    let printed = rerun_cli(&["rrd", "print", "--verbose"], &out);
    assert!(printed.contains("/creature/follow/floor"), "the floor is drawn under the follow entity");
    let floor_half = floor_half_size(&tables);
    assert!((1.0..=10.0).contains(&floor_half), "floor half-size {floor_half} m for a 1 m cheetah");
}

/// The half-size of the first floor box in a `rrd print -vvv` dump (its row's last column).
fn floor_half_size(tables: &str) -> f32 {
    let at = tables.find("/creature/follow/floor").expect("a floor entity");
    let row = tables[at..].lines().find(|l| l.contains("row_") && l.contains("[[")).expect("the floor's row");
    let last = &row[row.rfind("[[").unwrap() + 2..];
    last.split(',').next().and_then(|x| x.trim().parse().ok()).expect("a half-size")
}

#[test]
fn export_writes_mjcf_that_mujoco_3_and_2_load_and_a_policy_manifest() {
    let dir = tempdir();
    let run = tiny_run(dir.path());
    let xml = dir.path().join("out/best.xml");
    let pol = dir.path().join("out/policy");
    ok(nge()
        .args(["export", run.to_str().unwrap(), "--best", "-o", xml.to_str().unwrap()])
        .args(["--policy-out", pol.to_str().unwrap()]));
    let text = std::fs::read_to_string(&xml).unwrap();
    assert!(!text.contains("nge:") && !text.contains("nge-uid"), "no nge-only markup");
    let py = nge::install::python();
    let script = "import mujoco,sys; m=mujoco.MjModel.from_xml_path(sys.argv[1]); d=mujoco.MjData(m); \
                  mujoco.mj_step(m,d); print(mujoco.__version__, m.nu)";
    let o = Command::new(py).args(["-c", script]).arg(&xml).output().unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && said.starts_with("3.17.0"), "{said}{}", String::from_utf8_lossy(&o.stderr));
    let mjb = dir.path().join("best.mjb");
    let o = Command::new("mujoco-compile").arg(&xml).arg(&mjb).stdin(std::process::Stdio::null()).output().unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("Done"),
        "MuJoCo 2.2.2: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pol.join("manifest.json")).unwrap()).unwrap();
    for key in ["node_order", "actuators", "observation", "network", "task"] {
        assert!(!manifest[key].is_null(), "manifest lacks {key}");
    }
    assert!(pol.join("policy.safetensors").is_file());
    let bad = nge().args(["export", run.to_str().unwrap(), "--species", "nope", "-o", "x.xml"]).output().unwrap();
    assert_eq!(bad.status.code(), Some(1));
}

#[test]
fn the_template_creatures_export_for_mujoco_2_2() {
    let dir = tempdir();
    for (asset, task) in [(&assets()[1], "walker"), (&assets()[2], "cheetah")] {
        let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
        let run = dir.path().join(task);
        ok(nge()
            .args(["finetune", asset.to_str().unwrap(), "--task", task, "--population", "2", "--envs", "2"])
            .args(["--steps-per-generation", "100", "--generations", "1", "--epochs", "1"])
            .args(["--task-config", short.to_str().unwrap(), "--out", run.to_str().unwrap()]));
        let xml = dir.path().join(format!("{task}.xml"));
        ok(nge().args(["export", run.to_str().unwrap(), "-o", xml.to_str().unwrap()]));
        let mjb = dir.path().join(format!("{task}.mjb"));
        let o = Command::new("mujoco-compile").arg(&xml).arg(&mjb).stdin(std::process::Stdio::null()).output().unwrap();
        assert!(String::from_utf8_lossy(&o.stdout).contains("Done"), "{task}: {}", String::from_utf8_lossy(&o.stdout));
    }
}

#[test]
fn view_opens_the_viewer_on_a_run_a_recording_or_a_robot() {
    let dir = tempdir();
    let log = dir.path().join("viewer.log");
    let fake = write(dir.path(), "viewer.sh", &format!("#!/bin/sh\necho \"$@\" >> {}\n", log.display()));
    std::fs::set_permissions(&fake, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let run = tiny_run(dir.path());
    ok(nge().env("NGE_RERUN", &fake).args(["view", run.to_str().unwrap()]));
    ok(nge().env("NGE_RERUN", &fake).args(["view", assets()[0].to_str().unwrap(), "--task", "fish"]));
    let calls = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = calls.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0].ends_with("run.rrd"));
    let replay = PathBuf::from(lines[1].trim());
    assert!(rerun_cli(&["rrd", "verify"], &replay).contains("1 file verified"));
    let _ = std::fs::remove_file(replay);
    let missing = nge().env("NGE_RERUN", &fake).args(["view", dir.path().to_str().unwrap()]).output().unwrap();
    assert_eq!(missing.status.code(), Some(1), "a folder without run.rrd is refused");
}

fn is_png_with_content(p: &Path) -> bool {
    let bytes = std::fs::read(p).unwrap_or_default();
    // A uniform image compresses to a few hundred bytes; a drawing does not.
    bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 4000
}

#[test]
fn plot_draws_fitness_against_steps_for_runs_and_train_folders() {
    let dir = tempdir();
    let run = tiny_run(dir.path());
    let cart = write(dir.path(), "cart.xml", SLIDING_CART);
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let train = dir.path().join("train");
    ok(nge()
        .args(["train", cart.to_str().unwrap(), "--task", "forward", "--steps", "1200", "--steps-per-update", "400"])
        .args(["--task-config", short.to_str().unwrap(), "--out", train.to_str().unwrap()]));
    assert!(rerun_cli(&["rrd", "verify"], &train.join("train.rrd")).contains("1 file verified"));
    assert!(rerun_cli(&["rrd", "print", "--verbose"], &train.join("train.rrd")).contains("/train/mean_return"));
    // The run's line goes on through its final training, to the steps the whole run used.
    let curve = nge::viz::plot::curve(&run).unwrap();
    let last_gen: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("generations/1/generation.json")).unwrap()).unwrap();
    let search = last_gen["steps_total"].as_f64().unwrap();
    let fin: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("final/final.json")).unwrap()).unwrap();
    let end = search + fin["steps"].as_f64().unwrap();
    assert!(fin["steps"].as_f64().unwrap() > 0.0, "the tiny run trains its best design at the end");
    assert_eq!(curve.points.last().unwrap().0, end, "the curve ends where the final training ended");
    let updates = std::fs::read_to_string(run.join("final/metrics.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["mean_return"].is_f64())
        .count();
    assert!(updates > 0);
    assert_eq!(curve.points.iter().filter(|p| p.0 > search).count(), updates, "each final update is drawn");
    // The final design's mean action is its own dot at the end, not the search's dashed line's last point.
    assert_eq!(curve.final_eval, Some((end, fin["eval"]["mean_return"].as_f64().unwrap())));
    assert!(curve.eval.iter().all(|p| p.0 <= search), "the dashed line ends with the search");
    let png = dir.path().join("plots/fitness.png");
    ok(nge().args(["plot", run.to_str().unwrap(), train.to_str().unwrap(), "-o", png.to_str().unwrap()]));
    assert!(is_png_with_content(&png));
    let bad = nge().args(["plot", dir.path().to_str().unwrap(), "-o", png.to_str().unwrap()]).output().unwrap();
    assert_eq!(bad.status.code(), Some(1), "a folder that is no run is refused");
}

#[test]
fn render_makes_a_picture_with_mujocos_offscreen_renderer() {
    let dir = tempdir();
    let png = dir.path().join("fish.png");
    ok(nge().args([
        "render",
        assets()[0].to_str().unwrap(),
        "--task",
        "fish",
        "--steps",
        "5",
        "-o",
        png.to_str().unwrap(),
    ]));
    assert!(is_png_with_content(&png));
}

#[test]
fn replay_draws_mesh_geoms_from_the_compiled_model() {
    let dir = tempdir();
    write(
        dir.path(),
        "meshes/tet.obj",
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    );
    let robot = write(
        dir.path(),
        "robot.xml",
        r#"<mujoco><compiler meshdir="meshes"/><asset><mesh name="tet" file="tet.obj"/></asset>
        <worldbody><geom type="plane" size="5 5 0.1"/><body name="torso" pos="0 0 0.3"><freejoint/>
        <geom type="mesh" mesh="tet"/><body name="leg" pos="0.05 0 0"><joint name="hip" axis="0 1 0" range="-30 30"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/></body></body></worldbody>
        <actuator><motor joint="hip" gear="5"/></actuator></mujoco>"#,
    );
    let short = write(dir.path(), "short.toml", "episode_steps = 20\n");
    let out = dir.path().join("mesh.rrd");
    ok(nge()
        .args(["replay", robot.to_str().unwrap(), "--task", "forward", "-o", out.to_str().unwrap()])
        .args(["--task-config", short.to_str().unwrap()]));
    let printed = rerun_cli(&["rrd", "print", "--verbose"], &out);
    assert!(printed.contains("Mesh3D") && printed.contains("Capsules3D"), "meshes and primitives are drawn");
}

#[test]
fn replay_streams_live_to_a_running_viewer_server() {
    let dir = tempdir();
    let saved = dir.path().join("live.rrd");
    let port = 20000 + std::process::id() % 20000;
    // The `rerun` launcher runs the real server as a child: both are in the group ended below.
    let server = Group::spawn(
        Command::new(rerun_exe())
            .args(["--save", saved.to_str().unwrap(), "--port", &port.to_string()])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let t0 = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port as u16)).is_err() {
        assert!(t0.elapsed().as_secs() < 30, "the viewer server did not start");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let o = nge()
        .args(["replay", assets()[0].to_str().unwrap(), "--task", "fish", "--rerun-connect", &url])
        .output()
        .unwrap();
    let streamed = o.status.success() && String::from_utf8_lossy(&o.stdout).contains("streamed");
    std::thread::sleep(std::time::Duration::from_secs(2));
    drop(server);
    assert!(streamed, "nge replay could not stream to the viewer server");
    assert!(
        rerun_cli(&["rrd", "print", "--verbose"], &saved).contains("/creature/geom"),
        "the server received the replay"
    );
}
