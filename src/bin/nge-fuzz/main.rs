//! `nge-fuzz`: a structure-aware fuzzer of everything that reads a user's robot, on the stable
//! toolchain. A supervisor runs a worker process that damages MJCF files of a seed corpus
//! ([`damage`]) and sends each case through the pipeline ([`pipeline`]); cases that reach a new
//! stage or a new kind of error join the corpus (a coarse coverage signal). Findings — a panic, a
//! hang, a crash of the worker, XML written that nge cannot read back — are saved with the input
//! that caused them; the worker is restarted and the campaign goes on.
//!
//! ```sh
//! nge-fuzz --seconds 3600 --out fuzz-out          # a campaign; exit 1 when anything was found
//! nge-fuzz --replay tests/fuzz/regressions/*.xml  # run saved inputs once (regression tests)
//! ```

mod damage;
mod pipeline;

use clap::Parser;
use rand::SeedableRng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Command line of the fuzzer.
#[derive(Debug, Parser)]
#[command(about = "Structure-aware fuzzing of nge's MJCF reader, mutations and MuJoCo compile")]
struct Args {
    /// Seed corpus folders (their *.xml files).
    #[arg(long, default_values = ["tests/fuzz/corpus", "assets"])]
    corpus: Vec<PathBuf>,
    /// Output folder: findings/, corpus/ (inputs that reached something new), stats.json.
    #[arg(long, default_value = "fuzz-out")]
    out: PathBuf,
    /// How long to run.
    #[arg(long, default_value_t = 60)]
    seconds: u64,
    /// A case running longer than this is a hang.
    #[arg(long, default_value_t = 30)]
    hang_seconds: u64,
    /// Seed of the random choices.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run these saved inputs once each and exit (1 if any panics).
    #[arg(long, num_args = 1..)]
    replay: Vec<PathBuf>,
    /// Internal: be the worker.
    #[arg(long, hide = true)]
    worker: bool,
}

fn main() {
    let args = Args::parse();
    let code = if !args.replay.is_empty() {
        replay(&args.replay)
    } else if args.worker {
        worker(&args)
    } else {
        supervise(&args)
    };
    std::process::exit(code);
}

/// The message of the last panic, caught by the hook instead of printed.
static PANIC: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

fn quiet_panics() {
    std::panic::set_hook(Box::new(|info| {
        let at = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        if let Ok(mut p) = PANIC.lock() {
            *p = format!("panicked at {at}: {msg}");
        }
    }));
}

/// Runs one case; `Err` is the panic message or the broken invariant.
fn case(file: &Path, seed: u64) -> Result<String, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pipeline::run(file, &mut rng))) {
        Ok(o) => match o.violation {
            Some(v) => Err(format!("violation at {}: {v}", o.signature)),
            None => Ok(o.signature),
        },
        Err(_) => Err(PANIC.lock().map(|p| p.clone()).unwrap_or_default()),
    }
}

fn replay(files: &[PathBuf]) -> i32 {
    quiet_panics();
    nge::sim::messages::route_to_stderr();
    let mut failed = 0;
    for f in files {
        let dir = tempfile_dir();
        let copy = dir.join("case.xml");
        let _ = std::fs::copy(f, &copy);
        write_include_targets(&dir);
        match case(&copy, 0) {
            Ok(sig) => println!("{}: ok ({sig})", f.display()),
            Err(why) => {
                println!("{}: FINDING {why}", f.display());
                failed += 1;
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    i32::from(failed > 0)
}

fn tempfile_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("nge-fuzz-{}-{}", std::process::id(), rand::random::<u32>()));
    std::fs::create_dir_all(&d).expect("cannot create a temporary folder");
    d
}

/// The files the include snippets name, beside the case.
fn write_include_targets(dir: &Path) {
    let _ = std::fs::write(dir.join("part.xml"), "<mujoco><geom type=\"sphere\" size=\"0.1\"/></mujoco>");
    let _ = std::fs::write(dir.join("bad.xml"), "<mujoco><geom size=\"0.1\"</mujoco>");
}

fn read_corpus(dirs: &[PathBuf]) -> Vec<String> {
    let mut out = Vec::new();
    for d in dirs {
        let Ok(entries) = std::fs::read_dir(d) else { continue };
        let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
        files.sort();
        out.extend(
            files
                .iter()
                .filter(|p| p.extension().is_some_and(|e| e == "xml"))
                .filter_map(|p| std::fs::read_to_string(p).ok()),
        );
    }
    out
}

/// The worker: prints `start N` before and `end N SIGNATURE` or `finding N MESSAGE` after each case.
fn worker(args: &Args) -> i32 {
    quiet_panics();
    // MuJoCo's warnings and its fatal error go to stderr (work/stderr.txt), not into the protocol.
    nge::sim::messages::route_to_stderr();
    let dir = args.out.join("work");
    let _ = std::fs::create_dir_all(&dir);
    write_include_targets(&dir);
    let file = dir.join("case.xml");
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut pool = read_corpus(&args.corpus);
    if pool.is_empty() {
        eprintln!("no *.xml files in the corpus folders {:?}", args.corpus);
        return 2;
    }
    let stdout = std::io::stdout();
    for n in 0u64.. {
        if n % 200 == 0 {
            pool = read_corpus(&[args.corpus.clone(), vec![args.out.join("corpus")]].concat());
        }
        let seed = pool.choose(&mut rng).cloned().unwrap_or_default();
        let text = damage::damage(&seed, &pool, &mut rng);
        if std::fs::write(&file, &text).is_err() {
            return 2;
        }
        let mut out = stdout.lock();
        let _ = writeln!(out, "start {n}");
        let _ = out.flush();
        let line = match case(&file, n) {
            Ok(sig) => format!("end {n} {sig}"),
            Err(why) => format!("finding {n} {}", why.replace('\n', " ")),
        };
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    }
    0
}

/// What the supervisor counts.
#[derive(Default, serde::Serialize)]
struct Stats {
    cases: u64,
    seconds: f64,
    restarts: u64,
    signatures: BTreeMap<String, u64>,
    findings: BTreeMap<String, String>,
    /// The worker's last lines outside the protocol (MuJoCo prints a fatal error there before it
    /// ends the process), kept for the finding of a crash.
    #[serde(skip)]
    other: std::collections::VecDeque<String>,
}

fn spawn(args: &Args, seed: u64) -> std::io::Result<(Child, mpsc::Receiver<String>)> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.arg("--worker").arg("--out").arg(&args.out).arg("--seed").arg(seed.to_string());
    for c in &args.corpus {
        cmd.arg("--corpus").arg(c);
    }
    // The worker's stderr (MuJoCo's own fatal errors print there before it exits) is kept in
    // work/stderr.txt, the last worker's only.
    let err = std::fs::File::create(args.out.join("work").join("stderr.txt"))?;
    // No stdin: MuJoCo's default fatal-error handler waits for Enter before it exits.
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(err).spawn()?;
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok((child, rx))
}

fn supervise(args: &Args) -> i32 {
    for d in ["findings", "corpus", "work"] {
        if let Err(e) = std::fs::create_dir_all(args.out.join(d)) {
            eprintln!("cannot create {}: {e}", args.out.join(d).display());
            return 2;
        }
    }
    let t0 = Instant::now();
    let deadline = Duration::from_secs(args.seconds);
    let mut stats = Stats::default();
    let mut last_report = Instant::now();
    while t0.elapsed() < deadline {
        let (mut child, rx) = match spawn(args, args.seed.wrapping_add(stats.restarts * 1_000_003)) {
            Ok(x) => x,
            Err(e) => {
                eprintln!("cannot start the worker: {e}");
                return 2;
            }
        };
        let why = watch(args, &rx, &mut stats, t0, &mut last_report);
        let _ = child.kill();
        let status = child.wait().ok();
        if let Some(kind) = why {
            let kind = if kind == "crash" { format!("crash ({status:?})") } else { kind };
            let said: Vec<String> = stats.other.drain(..).collect();
            let mut what =
                if said.is_empty() { kind } else { format!("{kind}; the worker printed: {}", said.join(" | ")) };
            // The crashed worker's last words on stderr (the next worker's start replaces the file).
            let err = std::fs::read_to_string(args.out.join("work").join("stderr.txt")).unwrap_or_default();
            let lines: Vec<&str> = err.lines().collect();
            let tail = lines[lines.len().saturating_sub(5)..].join(" | ");
            if !tail.is_empty() {
                what = format!("{what}; its stderr ends: {tail}");
            }
            save_finding(args, &mut stats, &what, &std::fs::read(args.out.join("work/case.xml")).unwrap_or_default());
        }
        stats.other.clear();
        stats.restarts += 1;
    }
    stats.seconds = t0.elapsed().as_secs_f64();
    write_stats(args, &stats);
    println!(
        "{} cases in {:.0} s, {} signatures, {} findings (see {})",
        stats.cases,
        stats.seconds,
        stats.signatures.len(),
        stats.findings.len(),
        args.out.join("findings").display()
    );
    i32::from(!stats.findings.is_empty())
}

/// Reads the worker's lines until the deadline (None), a hang or a crash (Some(kind)).
fn watch(
    args: &Args,
    rx: &mpsc::Receiver<String>,
    stats: &mut Stats,
    t0: Instant,
    last_report: &mut Instant,
) -> Option<String> {
    let deadline = Duration::from_secs(args.seconds);
    while t0.elapsed() < deadline {
        let line = match rx.recv_timeout(Duration::from_secs(args.hang_seconds)) {
            Ok(l) => l,
            Err(mpsc::RecvTimeoutError::Timeout) => return Some(format!("hang (> {} s)", args.hang_seconds)),
            Err(mpsc::RecvTimeoutError::Disconnected) => return Some("crash".into()),
        };
        handle_line(args, &line, stats);
        if last_report.elapsed() > Duration::from_secs(60) {
            *last_report = Instant::now();
            stats.seconds = t0.elapsed().as_secs_f64();
            write_stats(args, stats);
            println!(
                "{:.0} s: {} cases, {} signatures, {} findings",
                stats.seconds,
                stats.cases,
                stats.signatures.len(),
                stats.findings.len()
            );
        }
    }
    None
}

fn handle_line(args: &Args, line: &str, stats: &mut Stats) {
    let mut parts = line.splitn(3, ' ');
    let (kind, _n, rest) = (parts.next().unwrap_or(""), parts.next(), parts.next().unwrap_or(""));
    match kind {
        "end" => {
            stats.cases += 1;
            let count = stats.signatures.entry(rest.to_string()).or_insert(0);
            *count += 1;
            if *count == 1 {
                let text = std::fs::read(args.out.join("work/case.xml")).unwrap_or_default();
                let _ = std::fs::write(args.out.join("corpus").join(format!("{:016x}.xml", hash(&text))), text);
            }
        }
        // Only what the current case prints is kept.
        "start" => stats.other.clear(),
        "finding" => {
            stats.cases += 1;
            let text = std::fs::read(args.out.join("work/case.xml")).unwrap_or_default();
            save_finding(args, stats, rest, &text);
        }
        _ => {
            if stats.other.len() == 20 {
                stats.other.pop_front();
            }
            stats.other.push_back(line.chars().take(500).collect());
        }
    }
}

/// Saves a finding's input once per distinct message (numbers masked).
fn save_finding(args: &Args, stats: &mut Stats, what: &str, input: &[u8]) {
    let key: String = what.chars().take(120).collect();
    if stats.findings.contains_key(&key) {
        return;
    }
    let name = format!("{:016x}", hash(input));
    let dir = args.out.join("findings");
    let _ = std::fs::write(dir.join(format!("{name}.xml")), input);
    let _ = std::fs::write(dir.join(format!("{name}.txt")), what);
    println!("finding: {what} -> {}", dir.join(format!("{name}.xml")).display());
    stats.findings.insert(key, name);
}

fn write_stats(args: &Args, stats: &Stats) {
    if let Ok(j) = serde_json::to_string_pretty(stats) {
        let _ = std::fs::write(args.out.join("stats.json"), j);
    }
}

fn hash(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}
