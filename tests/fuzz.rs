//! The fuzzer (`nge-fuzz`, docs/RELIABILITY.md): every input a campaign found that crashed, hung
//! or panicked nge runs through the whole pipeline again, and a short campaign finds nothing.

use std::process::Command;

fn fuzzer() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_nge-fuzz"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn every_saved_finding_now_gets_an_answer() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz/regressions");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).collect();
    files.sort();
    assert!(files.len() >= 5, "the regression inputs are missing: {files:?}");
    let out = fuzzer().arg("--replay").args(&files).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(text.lines().filter(|l| l.contains(": ok (")).count(), files.len(), "{text}");
}

#[test]
fn a_short_campaign_finds_nothing() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = fuzzer()
        .args(["--seconds", "20", "--hang-seconds", "20", "--seed", "7", "--out"])
        .arg(out_dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        // The temp folder goes with the test: the findings and the worker's last words go into
        // the message, so that CI's log keeps the input.
        let findings = std::fs::read_dir(out_dir.path().join("findings")).map(|d| d.flatten().collect::<Vec<_>>());
        let saved: String = findings
            .unwrap_or_default()
            .iter()
            .map(|e| {
                format!(
                    "--- {}\n{}\n",
                    e.path().display(),
                    String::from_utf8_lossy(&std::fs::read(e.path()).unwrap_or_default())
                )
            })
            .collect();
        let stderr = std::fs::read_to_string(out_dir.path().join("work/stderr.txt")).unwrap_or_default();
        panic!("the fuzzer found something:\n{text}\nworker stderr:\n{stderr}\n{saved}");
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.path().join("stats.json")).unwrap()).unwrap();
    let cases = stats["cases"].as_u64().unwrap();
    assert!(cases > 200, "only {cases} cases ran: {stats}");
    let signatures = stats["signatures"].as_object().unwrap();
    // The campaign reaches every stage: damaged files MuJoCo accepts are simulated too.
    assert!(signatures.keys().any(|k| k.starts_with("parse:")), "{stats}");
    assert!(signatures.keys().any(|k| k.starts_with("sim:")), "{stats}");
}
