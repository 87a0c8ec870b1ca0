//! Recordings nge writes (through `viz::open` and `viz::log_update`, as `nge train --rrd` does)
//! are accepted by the bundled viewer (PyPI rerun-sdk 0.36.3, installed by scripts/setup.sh):
//! checked with `rerun rrd verify` and read back with `rerun rrd print`.

mod common;
use common::*;

#[test]
fn a_recording_written_by_nge_verifies_with_the_viewer_cli() {
    let dir = tempdir();
    let path = dir.path().join("t.rrd");
    {
        let rec = nge::viz::open("nge_test", &nge::viz::Sink::File(path.clone()), None).unwrap();
        for step in 0..10 {
            let line = serde_json::json!({"update": step, "steps": 100 * step, "mean_return": step as f64 * 0.5});
            nge::viz::log_update(&rec, &line).unwrap();
        }
        rec.flush_blocking().unwrap();
    }
    let out = std::process::Command::new(rerun_exe()).args(["rrd", "verify"]).arg(&path).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("1 file verified"), "{text}");
    let out = std::process::Command::new(rerun_exe()).args(["rrd", "print", "--verbose"]).arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("/train/mean_return"), "the training curve is in the recording: {text}");
}
