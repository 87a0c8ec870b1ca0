//! A policy exported by `nge export --policy-out` runs without nge: `python/nge_policy.py` (numpy
//! and the venv's MuJoCo 3.17 Python) builds the observations, runs the network and steps the robot;
//! its mean actions equal nge's to 1e-5 for 100 steps from the same state, and an episode's return
//! agrees with `nge rollout` of the exported file to 1e-4 relative, for an evolved fish and walker.

mod common;
use common::*;
use nge::mjcf::Document;
use nge::policy::{GraphTensors, checkpoint};
use nge::sim::{Species, TaskConfig, VecEnv};
use std::path::{Path, PathBuf};
use std::process::Command;

fn venv_python() -> PathBuf {
    let home = PathBuf::from(std::env::var("NGE_HOME").unwrap_or_else(|_| "/opt/nge".into()));
    let py = home.join("venv/bin/python");
    assert!(py.is_file(), "{} missing: run scripts/setup.sh", py.display());
    py
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// A short evolution of `task`, its best species exported: (xml, policy folder).
fn evolved(dir: &Path, task: &str) -> (PathBuf, PathBuf) {
    let run = dir.join(format!("{task}-run"));
    ok(nge().args(["evolve", "--task", task, "--population", "3", "--generations", "2", "--workers", "2"]).args([
        "--steps-per-generation",
        "2000",
        "--out",
        run.to_str().unwrap(),
    ]));
    let (xml, pol) = (dir.join(format!("{task}.xml")), dir.join(format!("{task}-policy")));
    ok(nge()
        .args(["export", run.to_str().unwrap(), "--best", "-o", xml.to_str().unwrap()])
        .arg("--policy-out")
        .arg(&pol));
    (xml, pol)
}

/// nge's own mean actions for the first `n` steps of one episode from the initial configuration.
fn nge_actions(xml: &Path, pol: &Path, n: usize) -> Vec<Vec<f32>> {
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pol.join("manifest.json")).unwrap()).unwrap();
    let task: TaskConfig = serde_json::from_value(manifest["task"].clone()).unwrap();
    let task = TaskConfig { own_world: true, reset_noise: 0.0, ..task };
    let species = Species::new(&Document::load(xml).unwrap(), &task).unwrap();
    let (mut trainer, _) = checkpoint::load(pol).unwrap();
    let g = GraphTensors::new(&species.graph, trainer.net.aggregation());
    let mut env = VecEnv::new(&species, &task, 1, 0);
    let h = trainer.net.zero_state(&g, 1);
    let mut out = Vec::new();
    for _ in 0..n {
        let (a, _) = trainer.act(&g, None, &env, &h, false);
        out.push(a.clone());
        env.step(&a);
        if env.terminated[0] || env.truncated[0] {
            break;
        }
    }
    out
}

fn check(task: &str) {
    let dir = tempdir();
    let (xml, pol) = evolved(dir.path(), task);
    assert!(pol.join("policy_mlp.safetensors").is_file(), "the default network exports as an MLP");
    let runner = root().join("python/nge_policy.py");
    let py: serde_json::Value = serde_json::from_str(&ok(Command::new(venv_python())
        .arg(&runner)
        .arg(&xml)
        .arg(&pol)
        .args(["--episodes", "2", "--reset-noise", "0", "--trace", "100", "--json"])))
    .unwrap();
    let ours = nge_actions(&xml, &pol, 100);
    let theirs: Vec<Vec<f64>> = serde_json::from_value(py["trace"].clone()).unwrap();
    assert_eq!(ours.len(), theirs.len(), "{task}: episode lengths differ");
    for (t, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!((*x as f64 - y).abs() < 1e-5, "{task} step {t}: nge {a:?} vs python {b:?}");
        }
    }
    let nz = write(dir.path(), "nz.toml", "reset_noise = 0.0\n");
    let rollout: serde_json::Value = serde_json::from_str(&ok(nge()
        .arg("rollout")
        .arg(&xml)
        .arg("--policy")
        .arg(&pol)
        .args(["--episodes", "2", "--json", "--task-config", nz.to_str().unwrap()])))
    .unwrap();
    let (a, b) = (rollout["returns"][0].as_f64().unwrap(), py["returns"][0].as_f64().unwrap());
    assert!((a - b).abs() <= 1e-4 * a.abs().max(1e-3), "{task}: nge rollout {a} vs python {b}");
    assert_eq!(rollout["lengths"], py["lengths"]);
}

#[test]
fn an_exported_evolved_fish_runs_in_python_as_in_nge() {
    check("fish");
}

#[test]
fn an_exported_evolved_walker_runs_in_python_as_in_nge() {
    check("walker");
}
