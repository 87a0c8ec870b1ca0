//! Evolution end to end with real MuJoCo and libtorch, at a tiny scale (short episodes, few
//! species): the run directory, every method, kill -9 and resume, invalid species, the surrogate.

mod common;
use common::*;
use nge::evolve::rundir::Lineage;
use nge::evolve::surrogate::Surrogate;
use nge::evolve::{GenerationRecord, Job, run_job};
use nge::mjcf::mutate::mutate_chain;
use nge::mjcf::{Document, Request};
use nge::policy::train::PpoConfig;
use nge::sim::TaskConfig;
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A fish task with 50-step episodes.
fn short_task(dir: &Path) -> PathBuf {
    write(dir, "short.toml", "episode_steps = 50\n")
}

fn evolve(dir: &Path, out: &str, extra: &[&str]) -> Command {
    let mut c = nge();
    let short = short_task(dir);
    c.args(["evolve", "--task", "fish", "--population", "4", "--envs", "2", "--steps-per-generation", "200"]);
    c.args(["--task-config", short.to_str().unwrap(), "--out", dir.join(out).to_str().unwrap()]);
    c.args(["--minibatch", "100", "--epochs", "2"]);
    if !extra.contains(&"--workers") {
        c.args(["--workers", "2"]);
    }
    if !extra.contains(&"--final-fraction") && !extra.contains(&"--resume") {
        c.args(["--final-fraction", "0"]);
    }
    c.args(extra);
    c
}

fn generations(run: &Path) -> Vec<GenerationRecord> {
    let mut out = Vec::new();
    for g in 0.. {
        let p = run.join("generations").join(g.to_string()).join("generation.json");
        let Ok(text) = std::fs::read_to_string(p) else { break };
        out.push(serde_json::from_str(&text).unwrap());
    }
    out
}

fn ok(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn nge_writes_the_run_directory_with_lineage_and_shared_policies() {
    let dir = tempdir();
    let v: serde_json::Value = serde_json::from_str(&ok(&mut evolve(
        dir.path(),
        "run",
        &["--generations", "3", "--json", "--shared-chains", "0"],
    )))
    .unwrap();
    assert_eq!(v["generations"], 3);
    let run = dir.path().join("run");
    for f in ["run.toml", "design.toml", "start.xml", "genealogy.jsonl", "metrics.jsonl"] {
        assert!(run.join(f).is_file(), "{f} missing");
    }
    let gens = generations(&run);
    assert_eq!(gens.len(), 3);
    for rec in &gens {
        assert_eq!(rec.species.len(), 4);
        for s in &rec.species {
            let d = run.join("generations").join(rec.generation.to_string()).join(&s.id);
            assert!(d.join("species.xml").is_file());
            // By default (--keep-policies best) a generation keeps only its best's policy once
            // the next one is complete; the last keeps every one (resume, final training).
            let kept = rec.generation == gens.len() - 1 || rec.best().is_some_and(|b| b.id == s.id);
            if s.fitness.is_some() {
                assert_eq!(d.join("policy.safetensors").is_file(), kept, "{}", d.display());
                assert!(d.join("stats.json").is_file());
                assert_eq!(s.fitness, s.train_return, "unscored, the fitness is the training return: {s:?}");
                // Only the last generation's optimizer states are kept: nothing reads older ones.
                let last = rec.generation == gens.len() - 1;
                assert_eq!(d.join("optimizer.safetensors").is_file(), last, "{}", d.display());
            }
        }
    }
    let children: Vec<_> = gens[1..].iter().flat_map(|r| &r.species).filter(|s| s.born == s.generation).collect();
    assert!(!children.is_empty(), "each generation after the first has children");
    for c in &children {
        assert!(c.parent.is_some() && c.predicted.is_some(), "nge's children have a parent and a prediction: {c:?}");
        assert_eq!(c.policy_from, c.parent, "a child starts from its parent's policy");
    }
    let survivors: Vec<_> = gens[1..].iter().flat_map(|r| &r.species).filter(|s| s.born < s.generation).collect();
    assert!(!survivors.is_empty(), "each generation after the first has survivors");
    assert!(survivors.iter().all(|s| s.policy_from.as_deref() == Some(s.id.as_str())), "survivors keep training");
    assert!(gens[2].steps_total > gens[1].steps_total && gens[1].steps_total > gens[0].steps_total);
    let genealogy = std::fs::read_to_string(run.join("genealogy.jsonl")).unwrap();
    assert_eq!(genealogy.lines().count(), 12);
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let kinds: Vec<String> = metrics
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["type"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(kinds.iter().filter(|k| *k == "generation").count(), 3);
    assert!(kinds.iter().any(|k| k == "update"));
    let again = evolve(dir.path(), "run", &["--generations", "3"]).output().unwrap();
    assert_eq!(again.status.code(), Some(1), "a second run into the same folder is refused");
    // A species eliminated before the last generation, not its generation's best: its policy is gone.
    let last_seen = |id: &str| gens.iter().rev().find_map(|r| r.species.iter().find(|s| s.id == id).map(|s| (r, s)));
    let all: Vec<_> = gens.iter().flat_map(|r| &r.species).collect();
    let pruned = all.iter().find(|s| {
        let (r, latest) = last_seen(&s.id).unwrap();
        r.generation < gens.len() - 1 && latest.fitness.is_some() && r.best().is_some_and(|b| b.id != s.id)
    });
    let pruned = pruned.expect("a valid species eliminated before the last generation, not its generation's best");
    let export = |id: &str| {
        let xml = dir.path().join(format!("{id}.xml"));
        let pol = dir.path().join(format!("{id}-policy"));
        nge()
            .args(["export", run.to_str().unwrap(), "--species", id, "-o", xml.to_str().unwrap()])
            .args(["--policy-out", pol.to_str().unwrap()])
            .output()
            .unwrap()
    };
    let o = export(&pruned.id);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("--keep-policies"), "the error says why the policy is gone: {err}");
    assert!(export(&gens[0].best().unwrap().id).status.success(), "a generation's best keeps its policy");
}

#[test]
fn keep_policies_all_keeps_every_species_policy() {
    let dir = tempdir();
    ok(&mut evolve(dir.path(), "run", &["--generations", "2", "--keep-policies", "all"]));
    let run = dir.path().join("run");
    let gens = generations(&run);
    let valid: Vec<_> = gens[0].species.iter().filter(|s| s.fitness.is_some()).collect();
    assert!(valid.len() > 1, "{:?}", gens[0]);
    for s in valid {
        let d = run.join("generations/0").join(&s.id);
        assert!(d.join("policy.safetensors").is_file(), "{}", d.display());
        assert!(!d.join("optimizer.safetensors").is_file(), "{}", d.display());
    }
}

#[test]
fn every_baseline_runs_in_the_same_loop() {
    let dir = tempdir();
    for method in ["rgs", "ess-sims", "ess-sims-af", "ess-gm-uc", "ess-bodyshare"] {
        // Each lineage its own policy: the paper's rules of which policy a species starts from.
        ok(&mut evolve(dir.path(), method, &["--generations", "2", "--method", method, "--shared-chains", "0"]));
        let gens = generations(&dir.path().join(method));
        assert_eq!(gens.len(), 2, "{method}");
        let second = &gens[1].species;
        assert!(second.len() >= 2 && second.iter().any(|s| s.born == 1), "{method}: a second generation with children");
        match method {
            "rgs" => assert!(second.iter().all(|s| s.born == 1 && s.parent.is_none() && s.policy_from.is_none())),
            "ess-sims" => assert!(second.iter().all(|s| s.policy_from.is_none()), "ess-sims retrains from scratch"),
            "ess-sims-af" | "ess-gm-uc" => {
                assert!(second.iter().filter(|s| s.born == 1).all(|s| s.policy_from.is_none()));
                assert!(second.iter().filter(|s| s.born == 0).all(|s| s.policy_from.is_some()));
            }
            _ => assert!(second.iter().filter(|s| s.born == 1).all(|s| s.policy_from == s.parent)),
        }
        let predicted = second.iter().any(|s| s.predicted.is_some());
        assert_eq!(predicted, method == "ess-gm-uc", "{method}: only surrogate methods predict");
    }
    ok(&mut evolve(dir.path(), "reset", &["--generations", "3", "--reset-every", "2", "--shared-chains", "0"]));
    let gens = generations(&dir.path().join("reset"));
    assert!(gens[1].species.iter().all(|s| s.policy_from.is_some()), "no reset after generation 0");
    assert!(gens[2].species.iter().all(|s| s.policy_from.is_none()), "every controller reset after generation 1");
}

/// Every file of generations `0..gens` with its bytes, but the optimizer states (which a run
/// prunes from a generation once the next one is complete) and the shared policy's average
/// (`shared/`, which the next generation writes, whole or not at all, when it starts).
fn snapshot(run: &Path, gens: usize) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    for g in 0..gens {
        let root = run.join("generations").join(g.to_string());
        let mut stack = vec![root];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                if e.path().is_dir() {
                    if e.file_name() != "shared" {
                        stack.push(e.path());
                    }
                } else if e.file_name() != "optimizer.safetensors" {
                    files.push((e.path(), std::fs::read(e.path()).unwrap()));
                }
            }
        }
    }
    files.sort();
    files
}

#[test]
fn a_run_killed_mid_generation_resumes_and_loses_nothing_and_a_second_process_is_refused() {
    let dir = tempdir();
    let run = dir.path().join("run");
    let mut child = evolve(dir.path(), "run", &["--generations", "6"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    loop {
        let done = generations(&run).len();
        let busy = run.join("generations").join(format!(".{done}.tmp")).is_dir();
        if done >= 2 && busy {
            break;
        }
        assert!(t0.elapsed().as_secs() < 300, "the run did not progress");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it could be killed");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // A second process on the same run is refused while the first runs, naming its pid.
    let second = evolve(dir.path(), "run", &["--resume"]).output().unwrap();
    let said = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{said}");
    assert!(said.contains(&format!("in use by process {}", child.id())), "{said}");
    std::thread::sleep(std::time::Duration::from_millis(300));
    // kill -9: the OS releases the lock with the process.
    child.kill().unwrap();
    child.wait().unwrap();
    let done = generations(&run).len();
    let before = snapshot(&run, done);
    let genealogy: Vec<String> =
        std::fs::read_to_string(run.join("genealogy.jsonl")).unwrap().lines().map(str::to_string).collect();
    ok(&mut evolve(dir.path(), "run", &["--resume"]));
    assert_eq!(generations(&run).len(), 6);
    let now = snapshot(&run, done);
    let changed: Vec<&PathBuf> = now.iter().filter(|f| !before.contains(f)).map(|(p, _)| p).collect();
    // Only what a later generation prunes is gone: the policies of the last complete
    // generation's species but its best (--keep-policies best).
    let gens = generations(&run);
    let pruned = |p: &Path| {
        let (sid, g) = (p.parent().unwrap(), p.parent().unwrap().parent().unwrap());
        let rec = &gens[g.file_name().unwrap().to_str().unwrap().parse::<usize>().unwrap()];
        p.file_name().unwrap() == "policy.safetensors"
            && rec.best().is_none_or(|b| sid.file_name().unwrap() != b.id.as_str())
    };
    let gone: Vec<&PathBuf> = before.iter().filter(|f| !now.contains(f) && !pruned(&f.0)).map(|(p, _)| p).collect();
    assert!(
        changed.is_empty() && gone.is_empty(),
        "complete generations are untouched by resume: {changed:?} {gone:?}"
    );
    let after: Vec<String> =
        std::fs::read_to_string(run.join("genealogy.jsonl")).unwrap().lines().map(str::to_string).collect();
    assert_eq!(after.len(), 6 * 4, "one genealogy line per species and generation, none doubled");
    // Lines of complete generations written before the kill (a line cut by the kill is repaired).
    let complete = |l: &String| {
        serde_json::from_str::<serde_json::Value>(l)
            .ok()
            .and_then(|v| v["generation"].as_u64())
            .is_some_and(|g| (g as usize) < done)
    };
    let kept: Vec<&String> = genealogy.iter().filter(|l| complete(l)).collect();
    assert_eq!(after[..kept.len()].iter().collect::<Vec<_>>(), kept, "lineage written before the kill is kept");
    assert!(
        !run.join("generations")
            .read_dir()
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
    );
}

#[test]
fn an_exploding_robot_is_invalid_with_a_reason_and_finetune_goes_on() {
    let dir = tempdir();
    let robot = write(
        dir.path(),
        "bad.xml",
        r#"<mujoco><option timestep="0.05"/><worldbody><body name="torso"><freejoint/>
        <geom type="sphere" size="0.1" mass="1"/>
        <body name="arm" pos="0.1 0 0"><joint name="j" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="0.0001"/></body></body></worldbody>
        <actuator><motor joint="j" gear="1e7"/></actuator></mujoco>"#,
    );
    let task = TaskConfig { episode_steps: 50, ..TaskConfig::named("forward", None).unwrap() };
    let job_dir = dir.path().join("job");
    std::fs::create_dir_all(&job_dir).unwrap();
    std::fs::copy(&robot, job_dir.join("species.xml")).unwrap();
    let job = Job {
        id: "s0".into(),
        dir: job_dir,
        init_policy: None,
        net: nge::policy::net::NetKind::Hyper,
        task,
        ppo: PpoConfig { envs: 2, steps_per_update: 100, epochs: 1, ..PpoConfig::default() },
        steps: 200,
        seed: 0,
        score: None,
    };
    let r = run_job(&job);
    assert!(r.fitness == f64::NEG_INFINITY && r.invalid.is_some(), "{r:?}");
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let o = nge()
        .args(["finetune", robot.to_str().unwrap(), "--task", "forward", "--population", "3", "--envs", "2"])
        .args(["--steps-per-generation", "100", "--generations", "2", "--epochs", "1"])
        .args(["--task-config", short.to_str().unwrap(), "--out", dir.path().join("ft").to_str().unwrap()])
        .output()
        .unwrap();
    let gens = generations(&dir.path().join("ft"));
    assert_eq!(gens.len(), 2, "the run goes on through invalid species: {}", String::from_utf8_lossy(&o.stderr));
    assert!(gens[0].species.iter().any(|s| s.invalid.is_some()));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
}

#[test]
fn finetune_starts_from_the_users_robot_and_keep_topology_only_perturbs() {
    let dir = tempdir();
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let out = dir.path().join("ft");
    ok(nge()
        .args(["finetune", assets()[2].to_str().unwrap(), "--task", "cheetah", "--keep-topology", "--population", "3"])
        .args(["--envs", "2", "--steps-per-generation", "100", "--generations", "2", "--epochs", "1"])
        .args(["--task-config", short.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let gens = generations(&out);
    assert_eq!(gens[0].species[0].mutation, Lineage::Start);
    // Bodies that differ only in their attributes share one chain (two for a changing topology).
    let toml = std::fs::read_to_string(out.join("run.toml")).unwrap();
    assert!(toml.contains("shared_chains = 1\n"), "{toml}");
    let free =
        std::fs::read_to_string(small_finetune(dir.path(), "free", &["--keep-topology", "false"]).join("run.toml"));
    assert!(free.unwrap().contains("shared_chains = 2\n"));
    let nodes = |g: usize, id: &str| {
        let d = Document::load(&out.join("generations").join(g.to_string()).join(id).join("species.xml")).unwrap();
        d.root().descendants().into_iter().filter(|e| e.tag() == "body").count()
    };
    let start = nodes(0, &gens[0].species[0].id);
    for rec in &gens {
        for s in &rec.species {
            assert_eq!(nodes(rec.generation, &s.id), start, "{s:?} keeps the topology");
            let perturbed = matches!(s.mutation, Lineage::Mutated { op: nge::mjcf::Op::PertGraph, .. });
            assert!(s.mutation == Lineage::Start || perturbed, "{}", s.mutation);
        }
    }
}

/// A 5-generation fine-tuning of the cheetah asset into `dir/out`: 3 species, two of them
/// eliminated each generation, 50-step episodes.
fn small_finetune(dir: &Path, out: &str, extra: &[&str]) -> PathBuf {
    small_finetune_of(dir, &assets()[2], "cheetah", out, extra)
}

/// A small fine-tuning of `robot` on `task` in `dir/out`.
fn small_finetune_of(dir: &Path, robot: &Path, task: &str, out: &str, extra: &[&str]) -> PathBuf {
    let short = write(dir, "short.toml", "episode_steps = 50\n");
    let run = dir.join(out);
    ok(nge()
        .args(["finetune", robot.to_str().unwrap(), "--task", task, "--population", "3"])
        .args(["--eliminate", "0.67", "--envs", "2", "--steps-per-generation", "100", "--generations", "5"])
        .args(["--epochs", "1", "--final-fraction", "0", "--task-config", short.to_str().unwrap()])
        .args(["--out", run.to_str().unwrap()])
        .args(extra));
    run
}

#[test]
fn finetune_keep_start_keeps_the_users_robot_in_every_generation() {
    let dir = tempdir();
    let out = small_finetune(dir.path(), "ft", &[]);
    let toml = std::fs::read_to_string(out.join("run.toml")).unwrap();
    assert!(toml.contains("keep_start = true") && toml.contains("keep_topology = true"), "the defaults: {toml}");
    let start = &generations(&out)[0].species[0];
    assert_eq!(start.mutation, Lineage::Start);
    // Two of three species go each generation; the start stays (the default).
    for rec in generations(&out) {
        assert!(rec.species.iter().any(|s| s.id == start.id && s.mutation == Lineage::Start), "{rec:?}");
    }
    // With --keep-start false it competes like any species: this seed's goes after generation 0.
    let free = small_finetune(dir.path(), "free", &["--keep-start", "false"]);
    assert!(std::fs::read_to_string(free.join("run.toml")).unwrap().contains("keep_start = false"));
    let kept = generations(&free).iter().filter(|r| r.species.iter().any(|s| s.id == start.id)).count();
    assert!(kept < 5, "the start is not kept without --keep-start: in {kept} of 5 generations");
}

#[test]
fn a_finetunings_screening_gives_the_users_robot_its_place_beside_the_best() {
    let dir = tempdir();
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    // A fine-tuning screening two designs; its last generation ranked by fitness and its record.
    let screened = |out: &str, extra: &[&str]| {
        let run = dir.path().join(out);
        ok(nge()
            .args(["finetune", assets()[2].to_str().unwrap(), "--task", "cheetah", "--population", "5"])
            .args(["--eliminate", "0.4", "--envs", "2", "--steps-per-generation", "100", "--generations", "4"])
            .args(["--epochs", "1", "--final-fraction", "0.5", "--final-candidates", "2", "--seed", "3"])
            .args(["--task-config", short.to_str().unwrap(), "--out", run.to_str().unwrap()])
            .args(extra));
        let mut ranked: Vec<_> =
            generations(&run).pop().unwrap().species.into_iter().filter(|s| s.fitness.is_some()).collect();
        ranked.sort_by(|a, b| b.fitness.partial_cmp(&a.fitness).unwrap());
        let f: nge::evolve::FinalRecord =
            serde_json::from_str(&std::fs::read_to_string(run.join("final/final.json")).unwrap()).unwrap();
        (ranked, f)
    };
    let (ranked, f) = screened("ft", &[]);
    let start = ranked.iter().position(|s| s.mutation == Lineage::Start).expect("the start is kept");
    assert!(start > 1, "this seed's start ranks below the two best: {ranked:?}");
    let ids: Vec<&str> = f.screened.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, [ranked[0].id.as_str(), ranked[start].id.as_str()], "the best, then the user's robot");
    assert!(f.screened.iter().all(|c| c.steps > 0 && c.eval.is_some()), "{f:?}");
    // Without a kept start the screening is the best two by fitness.
    let (ranked, f) = screened("free", &["--keep-start", "false"]);
    let ids: Vec<&str> = f.screened.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, [ranked[0].id.as_str(), ranked[1].id.as_str()]);
}

#[test]
fn finetuning_a_stronger_robot_than_the_template_allows_keeps_its_strength() {
    let dir = tempdir();
    // The walker asset with motors of gear 100, as gymnasium's Walker2d has, and knees 170
    // degrees wide: beyond the walker template's gear 20-40 and its fine-tuning's hinge widths
    // 30-120 (`finetune_joint_range_deg`; 90-150 to grow from scratch).
    let hand = std::fs::read_to_string(&assets()[1]).unwrap();
    let strong = hand.replace("gear=\"35\"", "gear=\"100\"").replace("gear=\"30\"", "gear=\"100\"");
    let strong = strong.replace("range=\"0 120\"", "range=\"0 170\"");
    assert!(!strong.contains("gear=\"3") && strong.contains("0 170"), "the asset changed: {strong}");
    let robot = write(dir.path(), "strong-walker.xml", &strong);
    let o = nge()
        .args(["finetune", robot.to_str().unwrap(), "--task", "walker", "--population", "3", "--eliminate", "0.67"])
        .args(["--envs", "2", "--steps-per-generation", "100", "--generations", "5", "--epochs", "1"])
        .args(["--final-fraction", "0", "--out", dir.path().join("ft").to_str().unwrap()])
        .args(["--task-config", write(dir.path(), "short.toml", "episode_steps = 50\n").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("gear [20.0, 40.0] to [20.0, 100.0]") && err.contains("[30.0, 170.0]"), "{err}");
    let space = std::fs::read_to_string(dir.path().join("ft/design.toml")).unwrap();
    assert!(space.contains("gear = [20.0, 100.0]") && space.contains("joint_range_deg = [30.0, 170.0]"), "{space}");
    // Pert-Graph's small steps (σ 0.05) move each gear a little from 100; a template's bound
    // would clamp a perturbed limb's to 40.
    let run = dir.path().join("ft");
    let mut perturbed = 0;
    for rec in generations(&run) {
        for s in &rec.species {
            let xml = std::fs::read_to_string(run.join(format!("generations/{}/{}/species.xml", rec.generation, s.id)));
            let doc = Document::parse_str(&xml.unwrap(), "species.xml").unwrap();
            let gears: Vec<f64> = doc
                .root()
                .descendants()
                .into_iter()
                .filter(|e| e.tag() == "motor")
                .filter_map(|e| e.attr("gear").and_then(|g| g.parse().ok()))
                .collect();
            assert_eq!(gears.len(), 6, "{}", s.id);
            assert!(gears.iter().all(|g| *g > 60.0), "{}: gears {gears:?}", s.id);
            perturbed += gears.iter().any(|g| *g != 100.0) as usize;
        }
    }
    assert!(perturbed > 0, "no species had a gear perturbed");
}

#[test]
fn finetuning_with_a_space_file_draws_hinges_within_its_finetuning_bound() {
    // The walker template's design.toml given with --space: 90-150 to grow, 30-120 to fine-tune.
    let dir = tempdir();
    let text = std::fs::read_to_string(root().join("mjcf_templates/walker/design.toml")).unwrap();
    assert!(text.contains("finetune_joint_range_deg = [30.0, 120.0]"), "{text}");
    let space = write(dir.path(), "space.toml", &text);
    let o = nge()
        .args(["finetune", assets()[1].to_str().unwrap(), "--task", "walker", "--space", space.to_str().unwrap()])
        .args(["--population", "2", "--envs", "1", "--steps-per-generation", "100", "--generations", "1"])
        .args(["--epochs", "1", "--final-fraction", "0", "--out", dir.path().join("ft").to_str().unwrap()])
        .args(["--task-config", write(dir.path(), "short.toml", "episode_steps = 50\n").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resolved = std::fs::read_to_string(dir.path().join("ft/design.toml")).unwrap();
    assert!(!resolved.contains("joint_range_deg = [90.0, 150.0]"), "{resolved}");
    assert!(resolved.contains("\njoint_range_deg = [30.0, 120.0]"), "{resolved}");
}

#[test]
fn a_spaces_finetune_sigma_replaces_the_fast_presets_and_a_bad_one_is_refused() {
    let dir = tempdir();
    let sigma_of = |out: &Path| {
        let space = std::fs::read_to_string(out.join("design.toml")).unwrap();
        let line = space.lines().find(|l| l.starts_with("pert_sigma = ")).map(str::to_owned);
        line.unwrap_or_else(|| panic!("no pert_sigma in {space}"))
    };
    // The fish template fine-tunes with its own 0.1, not the fast preset's 0.05.
    let fish = small_finetune_of(dir.path(), &assets()[0], "fish", "fish", &[]);
    assert_eq!(sigma_of(&fish), "pert_sigma = 0.1");
    let given = small_finetune_of(dir.path(), &assets()[0], "fish", "fish-given", &["--pert-sigma", "0.05"]);
    assert_eq!(sigma_of(&given), "pert_sigma = 0.05", "--pert-sigma overrides the space's");
    // A space given with its own finetune_pert_sigma: used under the fast preset, not the reference.
    let cheetah = std::fs::read_to_string(root().join("mjcf_templates/cheetah/design.toml")).unwrap();
    let with = |v: &str| cheetah.replace("[mutation]\n", &format!("[mutation]\nfinetune_pert_sigma = {v}\n"));
    let space = write(dir.path(), "ft02.toml", &with("0.2"));
    let own = small_finetune(dir.path(), "own", &["--space", space.to_str().unwrap()]);
    assert_eq!(sigma_of(&own), "pert_sigma = 0.2");
    let reference = small_finetune(dir.path(), "ref", &["--space", space.to_str().unwrap(), "--preset", "reference"]);
    assert_eq!(sigma_of(&reference), "pert_sigma = 0.1", "the reference preset keeps the space's pert_sigma");
    let bad = write(dir.path(), "ft3.toml", &with("3.0"));
    let o = nge()
        .args(["finetune", assets()[2].to_str().unwrap(), "--task", "cheetah", "--space", bad.to_str().unwrap()])
        .args(["--out", dir.path().join("bad").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("finetune_pert_sigma 3 must be in 0..=1"), "{err}");
}

#[test]
fn pert_sigma_replaces_the_design_spaces_fine_tuning_defaults_to_half_and_a_bad_one_is_a_usage_error() {
    let dir = tempdir();
    let space_of = |out: &Path| std::fs::read_to_string(out.join("design.toml")).unwrap();
    let space = space_of(&small_finetune(dir.path(), "sigma", &["--pert-sigma", "0.05"]));
    assert!(space.contains("pert_sigma = 0.05\n"), "the run keeps the σ it searched with: {space}");
    // The fast preset fine-tunes in the template's space with σ 0.05; a space given keeps its own.
    assert!(space_of(&small_finetune(dir.path(), "default", &[])).contains("pert_sigma = 0.05\n"));
    let template = root().join("mjcf_templates/cheetah/design.toml");
    let own = small_finetune(dir.path(), "own", &["--space", template.to_str().unwrap()]);
    assert!(space_of(&own).contains("pert_sigma = 0.1\n"), "{}", space_of(&own));
    for bad in ["nan", "-0.1", "3"] {
        let o = nge()
            .args(["finetune", assets()[2].to_str().unwrap(), "--task", "cheetah", &format!("--pert-sigma={bad}")])
            .args(["--out", dir.path().join(format!("bad{bad}")).to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--pert-sigma {bad}: {err}");
        assert!(err.contains("--pert-sigma") && err.contains("pert_sigma"), "{err}");
    }
}

#[test]
fn the_surrogate_learns_to_rank_graphs_by_a_function_of_their_shape() {
    tch::manual_seed(0);
    let tpl = nge::templates::get("fish").unwrap();
    let (space, root) = (tpl.space().unwrap(), tpl.document().unwrap());
    let task = TaskConfig::named("fish", None).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut graphs = Vec::new();
    for i in 0..60 {
        let req = Request { op: Some(nge::mjcf::Op::AddNode), ..Default::default() };
        let (doc, _) = mutate_chain(&root, &space, req, 1 + i % 6, &mut rng).unwrap();
        let g = nge::evolve::run::graph_tensors(&doc, &task).unwrap();
        let bodies = g.counts[1] as f64;
        graphs.push((g, 10.0 * bodies));
    }
    let (train, test) = graphs.split_at(45);
    let mut s = Surrogate::new();
    let data: Vec<_> = train.iter().map(|(g, y)| (g, *y)).collect();
    let loss = s.fit(&data, 400);
    assert!(loss.is_finite());
    let tests: Vec<_> = test.iter().map(|(g, _)| g.shallow_copy()).collect();
    let pred = s.predict(&tests, None);
    let truth: Vec<f64> = test.iter().map(|t| t.1).collect();
    let mut agree = 0;
    let mut pairs = 0;
    for i in 0..pred.len() {
        for j in 0..pred.len() {
            if truth[i] > truth[j] {
                pairs += 1;
                agree += (pred[i] > pred[j]) as usize;
            }
        }
    }
    assert!(agree as f64 > 0.8 * pairs as f64, "ranked {agree} of {pairs} pairs right: {pred:?} vs {truth:?}");
    let m1 = s.predict(&tests, Some(&Surrogate::sample_mask()));
    assert!(m1.iter().zip(&pred).any(|(a, b)| (a - b).abs() > 1e-9), "a dropout mask changes predictions");
    // Its weights read back into a fresh surrogate predict the same (a fit of no steps sets the
    // targets' statistics, which a warm fit recomputes from its data anyway).
    let dir = tempdir();
    let path = dir.path().join("surrogate.safetensors");
    s.save(&path).unwrap();
    let mut back = Surrogate::new();
    back.load(&path).unwrap();
    back.fit(&data, 0);
    assert_eq!(back.predict(&tests, None), pred);
}

#[test]
fn a_robot_no_mutation_applies_to_competes_as_copies() {
    let dir = tempdir();
    let cart = write(dir.path(), "cart.xml", SLIDING_CART);
    let short = short_task(dir.path());
    let out = dir.path().join("ft");
    ok(nge()
        .args(["finetune", cart.to_str().unwrap(), "--task", "forward", "--keep-topology", "--population", "3"])
        .args(["--envs", "2", "--steps-per-generation", "100", "--generations", "2", "--epochs", "1"])
        .args(["--task-config", short.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let gens = generations(&out);
    let species: Vec<_> = gens.iter().flat_map(|r| &r.species).collect();
    assert_eq!((gens.len(), species.len()), (2, 6), "two generations of three species");
    assert!(species.iter().all(|s| matches!(s.mutation, Lineage::Start | Lineage::Copy)), "{species:?}");
}

#[test]
fn an_ordinary_mjcf_quadruped_trains_and_evolves_in_its_own_world() {
    let dir = tempdir();
    let ant = root().join("assets/ant.xml");
    let short = short_task(dir.path());
    let train = dir.path().join("train");
    ok(nge()
        .args(["train", ant.to_str().unwrap(), "--task", "forward", "--axis", "x", "--steps", "400"])
        .args(["--steps-per-update", "200", "--envs", "2", "--task-config", short.to_str().unwrap()])
        .args(["--out", train.to_str().unwrap()]));
    assert!(train.join("policy.safetensors").is_file());
    let out = dir.path().join("ft");
    ok(nge()
        .args(["finetune", ant.to_str().unwrap(), "--task", "forward", "--population", "3", "--envs", "2"])
        .args(["--steps-per-generation", "100", "--generations", "2", "--epochs", "1"])
        .args(["--task-config", short.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    let gens = generations(&out);
    assert_eq!(gens.len(), 2);
    assert!(
        gens[0].species.iter().any(|s| matches!(s.mutation, Lineage::Mutated { .. })),
        "the inferred space mutates"
    );
    assert!(gens.iter().flat_map(|r| &r.species).any(|s| s.fitness.is_some()));
}

#[test]
fn presets_set_every_default_and_flags_override_them() {
    let dir = tempdir();
    let run = |out: &str, extra: &[&str]| -> toml::Table {
        let mut c = nge();
        c.args(["evolve", "--task", "fish", "--generations", "1", "--workers", "2", "--out"]);
        c.arg(dir.path().join(out)).args(extra);
        ok(&mut c);
        toml::from_str(&std::fs::read_to_string(dir.path().join(out).join("run.toml")).unwrap()).unwrap()
    };
    // The default preset (fast), made small by flags; the axis flag reaches the task.
    let fast = run("fast", &["--population", "3", "--axis", "x"]);
    assert_eq!(fast["population"].as_integer(), Some(3));
    assert_eq!(fast["task"]["episode_steps"].as_integer(), Some(250));
    assert_eq!(fast["task"]["axis"].as_str(), Some("x"));
    assert_eq!(fast["ppo"]["minibatch"].as_integer(), Some(512));
    assert_eq!(fast["ppo"]["envs"].as_integer(), Some(4));
    assert_eq!(fast["steps_per_generation"].as_integer(), Some(2000));
    assert!(fast.get("net").is_none(), "nge's own network: the hypernetwork");
    assert_eq!(fast["final_fraction"].as_float(), Some(0.5), "half the budget trains the best design");
    assert_eq!(fast["fitness_episodes"].as_integer(), Some(0), "the paper's amortized fitness");
    assert_eq!(fast["shared_chains"].as_integer(), Some(2), "nge's species share one policy along 2 chains");
    let gens = generations(&dir.path().join("fast"));
    let eval = gens[0].best_eval.as_ref().expect("the best species is evaluated with its mean action");
    assert_eq!(eval.returns.len(), 2);
    assert_eq!(Some(eval.id.as_str()), gens[0].best().map(|b| b.id.as_str()));
    // The reference preset: NerveNet++, the reference's PPO and episodes.
    let short = write(dir.path(), "short.toml", "episode_steps = 50\n");
    let short = short.to_str().unwrap();
    let small = ["--population", "3", "--envs", "2", "--steps-per-generation", "100", "--task-config", short];
    let reference = run("reference", &[&["--preset", "reference"][..], &small].concat());
    assert_eq!(reference["net"].as_str(), Some("nervenet"));
    assert_eq!(reference["ppo"]["minibatch"].as_integer(), Some(64));
    assert_eq!(reference["ppo"]["epochs"].as_integer(), Some(10));
    assert_eq!(reference["task"]["episode_steps"].as_integer(), Some(50), "the file overrides the preset");
    assert_eq!(reference["final_fraction"].as_float(), Some(0.0));
    assert_eq!(reference["fitness_episodes"].as_integer(), Some(0));
    assert_eq!(reference["shared_chains"].as_integer(), Some(0), "the paper's policy sharing along lineages");
    let sims = run("sims", &[&["--method", "ess-sims"][..], &small].concat());
    assert_eq!(sims["shared_chains"].as_integer(), Some(0), "a baseline keeps its own rules");
    // Scored species: the fitness is a mean-action score, the training return kept beside it,
    // the scoring's episodes counted in the generation's steps.
    let scored = run("scored", &[&["--fitness-episodes", "2"][..], &small].concat());
    assert_eq!(scored["fitness_episodes"].as_integer(), Some(2));
    let first = &generations(&dir.path().join("scored"))[0];
    let trained: usize = 3 * 100;
    assert_eq!(
        first.steps as usize,
        trained + first.species.iter().filter(|s| s.fitness.is_some()).count() * 2 * 50 + 2 * 50
    );
    assert!(first.species.iter().all(|s| s.fitness.is_none() || s.train_return.is_some()));
}

#[test]
fn the_best_design_is_trained_with_the_rest_of_the_budget_and_exported() {
    let dir = tempdir();
    let run = dir.path().join("run");
    let args = ["--budget-steps", "4000", "--final-fraction", "0.5", "--json"];
    let v: serde_json::Value = serde_json::from_str(&ok(&mut evolve(dir.path(), "run", &args))).unwrap();
    let gens = generations(&run);
    let last = gens.last().unwrap();
    assert!(last.steps_total >= 2000 && gens.len() >= 2, "the search used its half of the budget");
    let f: nge::evolve::FinalRecord =
        serde_json::from_str(&std::fs::read_to_string(run.join("final/final.json")).unwrap()).unwrap();
    assert!(f.complete() && f.stopped.is_none(), "{f:?}");
    assert_eq!(f.target_steps as u64, 4000 - last.steps_total, "the final training gets the rest of the budget");
    assert_eq!(f.steps, f.target_steps);
    assert_eq!((f.id.as_str(), f.generation), (last.best().unwrap().id.as_str(), last.generation));
    assert!(f.base_steps > 0, "it continues from the species' own trained policy");
    let eval = f.eval.as_ref().expect("the final design's mean action is evaluated");
    assert!(eval.returns.len() >= nge::evolve::FINAL_EVAL_EPISODES && eval.mean_return.is_finite());
    assert_eq!(v["final"]["steps"].as_u64(), Some(f.steps as u64));
    assert_eq!(v["steps"].as_u64(), Some(last.steps_total + f.steps as u64));
    // The policy in final/ carries the steps of both phases.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("final/stats.json")).unwrap()).unwrap();
    assert_eq!(stats["steps"].as_u64(), Some((f.base_steps + f.steps) as u64));
    let metrics = std::fs::read_to_string(run.join("final/metrics.jsonl")).unwrap();
    let last_steps =
        metrics.lines().last().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["steps"].clone());
    assert_eq!(last_steps.and_then(|v| v.as_u64()), Some(f.steps as u64), "{metrics}");
    // A resumed finished run changes nothing.
    let before = std::fs::read(run.join("final/final.json")).unwrap();
    ok(&mut evolve(dir.path(), "run", &["--resume"]));
    assert_eq!(std::fs::read(run.join("final/final.json")).unwrap(), before);
    // Export takes the design of the final training, with its policy.
    let out = dir.path().join("robot.xml");
    let pol = dir.path().join("policy");
    let said = ok(nge()
        .args(["export", run.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--policy-out", pol.to_str().unwrap()]));
    assert!(said.contains("final training"), "{said}");
    assert_eq!(
        std::fs::read(pol.join("policy.safetensors")).unwrap(),
        std::fs::read(run.join("final/policy.safetensors")).unwrap()
    );
}

#[test]
fn the_final_training_screens_the_best_designs_and_trains_the_one_that_learns_best() {
    let dir = tempdir();
    let run = dir.path().join("run");
    let args = ["--budget-steps", "6000", "--final-fraction", "0.5", "--final-candidates", "3", "--json"];
    let v: serde_json::Value = serde_json::from_str(&ok(&mut evolve(dir.path(), "run", &args))).unwrap();
    let gens = generations(&run);
    let last = gens.last().unwrap();
    let read = || -> nge::evolve::FinalRecord {
        serde_json::from_str(&std::fs::read_to_string(run.join("final/final.json")).unwrap()).unwrap()
    };
    let f = read();
    assert!(f.complete() && f.stopped.is_none(), "{f:?}");
    // The candidates are the generation's best by fitness, best first.
    let mut ranked: Vec<_> = last.species.iter().filter(|s| s.fitness.is_some()).collect();
    ranked.sort_by(|a, b| b.fitness.partial_cmp(&a.fitness).unwrap());
    let ids: Vec<&str> = f.screened.iter().map(|c| c.id.as_str()).collect();
    let best: Vec<&str> = ranked.iter().take(3).map(|s| s.id.as_str()).collect();
    assert_eq!(ids, best, "{f:?}");
    // Each trained an equal share of a fifth of the phase, from its own search policy.
    let phase = 6000 - last.steps_total as usize;
    for c in &f.screened {
        assert!(c.steps > 0 && c.steps.abs_diff(phase / 5 / 3) <= 2 * 2, "{c:?}");
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("screen").join(&c.id).join("stats.json")).unwrap())
                .unwrap();
        let own: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join(format!("generations/{}/{}/stats.json", last.generation, c.id))).unwrap(),
        )
        .unwrap();
        assert_eq!(stats["steps"].as_u64().unwrap(), own["steps"].as_u64().unwrap() + c.steps as u64);
        assert!(c.eval.is_some_and(f64::is_finite) && c.eval_steps > 0, "{c:?}");
    }
    // The winner is the candidate whose mean action was best, trained on with the rest.
    let won = f.screened.iter().max_by(|a, b| a.eval.partial_cmp(&b.eval).unwrap()).unwrap();
    assert_eq!(f.id, won.id);
    assert_eq!(
        f.base_steps,
        f.screened.iter().find(|c| c.id == f.id).unwrap().steps + {
            let own: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run.join(format!("generations/{}/{}/stats.json", last.generation, f.id)))
                    .unwrap(),
            )
            .unwrap();
            own["steps"].as_u64().unwrap() as usize
        }
    );
    assert_eq!(f.target_steps, phase - f.screen_steps(), "the screening is paid from the phase's steps");
    assert_eq!(v["steps"].as_u64(), Some(6000), "search, screening and final training use the budget exactly");
    // A run killed during the screening resumes it: finished candidates are kept, the rest run.
    let kept = std::fs::read(run.join("screen").join(&f.screened[0].id).join("result.json")).unwrap();
    std::fs::remove_dir_all(run.join("final")).unwrap();
    std::fs::remove_file(run.join("screen").join(&f.screened[1].id).join("result.json")).unwrap();
    ok(&mut evolve(dir.path(), "run", &["--resume"]));
    assert_eq!(std::fs::read(run.join("screen").join(&f.screened[0].id).join("result.json")).unwrap(), kept);
    let again = read();
    assert!(again.complete() && again.screened.len() == 3, "{again:?}");
    assert_eq!(again.screened[0], f.screened[0]);
}

#[test]
fn the_surrogate_fits_on_from_the_last_selection_and_a_resumed_run_predicts_the_same() {
    let dir = tempdir();
    // One worker: training is then the same to the bit in both runs.
    ok(&mut evolve(dir.path(), "whole", &["--generations", "4", "--workers", "1"]));
    ok(&mut evolve(dir.path(), "halves", &["--generations", "2", "--workers", "1"]));
    ok(&mut evolve(dir.path(), "halves", &["--resume", "--generations", "4", "--workers", "1"]));
    let (whole, halves) = (dir.path().join("whole"), dir.path().join("halves"));
    // Every selection but the one after the last generation left its weights for the next.
    for g in 0..3 {
        assert!(whole.join(format!("surrogate/after-{g}.safetensors")).is_file(), "generation {g}");
    }
    assert!(!whole.join("surrogate/after-3.safetensors").exists());
    // In the safetensors format (a little-endian header length, then a JSON header), which the
    // next selection reads back; libtorch's own format would make every fit a cold one.
    let bytes = std::fs::read(whole.join("surrogate/after-1.safetensors")).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).expect("a safetensors header");
    assert!(header.as_object().is_some_and(|o| o.keys().any(|k| k.contains("gru"))), "{header}");
    // The selection after generation 1 fitted from generation 0's weights: in the resumed run
    // they were read back from disk, and its children got the same predictions.
    let predictions = |run: &Path| -> Vec<(String, Option<f64>)> {
        generations(run).iter().flat_map(|r| r.species.iter().map(|s| (s.id.clone(), s.predicted))).collect()
    };
    let p = predictions(&whole);
    assert!(p.iter().filter(|(_, x)| x.is_some()).count() >= 3, "{p:?}");
    assert_eq!(p, predictions(&halves));
}

#[test]
fn lineage_is_typed_in_records_and_reads_the_text_of_older_runs() {
    let typed = Lineage::Mutated { op: nge::mjcf::Op::AddGraph, target: "thigh".into(), mirrored: true };
    let json = serde_json::to_string(&typed).unwrap();
    assert!(json.contains("\"kind\":\"mutated\""), "{json}");
    assert_eq!(serde_json::from_str::<Lineage>(&json).unwrap(), typed);
    assert_eq!(serde_json::from_str::<Lineage>("\"add-graph (mirrored) on thigh\"").unwrap(), typed);
    assert_eq!(serde_json::from_str::<Lineage>("\"start\"").unwrap(), Lineage::Start);
    assert_eq!(serde_json::from_str::<Lineage>("\"random\"").unwrap(), Lineage::Random);
    assert_eq!(typed.to_string(), "add-graph (mirrored) on thigh");
}

#[test]
fn initial_limbs_make_a_first_population_of_several_sizes() {
    let dir = tempdir();
    let bodies = |out: &str, extra: &[&str]| -> Vec<usize> {
        ok(&mut evolve(dir.path(), out, &[&["--generations", "1"][..], extra].concat()));
        let gen0 = dir.path().join(out).join("generations/0");
        let mut n: Vec<usize> = generations(&dir.path().join(out))[0]
            .species
            .iter()
            .map(|s| std::fs::read_to_string(gen0.join(&s.id).join("species.xml")).unwrap().matches("<body").count())
            .collect();
        n.sort();
        n
    };
    let one = bodies("one", &["--initial-mutations", "1"]);
    assert!(one.iter().all(|&n| n == 2), "one limb on the root: {one:?}");
    let many = bodies("many", &["--initial-mutations", "1", "--initial-limbs", "4"]);
    assert!(many.iter().all(|&n| n >= 2) && many.iter().any(|&n| n >= 3), "1 to 4 growths: {many:?}");
    let o = evolve(dir.path(), "none", &["--generations", "1", "--initial-limbs", "0"]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--initial-limbs"));
}

#[test]
fn a_niche_cap_keeps_as_many_body_plans_alive_as_it_can() {
    let dir = tempdir();
    // One worker: the same generations every time (without the cap, generation 1 keeps two of one plan).
    let args =
        ["--generations", "5", "--eliminate", "0.5", "--initial-limbs", "4", "--niche-cap", "1", "--workers", "1"];
    let out = evolve(dir.path(), "niche", &args).output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    let run = dir.path().join("niche");
    assert!(std::fs::read_to_string(run.join("run.toml")).unwrap().contains("niche_cap = 1"));
    let gens = generations(&run);
    assert_eq!(gens.len(), 5);
    let plan = |g: usize, id: &str| {
        let doc = load(&run.join("generations").join(g.to_string()).join(id).join("species.xml")).flattened();
        nge::mjcf::BodyGraph::build(&doc, &nge::mjcf::View::new(&doc).unwrap()).unwrap().plan()
    };
    // Every species' plan is in generation.json, and each generation's line counts them.
    for r in &gens {
        for s in &r.species {
            assert_eq!(s.plan.as_deref(), Some(plan(r.generation, &s.id).as_str()), "{}", s.id);
        }
        let n = r.plans().unwrap();
        let (at, of) = (format!("gen {}:", r.generation), format!("gen {}/", r.generation));
        let said = log.lines().find(|l| l.starts_with(&at) || l.starts_with(&of));
        let said = said.unwrap_or_else(|| panic!("no line for generation {} in {log}", r.generation));
        assert!(said.contains(&format!(", {n} body plan")), "{said}");
    }
    for g in 0..4 {
        let valid: std::collections::HashSet<String> =
            gens[g].species.iter().filter(|s| s.fitness.is_some()).map(|s| plan(g, &s.id)).collect();
        let was = |id: &str| gens[g].species.iter().any(|o| o.id == id);
        let kept: Vec<String> = gens[g + 1].species.iter().filter(|s| was(&s.id)).map(|s| plan(g, &s.id)).collect();
        let distinct: std::collections::HashSet<&String> = kept.iter().collect();
        assert_eq!(kept.len(), 2, "generation {g}: 4 species, half eliminated");
        assert_eq!(distinct.len(), valid.len().min(2), "generation {g}: survivors' plans {kept:?} of {valid:?}");
    }
}

#[test]
fn age_fitness_selection_counts_growth_age_and_keeps_what_no_younger_growth_beats() {
    let dir = tempdir();
    let args = ["--generations", "8", "--eliminate", "0.5", "--initial-limbs", "3"];
    ok(&mut evolve(dir.path(), "age", &[&args[..], &["--selection", "age-fitness", "--workers", "1"]].concat()));
    let run = dir.path().join("age");
    assert!(std::fs::read_to_string(run.join("run.toml")).unwrap().contains("selection = \"age-fitness\""));
    let gens = generations(&run);
    assert_eq!(gens.len(), 8);
    let grown = |s: &nge::evolve::SpeciesRecord| s.grown.expect("every species records when its lineage grew");
    use nge::{evolve::rundir::Lineage, mjcf::Op};
    let (mut kept_age, mut reset, mut spared) = (0, 0, 0);
    for g in 1..gens.len() {
        let before = &gens[g - 1].species;
        for s in &gens[g].species {
            let parent = s.parent.as_ref().and_then(|p| before.iter().find(|o| &o.id == p));
            match (&s.mutation, parent) {
                // A survivor keeps its record.
                _ if s.born < g => {
                    assert_eq!(grown(s), grown(before.iter().find(|o| o.id == s.id).unwrap()))
                }
                (Lineage::Mutated { op: Op::PertGraph | Op::DelGraph, .. }, Some(p)) => {
                    assert_eq!(grown(s), grown(p), "{}: perturbed or shrunk, its parent's growth age", s.id);
                    kept_age += 1;
                }
                (Lineage::Mutated { op: Op::AddNode | Op::AddGraph, .. }, Some(p)) => {
                    assert_eq!(grown(s), g, "{}: grown in generation {g}", s.id);
                    assert_ne!(s.plan, p.plan, "{}", s.id);
                    reset += 1;
                }
                _ => {}
            }
        }
        // No species eliminated after generation g - 1 was both as fit and as young as a survivor,
        // and better in one (protection is off).
        let survived = |id: &str| gens[g].species.iter().any(|o| o.id == id);
        let (kept, gone): (Vec<_>, Vec<_>) =
            before.iter().filter(|s| s.fitness.is_some()).partition(|s| survived(&s.id));
        for e in &gone {
            for k in &kept {
                let (fe, fk) = (e.fitness.unwrap(), k.fitness.unwrap());
                let dominates = fe >= fk && grown(e) >= grown(k) && (fe > fk || grown(e) > grown(k));
                assert!(!dominates, "generation {}: {} eliminated though it dominates survivor {}", g - 1, e.id, k.id);
                // What selection by fitness never does: a younger growth kept over a fitter body.
                spared += usize::from(fk < fe);
            }
        }
    }
    assert!(kept_age > 0 && reset > 0, "both kinds of child in 7 generations: {kept_age} kept their age, {reset} grew");
    assert!(spared > 0, "no young growth was kept over a fitter, older body");
}

#[test]
fn random_graphs_start_at_the_design_spaces_least_bodies_and_deletions_stop_there() {
    // The fish's space with at least 4 bodies: the first population grows to 4 (one growth is all
    // `--initial-limbs 1` asks for), and no later deletion takes a species below it.
    let dir = tempdir();
    let space = fish_space_with(dir.path(), "min_bodies = 1", "min_bodies = 4");
    let args = ["--generations", "4", "--initial-mutations", "3", "--space", space.to_str().unwrap()];
    ok(&mut evolve(dir.path(), "run", &args));
    let bodies = species_bodies(&dir.path().join("run"));
    assert_eq!(bodies.iter().map(|b| b.0).max(), Some(3), "4 generations");
    for (g, id, n) in bodies {
        assert!(n >= 4, "generation {g}: {id} has {n} bodies");
    }
}

/// The fish template's design space with one setting's line replaced, written into `dir`.
fn fish_space_with(dir: &Path, line: &str, by: &str) -> PathBuf {
    let fish = nge::templates::get("fish").unwrap().design;
    let changed = fish.replace(line, by);
    assert_ne!(changed, fish, "the fish's space has the line {line}");
    write(dir, "space.toml", &changed)
}

/// Every species of a run's generations with its body count: (generation, id, bodies).
fn species_bodies(run: &Path) -> Vec<(usize, String, usize)> {
    let mut out = Vec::new();
    for g in generations(run) {
        for s in g.species {
            let xml = run.join("generations").join(g.generation.to_string()).join(&s.id).join("species.xml");
            out.push((g.generation, s.id, std::fs::read_to_string(xml).unwrap().matches("<body").count()));
        }
    }
    out
}

#[test]
fn evolve_takes_a_design_space_of_its_own_and_keeps_it_in_the_run() {
    // The fish's space, with at most 2 bodies: every species of the search stays within it.
    let dir = tempdir();
    let space = fish_space_with(dir.path(), "max_bodies = 10", "max_bodies = 2");
    ok(&mut evolve(dir.path(), "run", &["--generations", "3", "--space", space.to_str().unwrap()]));
    let run = dir.path().join("run");
    let kept = std::fs::read_to_string(run.join("design.toml")).unwrap();
    assert!(kept.contains("max_bodies = 2"), "{kept}");
    for (g, id, n) in species_bodies(&run) {
        assert!(n <= 2, "generation {g}: {id} has {n} bodies");
    }
    let bad = write(dir.path(), "bad.toml", "max_bodies = \"many\"\n");
    let o = evolve(dir.path(), "bad", &["--generations", "1", "--space", bad.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.toml"), "a bad space names its file: {err}");
}

/// A checkpoint's weights by name.
fn weights(dir: &Path) -> Vec<(String, Vec<f32>)> {
    let (t, _) = nge::policy::checkpoint::load(dir).unwrap();
    let mut v: Vec<(String, Vec<f32>)> =
        t.vs.variables().into_iter().map(|(n, x)| (n, Vec::<f32>::try_from(x.flatten(0, -1)).unwrap())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn chains_merged_by_sum_move_the_shared_policy_by_every_chains_change() {
    let dir = tempdir();
    let args = ["--generations", "2", "--shared-chains", "2", "--workers", "1", "--keep-policies", "all"];
    ok(&mut evolve(dir.path(), "sum", &[&args[..], &["--chain-merge", "sum"]].concat()));
    let run = dir.path().join("sum");
    let gens = generations(&run);
    let g1 = run.join("generations/1");
    // Generation 1's chains both started from generation 0's join.
    let start = weights(&run.join("generations/0/shared"));
    let ends = [&gens[1].species[2].id, &gens[1].species[3].id].map(|id| weights(&g1.join(id)));
    let joined = weights(&g1.join("shared"));
    let mut moved = 0;
    for (i, (name, w)) in joined.iter().enumerate() {
        let (a, b, s) = (&ends[0][i].1, &ends[1][i].1, &start[i].1);
        assert_eq!((name, name), (&ends[0][i].0, &start[i].0));
        for (w, ((a, b), s)) in w.iter().zip(a.iter().zip(b).zip(s)) {
            assert!((w - (s + (a - s) + (b - s))).abs() < 1e-5, "{name}: {w} against {s} + changes to {a}, {b}");
            moved += usize::from((w - (a + b) / 2.0).abs() > 1e-7);
        }
    }
    assert!(moved > 0, "the sum differs from the average");
    // Generation 0's chains started from fresh policies of their own: averaged.
    let g0 = run.join("generations/0");
    let ends0 = [&gens[0].species[2].id, &gens[0].species[3].id].map(|id| weights(&g0.join(id)));
    for (i, (name, w)) in start.iter().enumerate() {
        let (a, b) = (&ends0[0][i].1, &ends0[1][i].1);
        assert!(w.iter().zip(a.iter().zip(b)).all(|(w, (a, b))| (w - (a + b) / 2.0).abs() < 1e-6), "{name}");
    }
    let toml = std::fs::read_to_string(run.join("run.toml")).unwrap();
    assert!(toml.contains("chain_merge = \"sum\""), "{toml}");
}

#[test]
fn species_share_one_policy_along_chains_and_a_resumed_run_shares_the_same() {
    let dir = tempdir();
    let shared = ["--shared-chains", "2", "--workers", "1"];
    // Every policy kept, to read the chains' weights of generation 0.
    let all = ["--keep-policies", "all"];
    ok(&mut evolve(dir.path(), "whole", &[&["--generations", "3"], &shared[..], &all[..]].concat()));
    let run = dir.path().join("whole");
    let gens = generations(&run);
    for (g, rec) in gens.iter().enumerate() {
        let ids: Vec<&str> = rec.species.iter().map(|s| s.id.as_str()).collect();
        let from: Vec<Option<&str>> = rec.species.iter().map(|s| s.policy_from.as_deref()).collect();
        // Chain c holds species c, c + 2, ...: each starts from the one before it in its chain,
        // the first of each from the generation's start (fresh at generation 0, then the average).
        let start = if g == 0 { None } else { Some("shared") };
        assert_eq!(from, vec![start, start, Some(ids[0]), Some(ids[1])], "generation {g}");
    }
    // The start of generation 1 is the average of generation 0's chain ends (species 2 and 3).
    let g0 = run.join("generations/0");
    let ends = [&gens[0].species[2].id, &gens[0].species[3].id].map(|id| weights(&g0.join(id)));
    let avg = weights(&g0.join("shared"));
    assert_eq!(avg.len(), ends[0].len());
    for (i, (name, w)) in avg.iter().enumerate() {
        let (a, b) = (&ends[0][i].1, &ends[1][i].1);
        assert_eq!(name, &ends[0][i].0);
        assert!(w.iter().zip(a.iter().zip(b)).all(|(w, (a, b))| (w - (a + b) / 2.0).abs() < 1e-6), "{name}");
    }
    assert!(ends[0] != ends[1], "the two chains trained apart");
    // Interrupted after a generation and resumed: the same chains, the same species, the same
    // fitness.
    ok(&mut evolve(dir.path(), "halves", &[&["--generations", "1"], &shared[..]].concat()));
    ok(&mut evolve(dir.path(), "halves", &["--resume", "--generations", "3", "--workers", "1"]));
    let summary = |run: &Path| -> Vec<(String, Option<String>, Option<f64>)> {
        let recs = generations(run);
        recs.iter().flat_map(|r| r.species.iter().map(|s| (s.id.clone(), s.policy_from.clone(), s.fitness))).collect()
    };
    assert_eq!(summary(&run), summary(&dir.path().join("halves")));
    // An MLP cannot be shared between bodies.
    let o = evolve(dir.path(), "mlp", &["--generations", "1", "--method", "ess-sims", "--shared-chains", "2"])
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--shared-chains"));
}
