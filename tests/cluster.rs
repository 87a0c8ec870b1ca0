//! The cluster executors against real local clusters (no mocks): a single-node Slurm from Debian's
//! packages (`scripts/cluster/slurm-local.sh`) and a local Ray head with one extra worker node
//! (`scripts/cluster/ray-local.sh`), both installed by scripts/setup.sh and started and stopped
//! here. A small evolution with each executor gives generations identical to the local executor's
//! (fitness, lineage, policies); a job killed mid-run is retried and the result is unchanged; a
//! driver killed mid-generation resumes without losing or redoing finished jobs; a bad binary
//! path is a clear error, not a hang.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A local cluster started by one of the scripts, stopped when dropped.
struct Cluster {
    script: PathBuf,
    dir: PathBuf,
    env: Vec<(String, String)>,
}

impl Cluster {
    fn start(script: &str, dir: &Path) -> Cluster {
        let script = root().join("scripts/cluster").join(script);
        let o = Command::new(&script).arg("start").arg(dir).output().unwrap();
        assert!(o.status.success(), "{} start: {}", script.display(), String::from_utf8_lossy(&o.stderr));
        let env = String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter_map(|l| l.split_once('=').map(|(k, v)| (k.to_string(), v.to_string())))
            .collect();
        Cluster { script, dir: dir.to_path_buf(), env }
    }

    fn var(&self, k: &str) -> String {
        self.env.iter().find(|(x, _)| x == k).map(|(_, v)| v.clone()).unwrap_or_default()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(&self.script).arg("stop").arg(&self.dir).status();
    }
}

/// The small search every executor runs: 3 fish, 2 generations, 50-step episodes, one shared
/// policy chain per species (the cluster's default, given so the local run is the same search),
/// every species' policy kept to compare them.
fn search(out: &Path, steps: &str, short: &Path) -> Command {
    let mut c = nge();
    c.args(["evolve", "--task", "fish", "--population", "3", "--envs", "2", "--generations", "2", "--epochs", "1"])
        .args(["--steps-per-generation", steps, "--final-fraction", "0", "--seed", "7", "--shared-chains", "3"])
        .args(["--keep-policies", "all"])
        .arg("--task-config")
        .arg(short)
        .arg("--out")
        .arg(out);
    c
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{c:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// One species as a run recorded it: `generation/id`, fitness, parent, the policy's bytes.
type Outcome = (String, Option<f64>, Option<String>, Vec<u8>);

/// Fitness, parent and the policy's bytes of every species of every generation.
fn outcome(run: &Path) -> Vec<Outcome> {
    let mut out = Vec::new();
    for g in 0..2 {
        let gdir = run.join("generations").join(g.to_string());
        let rec: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(gdir.join("generation.json")).unwrap()).unwrap();
        for s in rec["species"].as_array().unwrap() {
            let id = s["id"].as_str().unwrap().to_string();
            let policy = std::fs::read(gdir.join(&id).join("policy.safetensors")).unwrap_or_default();
            out.push((format!("{g}/{id}"), s["fitness"].as_f64(), s["parent"].as_str().map(str::to_string), policy));
        }
    }
    out
}

fn same(a: &Path, b: &Path) {
    let (x, y) = (outcome(a), outcome(b));
    assert_eq!(x.len(), y.len());
    for (p, q) in x.iter().zip(&y) {
        assert_eq!((&p.0, p.1, &p.2), (&q.0, q.1, &q.2), "{} against {}", a.display(), b.display());
        assert!(p.3 == q.3, "{}: the trained policies differ", p.0);
        assert!(p.1.is_none() || !p.3.is_empty(), "{}: a valid species has its policy", p.0);
    }
}

/// Waits until `pred` holds (or panics after `secs`).
fn wait_for(what: &str, secs: u64, mut pred: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !pred() {
        assert!(t0.elapsed() < Duration::from_secs(secs), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Pids of `nge job run` processes working on jobs below `run`.
fn job_pids(run: &Path) -> Vec<u32> {
    let o = Command::new("pgrep").args(["-f", &format!("job run {}", run.display())]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).lines().filter_map(|l| l.trim().parse().ok()).collect()
}

/// `nge job run` processes of Ray tasks (their folders are the workers' `nge-ray-*` temp dirs).
fn ray_jobs() -> usize {
    let o = Command::new("pgrep").args(["-f", "job run .*nge-ray-"]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).lines().count()
}

/// Results already written in generation 0's unfinished folder.
fn results_in_progress(run: &Path) -> usize {
    let tmp = run.join("generations/.0.tmp");
    std::fs::read_dir(tmp).map_or(0, |rd| rd.flatten().filter(|e| e.path().join("result.json").is_file()).count())
}

fn spawn(c: &mut Command) -> Child {
    c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap()
}

#[test]
fn slurm_runs_match_the_local_executor_survive_killed_jobs_and_resume() {
    let dir = tempdir();
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let slurm = Cluster::start("slurm-local.sh", &dir.path().join("slurm"));
    let conf = slurm.var("SLURM_CONF");
    assert!(!conf.is_empty(), "the script prints SLURM_CONF");
    let local = dir.path().join("local");
    ok(search(&local, "3000", &short).args(["--workers", "1"]));
    // The same search on the cluster.
    let on_slurm = dir.path().join("slurm-run");
    ok(search(&on_slurm, "3000", &short).env("SLURM_CONF", &conf).args(["--executor", "slurm"]));
    same(&local, &on_slurm);
    // A job killed while it runs is submitted again.
    let killed = dir.path().join("slurm-killed");
    let mut driver = spawn(search(&killed, "3000", &short).env("SLURM_CONF", &conf).args(["--executor", "slurm"]));
    wait_for("a running job", 120, || !job_pids(&killed).is_empty());
    let pid = job_pids(&killed)[0];
    assert!(Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap().success());
    let status = driver.wait().unwrap();
    assert!(status.success(), "the run goes on after a killed job");
    same(&local, &killed);
    let again = ["0", "1"].iter().any(|g| killed.join(format!("generations/{g}/.slurm/jobs-1.txt")).is_file());
    assert!(again, "a second array was submitted for the killed job");
    // The driver killed mid-generation: --resume keeps the finished jobs and runs the rest once.
    let resumed = dir.path().join("slurm-resumed");
    let mut driver = spawn(search(&resumed, "3000", &short).env("SLURM_CONF", &conf).args(["--executor", "slurm"]));
    wait_for("a finished job", 120, || results_in_progress(&resumed) >= 1);
    driver.kill().unwrap();
    driver.wait().unwrap();
    let kept = results_in_progress(&resumed);
    let list = resumed.join("generations/.0.tmp/.slurm/jobs-0.txt");
    std::fs::remove_file(&list).unwrap();
    let mut c = nge();
    c.args(["evolve", "--task", "fish", "--resume", "--executor", "slurm", "--out"]).arg(&resumed);
    ok(c.env("SLURM_CONF", &conf));
    same(&local, &resumed);
    let list = resumed.join("generations/0/.slurm/jobs-0.txt");
    let reruns = std::fs::read_to_string(list).map_or(0, |t| t.lines().count());
    assert!(reruns <= 3 - kept, "only unfinished jobs were submitted after the resume ({reruns} of 3, {kept} kept)");
    // Ctrl-C cancels the arrays and says how to go on.
    let stopped = dir.path().join("slurm-interrupted");
    let driver = spawn(search(&stopped, "3000", &short).env("SLURM_CONF", &conf).args(["--executor", "slurm"]));
    wait_for("a running job", 120, || !job_pids(&stopped).is_empty());
    assert!(Command::new("kill").args(["-INT", &driver.id().to_string()]).status().unwrap().success());
    let o = driver.wait_with_output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"), "{}", String::from_utf8_lossy(&o.stderr));
    let queue = || {
        let q = Command::new("squeue").args(["-h", "-o", "%i"]).env("SLURM_CONF", &conf).output().unwrap();
        String::from_utf8_lossy(&q.stdout).trim().to_string()
    };
    wait_for("the cancelled array to leave the queue", 60, || queue().is_empty());
    // A binary the nodes cannot run is a clear error.
    let bad = dir.path().join("bad");
    let o = search(&bad, "100", &short)
        .env("SLURM_CONF", &conf)
        .args(["--executor", "slurm", "--nge-binary", "/nonexistent/nge"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--nge-binary /nonexistent/nge"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn ray_runs_match_the_local_executor_and_survive_a_lost_worker() {
    let dir = tempdir();
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let ray = Cluster::start("ray-local.sh", &dir.path().join("ray"));
    let address = ray.var("RAY_ADDRESS");
    let local = dir.path().join("local");
    ok(search(&local, "3000", &short).args(["--workers", "1"]));
    let on_ray = dir.path().join("ray-run");
    ok(search(&on_ray, "3000", &short).args(["--executor", "ray", "--ray-address", &address]));
    same(&local, &on_ray);
    // The extra worker node stops while jobs run on it: Ray runs them again on the head.
    let lost = dir.path().join("ray-lost");
    let driver = spawn(search(&lost, "3000", &short).args(["--executor", "ray", "--ray-address", &address]));
    wait_for("jobs running on both nodes", 120, || ray_jobs() >= 2);
    let o = Command::new(&ray.script).arg("kill-worker").arg(&ray.dir).output().unwrap();
    assert!(o.status.success());
    let o = driver.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same(&local, &lost);
}

#[test]
fn a_job_file_runs_twice_to_the_same_result_and_bad_ones_are_clear_errors() {
    let dir = tempdir();
    let species = dir.path().join("s00000");
    std::fs::create_dir_all(&species).unwrap();
    std::fs::copy(&assets()[0], species.join("species.xml")).unwrap();
    let task = nge::sim::TaskConfig { episode_steps: 50, ..nge::sim::TaskConfig::named("fish", None).unwrap() };
    let ppo = nge::policy::train::PpoConfig { steps_per_update: 200, envs: 2, epochs: 1, ..Default::default() };
    let job = nge::evolve::Job {
        id: "s00000".into(),
        dir: species.clone(),
        init_policy: None,
        net: nge::policy::net::NetKind::Hyper,
        task,
        ppo,
        steps: 400,
        seed: 5,
        score: Some(nge::evolve::Scoring { episodes: 2, seed: 9 }),
    };
    let file = job.write().unwrap();
    let run = || {
        ok(nge().arg("job").arg("run").arg(&file));
        let mut r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(species.join("result.json")).unwrap()).unwrap();
        r["secs"] = 0.into();
        (r, std::fs::read(species.join("policy.safetensors")).unwrap())
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b, "the same job gives the same result and policy");
    // The fitness is the trained policy's mean action on the scoring episodes, as `nge rollout`
    // measures it; the training return is kept beside it; the scoring's steps are counted.
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let o = nge()
        .args(["rollout", species.join("species.xml").to_str().unwrap(), "--task", "fish", "--episodes", "2"])
        .args(["--seed", "9", "--json", "--task-config", short.to_str().unwrap(), "--policy"])
        .arg(&species)
        .output()
        .unwrap();
    let rollout: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let returns: Vec<f64> = rollout["returns"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    let fitness = a.0["fitness"].as_f64().unwrap();
    assert!((fitness - returns.iter().sum::<f64>() / 2.0).abs() < 1e-6, "{} against {returns:?}", a.0);
    assert!(a.0["train_return"].is_number(), "{}", a.0);
    assert_eq!(a.0["steps"], 400 + 2 * 50, "{}", a.0);
    // What cannot run says which file, and exits non-zero.
    let missing = dir.path().join("nowhere/job.json");
    let o = nge().arg("job").arg("run").arg(&missing).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("nowhere/job.json"));
    let bad = write(dir.path(), "bad.json", "{\"id\": 3}");
    let o = nge().arg("job").arg("run").arg(&bad).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not an nge job"));
    std::fs::remove_file(species.join("species.xml")).unwrap();
    let o = nge().arg("job").arg("run").arg(&file).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("species.xml"));
}
