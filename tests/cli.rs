//! The commands through the real binary: help and version, check/inspect JSON, flatten, mutate.

mod common;
use common::*;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = nge().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn help_and_version_explain_every_command() {
    let (code, out, _) = run(&["--help"]);
    assert_eq!(code, 0);
    for cmd in ["check", "inspect", "flatten", "mutate", "Examples"] {
        assert!(out.contains(cmd), "--help lacks {cmd}: {out}");
    }
    for cmd in ["check", "inspect", "flatten", "mutate"] {
        let (code, out, _) = run(&[cmd, "--help"]);
        assert_eq!(code, 0);
        assert!(out.contains("Example"), "{cmd} --help has no example: {out}");
    }
    let (code, out, _) = run(&["--version"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("nge ") && out.contains(env!("CARGO_PKG_VERSION")), "{out}");
    let (code, _, err) = run(&["frobnicate"]);
    assert_eq!(code, 2, "clap's usage error: {err}");
}

#[test]
fn check_json_has_the_model_counts() {
    let fish = root().join("assets/fish.xml");
    let (code, out, err) = run(&["check", fish.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["nbody"], 5);
    assert_eq!(v["njnt"], 10);
    assert_eq!(v["nu"], 9);
    assert_eq!(v["ngeom"], 4);
    assert!(v["total_mass"].as_f64().unwrap() > 0.0);
}

#[test]
fn inspect_json_lists_nodes_edges_and_actuators() {
    let walker = root().join("assets/walker.xml");
    let (code, out, err) = run(&["inspect", walker.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let nodes = v["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), 13);
    assert_eq!(nodes[0]["kind"], "root");
    assert!(nodes[1]["attributes"].as_array().unwrap().len() > 4);
    assert_eq!(v["actuators"].as_array().unwrap().len(), 6);
    assert_eq!(v["root_kind"], "planar");
    assert_eq!(v["edges"].as_array().unwrap().len(), 12);
    let (code, text, _) = run(&["inspect", walker.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(text.contains("right_hip") && text.contains("root"), "{text}");
}

#[test]
fn output_into_a_closed_pipe_ends_the_command_without_a_panic() {
    // `nge inspect robot.xml | head -0`: the reader is gone before the first line is written.
    use std::os::unix::process::ExitStatusExt;
    let walker = root().join("assets/walker.xml");
    let mut child = nge()
        .args(["inspect", walker.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "ended by SIGPIPE as other tools are: {:?}", out.status);
}

#[test]
fn flatten_writes_a_standalone_file_that_compiles_the_same() {
    let dir = tempdir();
    write(
        dir.path(),
        "parts/body.xml",
        r#"<mujoco><body name="b" pos="0 0 1"><freejoint/><geom size="0.1"/></body></mujoco>"#,
    );
    let main =
        write(dir.path(), "m.xml", r#"<mujoco><worldbody><include file="parts/body.xml"/></worldbody></mujoco>"#);
    let out = dir.path().join("flat.xml");
    let (code, _, err) = run(&["flatten", main.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(!text.contains("include"));
    let a = run(&["check", main.to_str().unwrap(), "--json"]).1;
    let b = run(&["check", out.to_str().unwrap(), "--json"]).1;
    assert_eq!(a, b);
}

#[test]
fn mutate_writes_a_compiling_robot_for_templates_assets_and_imported_robots() {
    let dir = tempdir();
    let imported = write(
        dir.path(),
        "robot.xml",
        r#"<mujoco>
  <worldbody><body name="torso" pos="0 0 0.5"><freejoint/><geom type="box" size="0.2 0.1 0.05"/>
    <body name="leg" pos="0.2 0 0"><joint name="hip" axis="0 1 0" range="-30 30"/><geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/></body>
  </body></worldbody>
  <actuator><motor joint="hip" gear="20" ctrlrange="-1 1"/></actuator>
</mujoco>"#,
    );
    let inputs = [root().join("assets/cheetah.xml"), root().join("mjcf_templates/fish/world.xml"), imported];
    for (i, input) in inputs.iter().enumerate() {
        let out = dir.path().join(format!("out{i}.xml"));
        let mut args = vec![
            "mutate",
            input.to_str().unwrap(),
            "--op",
            "random",
            "--count",
            "6",
            "--seed",
            "5",
            "-o",
            out.to_str().unwrap(),
            "--json",
        ];
        if i == 1 {
            args.extend(["--task", "fish"]);
        }
        let (code, stdout, err) = run(&args);
        assert_eq!(code, 0, "{}: {err}", input.display());
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(v["mutations"].as_array().unwrap().len(), 6);
        let (code, _, err) = run(&["check", out.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, _, err) = run(&["mutate", "x.xml", "--op", "grow", "-o", "y.xml"]);
    assert_eq!(code, 2, "a usage error");
    assert!(err.contains("unknown --op"), "{err}");
}

#[test]
fn usage_errors_exit_2_and_messages_say_things_once() {
    let dir = tempdir();
    let (code, _, err) = run(&["check", "/no/such/file.xml"]);
    assert_eq!(code, 1);
    assert_eq!(err.matches("No such file or directory").count(), 1, "the OS error once: {err}");
    let fish = root().join("assets/fish.xml");
    let fish = fish.to_str().unwrap();
    let out = dir.path().join("o.xml");
    let out = out.to_str().unwrap();
    for (args, says) in [
        (vec!["rollout", fish, "--task", "swim"], "unknown --task 'swim'"),
        (vec!["mutate", fish, "--op", "add-node", "--mirror", "-o", out], "--mirror applies to --op add-graph"),
        (vec!["train", fish, "--task", "fish", "--steps", "0"], "--steps must be positive"),
        (vec!["rollout", fish, "--task", "fish", "--stochastic"], "--stochastic needs a trained policy"),
        (vec!["train", fish, "--task", "fish", "--epochs", "0"], "--epochs must be in"),
    ] {
        let (code, _, err) = run(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let passive = write(
        dir.path(),
        "passive.xml",
        r#"<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>"#,
    );
    let (code, _, err) = run(&["train", passive.to_str().unwrap(), "--task", "forward", "--steps", "100"]);
    assert_eq!(code, 1);
    assert!(err.contains("no actuator"), "{err}");
}
