//! The Slurm executor: a generation's jobs as one `sbatch --array` of `nge job run FOLDER/job.json`
//! tasks (one CPU each) on a file system the cluster's nodes share with the driver. Progress is
//! polled with `squeue` and read from the `result.json` files the tasks write; a task that ends
//! without its result (it failed, its node died) is submitted again up to `retries` times, then
//! the species is invalid with the reason. Ctrl-C cancels the arrays (`scancel`) and leaves the
//! finished jobs for `--resume`.

use super::error::{EvolveError, executor_error, file_error};
use super::job::{Executor, Job, JobResult, read_result};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How to reach the cluster.
#[derive(Debug, Clone)]
pub struct SlurmConfig {
    /// `--partition`, if any.
    pub partition: Option<String>,
    /// More `sbatch` arguments, split on whitespace (e.g. `--time=01:00:00 --mem=2G`).
    pub extra: Vec<String>,
    /// Most array tasks running at once (`--array=…%N`); `None`: as many as the cluster gives.
    pub max_jobs: Option<usize>,
    /// The `nge` binary the nodes run (an absolute path on the shared file system).
    pub nge: PathBuf,
    /// Submissions of a failed job after the first.
    pub retries: usize,
    /// Time between two polls of `squeue`.
    pub poll: Duration,
}

/// Jobs on a Slurm cluster.
pub struct SlurmExecutor {
    cfg: SlurmConfig,
}

/// Set by the SIGINT handler while arrays are running.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Catches Ctrl-C while it lives (so arrays can be cancelled), restores the default after.
struct CatchInterrupt;

impl CatchInterrupt {
    fn new() -> CatchInterrupt {
        INTERRUPTED.store(false, Ordering::SeqCst);
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t) };
        CatchInterrupt
    }
}

impl Drop for CatchInterrupt {
    fn drop(&mut self) {
        // SAFETY: restoring the default disposition.
        unsafe { libc::signal(libc::SIGINT, libc::SIG_DFL) };
    }
}

/// Cancels the arrays it holds unless they finished.
struct Arrays(Vec<String>);

impl Drop for Arrays {
    fn drop(&mut self) {
        if !self.0.is_empty() {
            let _ = Command::new("scancel").args(&self.0).status();
        }
    }
}

impl SlurmExecutor {
    /// An executor; checks that `sbatch` and the binary the nodes run exist.
    pub fn new(cfg: SlurmConfig) -> Result<SlurmExecutor, EvolveError> {
        which("sbatch").ok_or_else(|| {
            executor_error(
                "slurm",
                "sbatch not found: is this a Slurm login node? (scripts/cluster/slurm-local.sh starts a local one)",
            )
        })?;
        let nge = &cfg.nge;
        let runnable = std::fs::metadata(nge)
            .is_ok_and(|m| m.is_file() && std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o111 != 0);
        if !nge.is_absolute() || !runnable {
            return Err(executor_error(
                "slurm",
                format!(
                    "--nge-binary {}: not an executable file at an absolute path the nodes can reach",
                    nge.display()
                ),
            ));
        }
        Ok(SlurmExecutor { cfg })
    }

    /// Writes the array's script and submits it; returns the array's job id.
    fn submit(&self, folder: &Path, jobs: &[PathBuf], attempt: usize) -> Result<String, EvolveError> {
        std::fs::create_dir_all(folder).map_err(|e| file_error(folder, e))?;
        let list = folder.join(format!("jobs-{attempt}.txt"));
        let lines: String = jobs.iter().map(|p| format!("{}\n", p.display())).collect();
        std::fs::write(&list, lines).map_err(|e| file_error(&list, e))?;
        let script = folder.join(format!("array-{attempt}.sh"));
        let text = format!(
            "#!/bin/bash\n# nge: {n} species jobs, attempt {attempt}\nJOB=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" '{list}')\nexec '{nge}' job run \"$JOB\"\n",
            n = jobs.len(),
            list = list.display(),
            nge = self.cfg.nge.display()
        );
        std::fs::write(&script, text).map_err(|e| file_error(&script, e))?;
        let throttle = self.cfg.max_jobs.map_or(String::new(), |m| format!("%{m}"));
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable")
            .arg(format!("--array=0-{}{throttle}", jobs.len() - 1))
            .args(["--cpus-per-task=1", "--ntasks=1", "--job-name=nge"])
            .arg(format!("--output={}/slurm-%A_%a.out", folder.display()))
            .arg(format!("--chdir={}", folder.display()));
        if let Some(p) = &self.cfg.partition {
            cmd.arg(format!("--partition={p}"));
        }
        let out = cmd
            .args(&self.cfg.extra)
            .arg(&script)
            .output()
            .map_err(|e| executor_error("slurm", format!("cannot run sbatch: {e}")))?;
        if !out.status.success() {
            return Err(executor_error(
                "slurm",
                format!("sbatch refused the array: {}", String::from_utf8_lossy(&out.stderr).trim()),
            ));
        }
        let id = String::from_utf8_lossy(&out.stdout).trim().split(';').next().unwrap_or("").to_string();
        if id.is_empty() {
            return Err(executor_error("slurm", "sbatch gave no job id"));
        }
        Ok(id)
    }

    /// How many tasks of array `id` are queued and how many running (`squeue`); `None` when
    /// squeue failed (the controller is busy: try again).
    fn alive(id: &str) -> Option<(usize, usize)> {
        let out = Command::new("squeue").args(["-h", "-r", "-j", id, "-o", "%T"]).output().ok()?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            // A finished array is forgotten by the controller after MinJobAge: nothing is alive.
            return err.contains("Invalid job id").then_some((0, 0));
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let running = text.lines().filter(|l| l.trim() == "RUNNING" || l.trim() == "COMPLETING").count();
        let queued = text.lines().filter(|l| l.trim() == "PENDING" || l.trim() == "CONFIGURING").count();
        Some((queued, running))
    }
}

fn which(tool: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).map(|d| d.join(tool)).find(|f| f.is_file()))
        .unwrap_or(None)
}

/// Reads the results of `batch` that appeared since the last look and reports each once.
fn collect(jobs: &[Job], batch: &[usize], results: &mut [Option<JobResult>], done: &(dyn Fn(&JobResult) + Sync)) {
    for &i in batch {
        if results[i].is_some() {
            continue;
        }
        if let Some(r) = read_result(&jobs[i].dir) {
            done(&r);
            results[i] = Some(r);
        }
    }
}

/// Arrays a driver submitted for this folder, one id per line in `arrays.txt`.
fn note_array(folder: &Path, id: &str) {
    use std::io::Write;
    let f = std::fs::OpenOptions::new().create(true).append(true).open(folder.join("arrays.txt"));
    if let Ok(mut f) = f {
        let _ = writeln!(f, "{id}");
    }
}

/// Cancels the arrays an earlier driver (killed, then resumed) left running on these jobs, so that
/// no task of theirs writes into a folder a new task works in.
fn cancel_left_over(folder: &Path) {
    let ids: Vec<String> = std::fs::read_to_string(folder.join("arrays.txt"))
        .unwrap_or_default()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_string)
        .collect();
    if !ids.is_empty() {
        let _ = Command::new("scancel").args(&ids).status();
        let _ = std::fs::remove_file(folder.join("arrays.txt"));
    }
}

/// Where a run's Slurm files go for a set of jobs: `.slurm/` beside the first job's folder.
fn slurm_folder(jobs: &[Job]) -> PathBuf {
    let dir = jobs[0].absolute().dir;
    dir.parent().unwrap_or(&dir).join(".slurm")
}

impl Executor for SlurmExecutor {
    fn run(
        &self,
        jobs: &[Job],
        done: &(dyn Fn(&JobResult) + Sync),
        status: &(dyn Fn(&str) + Sync),
    ) -> Result<Vec<JobResult>, EvolveError> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let folder = slurm_folder(jobs);
        cancel_left_over(&folder);
        let files: Vec<PathBuf> = jobs.iter().map(|j| j.write()).collect::<Result<_, _>>()?;
        let mut results: Vec<Option<JobResult>> = vec![None; jobs.len()];
        let mut failures = vec![0usize; jobs.len()];
        let _catch = CatchInterrupt::new();
        let mut arrays = Arrays(Vec::new());
        let mut pending: BTreeSet<usize> = (0..jobs.len()).collect();
        let mut attempt = 0;
        while !pending.is_empty() {
            let batch: Vec<usize> = pending.iter().copied().collect();
            let paths: Vec<PathBuf> = batch.iter().map(|&i| files[i].clone()).collect();
            let id = self.submit(&folder, &paths, attempt)?;
            arrays.0.push(id.clone());
            note_array(&folder, &id);
            self.wait_for(&id, jobs, &batch, &mut results, done, status)?;
            arrays.0.retain(|a| *a != id);
            // A task's result is written last; give the file system a moment, then count failures.
            std::thread::sleep(Duration::from_millis(200));
            pending.clear();
            collect(jobs, &batch, &mut results, done);
            for &i in &batch {
                if results[i].is_none() {
                    failures[i] += 1;
                    if failures[i] <= self.cfg.retries {
                        pending.insert(i);
                    }
                }
            }
            if attempt == 0 {
                nothing_ran(&folder, &id, jobs, &results)?;
            }
            attempt += 1;
        }
        Ok(or_failed(&folder, jobs, results, &failures))
    }
}

impl SlurmExecutor {
    /// Polls array `id` until none of its tasks is queued or running, collecting the results of
    /// `batch` as they land; an interrupt (Ctrl-C) ends the wait with an error.
    fn wait_for(
        &self,
        id: &str,
        jobs: &[Job],
        batch: &[usize],
        results: &mut [Option<JobResult>],
        done: &(dyn Fn(&JobResult) + Sync),
        status: &(dyn Fn(&str) + Sync),
    ) -> Result<(), EvolveError> {
        let t0 = Instant::now();
        loop {
            if INTERRUPTED.load(Ordering::SeqCst) {
                return Err(executor_error(
                    "slurm",
                    format!(
                        "interrupted: Slurm array {id} cancelled; finished species are kept and `--resume` runs the rest"
                    ),
                ));
            }
            collect(jobs, batch, results, done);
            let finished = batch.iter().filter(|&&i| results[i].is_some()).count();
            if let Some((queued, running)) = Self::alive(id) {
                status(&format!("slurm {id}: {queued} queued, {running} running, {finished} done"));
                if queued + running == 0 {
                    return Ok(());
                }
            }
            std::thread::sleep(self.cfg.poll.min(Duration::from_millis(200) + t0.elapsed() / 10));
        }
    }
}

/// An error when the first array `id` ran nothing at all (no species started training, none has
/// a result): the cluster cannot run `nge job run`, and its first task's log says why.
fn nothing_ran(folder: &Path, id: &str, jobs: &[Job], results: &[Option<JobResult>]) -> Result<(), EvolveError> {
    let started = jobs.iter().any(|j| j.dir.join("train.jsonl").exists());
    if started || results.iter().any(Option::is_some) {
        return Ok(());
    }
    let log = folder.join(format!("slurm-{id}_0.out"));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let why = text.lines().last().unwrap_or("the task wrote nothing");
    Err(executor_error(
        "slurm",
        format!("the cluster could not run `nge job run` for any species: {why} ({})", log.display()),
    ))
}

/// Every job's result, a job left without one after its retries marked invalid with the count.
fn or_failed(folder: &Path, jobs: &[Job], results: Vec<Option<JobResult>>, failures: &[usize]) -> Vec<JobResult> {
    jobs.iter()
        .zip(results)
        .zip(failures)
        .map(|((j, r), &n)| {
            r.unwrap_or_else(|| {
                let why =
                    format!("the Slurm task failed {n} times without a result (see {}/slurm-*.out)", folder.display());
                JobResult::invalid(&j.id, why)
            })
        })
        .collect()
}
