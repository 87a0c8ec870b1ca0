//! The rerun crate links into this build and writes recordings the bundled viewer (PyPI
//! rerun-sdk 0.36.3, installed by scripts/setup.sh) accepts: checked with `rerun rrd verify`.

mod common;
use common::*;

fn viewer_cli() -> std::path::PathBuf {
    let home = std::env::var("NGE_HOME").unwrap_or_else(|_| "/opt/nge".into());
    std::path::PathBuf::from(home).join("bin/rerun")
}

#[test]
fn a_recording_written_by_the_crate_verifies_with_the_viewer_cli() {
    let dir = tempdir();
    let path = dir.path().join("t.rrd");
    {
        let rec = rerun::RecordingStreamBuilder::new("nge_test").save(&path).unwrap();
        for step in 0..10 {
            rec.set_time_sequence("update", step);
            rec.log("train/return", &rerun::Scalars::new([step as f64 * 0.5])).unwrap();
        }
        rec.flush_blocking().unwrap();
    }
    assert!(std::fs::metadata(&path).unwrap().len() > 0);
    let out = std::process::Command::new(viewer_cli()).args(["rrd", "verify"]).arg(&path).output();
    let out = out.expect("the rerun CLI from scripts/setup.sh");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("1 file verified"), "{text}");
}
