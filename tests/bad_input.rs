//! Bad input through the real binary: each case is a clear error naming file:line:col, a
//! non-zero exit, no panic and no output file left behind.

mod common;
use common::*;
use std::path::Path;

/// Runs `nge check FILE` and `nge mutate FILE -o OUT`; returns check's stderr.
fn refused(file: &Path, expect_in_message: &[&str]) -> String {
    let out = nge().arg("check").arg(file).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "check should exit 1: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for want in expect_in_message {
        assert!(err.contains(want), "expected '{want}' in: {err}");
    }
    let target = file.with_file_name("mutated-out.xml");
    let m = nge().args(["mutate", "--op", "add-node", "-o"]).arg(&target).arg(file).output().unwrap();
    assert_eq!(m.status.code(), Some(1), "mutate should exit 1");
    assert!(!String::from_utf8_lossy(&m.stderr).contains("panicked"));
    assert!(!target.exists(), "no output file may be left behind");
    let leftovers: Vec<_> = std::fs::read_dir(file.parent().unwrap())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    err
}

fn case(name: &str, text: &str, expect: &[&str]) -> String {
    let dir = tempdir();
    let f = write(dir.path(), name, text);
    let mut want: Vec<String> = expect.iter().map(|s| s.to_string()).collect();
    for w in want.iter_mut() {
        *w = w.replace("FILE", &f.display().to_string());
    }
    let want: Vec<&str> = want.iter().map(String::as_str).collect();
    refused(&f, &want)
}

#[test]
fn malformed_xml() {
    case("bad.xml", "<mujoco>\n  <worldbody>\n    <body>\n  </worldbody>\n</mujoco>\n", &["FILE:4:3", "malformed XML"]);
}

#[test]
fn unknown_attribute_is_kept_but_mujoco_rejects_it_with_a_line() {
    let text = "<mujoco>\n  <worldbody>\n    <body>\n      <geom size=\"0.1\" frobnicate=\"1\"/>\n    </body>\n  </worldbody>\n</mujoco>\n";
    case("unk.xml", text, &["FILE:4:7", "frobnicate"]);
    let doc = nge::mjcf::Document::parse_str(text, "unk.xml").unwrap();
    assert!(doc.to_xml().contains(r#"frobnicate="1""#), "unknown attributes are written back");
}

#[test]
fn unknown_element_is_kept_but_mujoco_rejects_it_with_a_line() {
    let text = "<mujoco>\n  <worldbody>\n    <gizmo/>\n  </worldbody>\n</mujoco>\n";
    case("unk.xml", text, &["FILE:3:5", "gizmo"]);
    let doc = nge::mjcf::Document::parse_str(text, "unk.xml").unwrap();
    assert!(doc.to_xml().contains("<gizmo/>"));
}

#[test]
fn missing_include() {
    case("inc.xml", "<mujoco>\n  <include file=\"missing.xml\"/>\n</mujoco>\n", &["FILE:2:3", "missing.xml"]);
}

#[test]
fn escaping_include() {
    case("inc.xml", "<mujoco>\n  <include file=\"../../etc/hosts\"/>\n</mujoco>\n", &["FILE:2:3"]);
}

#[test]
fn nan_inf_and_negative_sizes() {
    let body = |attr: &str| {
        format!("<mujoco>\n  <worldbody>\n    <body>\n      <geom {attr}/>\n    </body>\n  </worldbody>\n</mujoco>\n")
    };
    case("nan.xml", &body("size=\"nan\""), &["FILE:4:7", "not a finite number"]);
    case("inf.xml", &body("pos=\"0 inf 0\" size=\"1\""), &["FILE:4:7", "not a finite number"]);
    case("neg.xml", &body("size=\"-0.1\""), &["FILE:4:7", "must not be negative"]);
    case("txt.xml", &body("size=\"big\""), &["FILE:4:7", "not a number"]);
    // Finite but absurd: a box this big makes MuJoCo's contact math NaN, a fatal error.
    case("huge.xml", &body("type=\"box\" size=\"1e300 1 1\""), &["FILE:4:7", "1e300 is absurd"]);
    case("far.xml", &body("pos=\"0 0 -2e15\" size=\"1\""), &["FILE:4:7", "is absurd"]);
}

#[test]
fn a_body_tree_ten_thousand_deep() {
    let mut s = String::from("<mujoco><worldbody>\n");
    for _ in 0..10_000 {
        s.push_str("<body>");
    }
    s.push_str("<geom size=\"0.1\"/>");
    for _ in 0..10_000 {
        s.push_str("</body>");
    }
    s.push_str("</worldbody></mujoco>\n");
    case("deep.xml", &s, &["FILE:2:", "nest deeper"]);
}

#[test]
fn a_hundred_megabyte_file() {
    let dir = tempdir();
    let f = dir.path().join("huge.xml");
    let file = std::fs::File::create(&f).unwrap();
    file.set_len(100 << 20).unwrap();
    refused(&f, &["huge.xml:1:1", "over the limit"]);
}

#[test]
fn a_dtd_with_entities() {
    let text = "<?xml version=\"1.0\"?>\n<!DOCTYPE lolz [\n <!ENTITY lol \"lol\">\n <!ENTITY lol2 \"&lol;&lol;&lol;&lol;\">\n]>\n<mujoco model=\"&lol2;\"/>\n";
    case("dtd.xml", text, &["FILE:1:1", "DTD"]);
}

#[test]
fn a_file_mujoco_rejects() {
    let text = "<mujoco>\n  <worldbody>\n    <body>\n      <geom type=\"capsule\" size=\"0.1\"/>\n    </body>\n  </worldbody>\n  <actuator>\n    <motor joint=\"nope\"/>\n  </actuator>\n</mujoco>\n";
    let err = case("rej.xml", text, &["MuJoCo"]);
    assert!(err.contains("rej.xml"), "{err}");
}

#[test]
fn not_utf8_and_not_a_file() {
    let dir = tempdir();
    let f = dir.path().join("bin.xml");
    std::fs::write(&f, [0xff, 0xfe, 0x00, 0x3c]).unwrap();
    refused(&f, &["bin.xml:1:1"]);
    refused(&dir.path().join("absent.xml"), &["absent.xml", "cannot read"]);
}

#[test]
fn found_by_fuzzing_repeated_default_classes_and_an_empty_connect_anchor() {
    // A class defined twice made itself its own parent (lookups never ended).
    case(
        "dup.xml",
        r#"<mujoco><default><default class="a"><default class="a"/></default></default>
        <worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>"#,
        &["FILE:1:", "repeated default class name 'a'"],
    );
    // MuJoCo 3.17 aborts the whole process on this one instead of reporting an error.
    case(
        "anchor.xml",
        r#"<mujoco><worldbody><body name="b"><freejoint/><geom size="0.1"/></body></worldbody>
        <equality><connect body1="b" anchor=" "/></equality></mujoco>"#,
        &["FILE:2:", "anchor", "needs numbers"],
    );
}
