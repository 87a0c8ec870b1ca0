//! The Ray executor: nge starts `python/nge_ray.py` (shipped inside the binary, run with the set-up's
//! Python) and speaks JSON lines with it; the driver submits each job as a Ray task that runs `nge
//! job run` on a worker, with the job's input files sent through Ray and its outputs sent back
//! into the job's folder, so the workers need no shared file system. Ray retries tasks whose
//! worker died; a job that still fails is an invalid species with the reason.

use super::error::{EvolveError, executor_error, lost_job};
use super::job::{Executor, Job, JobResult, read_result};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, channel};

/// The driver, shipped in the binary.
const DRIVER: &str = include_str!("../../python/nge_ray.py");

/// How to reach Ray.
#[derive(Debug, Clone)]
pub struct RayConfig {
    /// A running cluster's address (`ray start --head` prints it); `None`: a local Ray.
    pub address: Option<String>,
    /// The `nge` binary the workers run.
    pub nge: PathBuf,
    /// Retries of a task whose worker died.
    pub retries: usize,
}

/// Jobs on a Ray cluster, through the driver process.
pub struct RayExecutor {
    driver: Mutex<Driver>,
}

struct Driver {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<serde_json::Value>,
}

impl RayExecutor {
    /// Starts the driver and waits until it is connected to Ray.
    pub fn new(cfg: RayConfig) -> Result<RayExecutor, EvolveError> {
        if !cfg.nge.is_absolute() || !cfg.nge.is_file() {
            return Err(executor_error(
                "ray",
                format!("--nge-binary {}: not a file at an absolute path", cfg.nge.display()),
            ));
        }
        let py = crate::install::python();
        let mut cmd = Command::new(&py);
        cmd.arg("-c").arg(DRIVER).arg("--nge").arg(&cfg.nge).arg("--retries").arg(cfg.retries.to_string());
        if let Some(a) = &cfg.address {
            cmd.args(["--address", a]);
        }
        let mut child =
            cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::inherit()).spawn().map_err(|e| {
                executor_error(
                    "ray",
                    format!("cannot start the Ray driver with {} (run scripts/setup.sh): {e}", py.display()),
                )
            })?;
        let stdin = child.stdin.take().ok_or_else(|| executor_error("ray", "the Ray driver has no stdin"))?;
        let stdout = child.stdout.take().ok_or_else(|| executor_error("ray", "the Ray driver has no stdout"))?;
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else { continue };
                if tx.send(v).is_err() {
                    break;
                }
            }
        });
        let hello = lines
            .recv_timeout(std::time::Duration::from_secs(180))
            .map_err(|_| executor_error("ray", "the Ray driver did not connect to Ray within 3 minutes"))?;
        if hello["ready"] != true {
            let why = hello["error"].as_str().unwrap_or("unknown").to_string();
            let _ = child.kill();
            return Err(executor_error("ray", format!("the Ray driver could not start: {why}")));
        }
        Ok(RayExecutor { driver: Mutex::new(Driver { child, stdin, lines }) })
    }
}

impl Drop for RayExecutor {
    fn drop(&mut self) {
        let d = self.driver.get_mut().unwrap_or_else(|p| p.into_inner());
        let _ = writeln!(d.stdin, "{}", serde_json::json!({"op": "quit"}));
        let _ = d.stdin.flush();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
        while std::time::Instant::now() < deadline {
            if let Ok(Some(_)) = d.child.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = d.child.kill();
        let _ = d.child.wait();
    }
}

impl Executor for RayExecutor {
    fn run(
        &self,
        jobs: &[Job],
        done: &(dyn Fn(&JobResult) + Sync),
        status: &(dyn Fn(&str) + Sync),
    ) -> Result<Vec<JobResult>, EvolveError> {
        let mut d = self.driver.lock().unwrap_or_else(|p| p.into_inner());
        for (key, j) in jobs.iter().enumerate() {
            let path = j.write()?;
            writeln!(d.stdin, "{}", serde_json::json!({"key": key, "job": path}))
                .map_err(|e| executor_error("ray", format!("the Ray driver stopped: {e}")))?;
        }
        d.stdin.flush().map_err(|e| executor_error("ray", format!("the Ray driver stopped: {e}")))?;
        let mut results: Vec<Option<JobResult>> = vec![None; jobs.len()];
        let (mut queued, mut finished) = (0, 0);
        while finished < jobs.len() {
            let msg =
                d.lines.recv().map_err(|_| executor_error("ray", "the Ray driver exited (see its messages above)"))?;
            let Some(key) = msg["key"].as_u64().map(|k| k as usize).filter(|&k| k < jobs.len()) else { continue };
            match msg["status"].as_str() {
                Some("queued") => queued += 1,
                Some("done") if results[key].is_none() => {
                    let r = read_result(&jobs[key].dir)
                        .ok_or_else(|| executor_error("ray", "the Ray driver wrote no result"))?;
                    done(&r);
                    results[key] = Some(r);
                    finished += 1;
                }
                Some("failed") if results[key].is_none() => {
                    let why = msg["error"].as_str().unwrap_or("unknown");
                    let r = JobResult::invalid(&jobs[key].id, format!("the Ray task failed: {why}"));
                    done(&r);
                    results[key] = Some(r);
                    finished += 1;
                }
                _ => continue,
            }
            status(&format!("ray: {} queued or running, {finished} done", queued - finished));
        }
        results.into_iter().zip(jobs).map(|(r, j)| r.ok_or_else(|| lost_job(&j.id))).collect()
    }
}
