//! Parse -> write -> parse keeps the tree; written files compile to the same model; writing is
//! byte-stable; includes resolve, flatten and fail cleanly.

mod common;
use common::*;
use nge::mjcf::{Document, MjcfError};
use nge::sim;

#[test]
fn every_bundled_model_round_trips_to_the_same_tree_and_model() {
    let dir = tempdir();
    for path in all_models() {
        let doc = Document::load(&path).unwrap();
        let text = doc.to_xml();
        let out = write(dir.path(), "rt.xml", &text);
        let again = Document::load(&out).unwrap();
        assert_eq!(
            strip(&doc.extract(doc.root().id())),
            strip(&again.extract(again.root().id())),
            "{}",
            path.display()
        );
        assert_eq!(text, again.to_xml(), "writing is not byte-stable for {}", path.display());
        let a = sim::stats(&sim::compile_file(&path).unwrap());
        let b = sim::stats(&sim::compile_file(&out).unwrap());
        assert_eq!(a, b, "{}", path.display());
    }
}

#[test]
fn comments_unknown_elements_and_attribute_order_survive() {
    let src = r#"<mujoco model="m">
  <!-- a comment -->
  <custom_thing foo="1" bar="two"/>
  <worldbody>
    <body name="b" pos="0 0 1" zzz="3" aaa="1">
      <geom size="0.1" type="sphere"/>
    </body>
  </worldbody>
</mujoco>"#;
    let doc = Document::parse_str(src, "m.xml").unwrap();
    let text = doc.to_xml();
    assert!(text.contains("<!-- a comment -->"), "{text}");
    assert!(text.contains(r#"<custom_thing foo="1" bar="two"/>"#), "{text}");
    assert!(text.contains(r#"<body name="b" pos="0 0 1" zzz="3" aaa="1">"#), "{text}");
    assert!(text.contains(r#"<geom size="0.1" type="sphere"/>"#), "{text}");
}

#[test]
fn special_characters_are_escaped_and_restored() {
    let src = r#"<mujoco model="a &amp; b &lt;c&gt;"><worldbody/></mujoco>"#;
    let doc = Document::parse_str(src, "m.xml").unwrap();
    assert_eq!(doc.root().attr("model"), Some("a & b <c>"));
    let again = Document::parse_str(&doc.to_xml(), "m.xml").unwrap();
    assert_eq!(again.root().attr("model"), Some("a & b <c>"));
}

const ROBOT: &str = r#"<mujoco>
  <include file="parts/defaults.xml"/>
  <worldbody>
    <body name="torso" pos="0 0 1">
      <freejoint/>
      <geom size="0.1"/>
      <include file="parts/leg.xml"/>
    </body>
  </worldbody>
  <actuator><motor joint="hip"/></actuator>
</mujoco>"#;

#[test]
fn includes_resolve_recursively_relative_to_the_including_file_and_flatten() {
    let dir = tempdir();
    let main = write(dir.path(), "robot.xml", ROBOT);
    write(
        dir.path(),
        "parts/defaults.xml",
        r#"<mujoco><default><geom type="capsule" size="0.05 0.2"/></default></mujoco>"#,
    );
    write(
        dir.path(),
        "parts/leg.xml",
        r#"<mujoco><body name="leg" pos="0 0 -0.2"><joint name="hip" axis="0 1 0"/><geom size="0.05 0.2"/><include file="foot.xml"/></body></mujoco>"#,
    );
    write(
        dir.path(),
        "parts/foot.xml",
        r#"<mujoco><body name="foot" pos="0 0 -0.4"><geom size="0.05 0.1"/></body></mujoco>"#,
    );
    let doc = Document::load(&main).unwrap();
    assert!(doc.has_includes());
    assert!(doc.to_xml().contains(r#"<include file="parts/leg.xml"/>"#), "includes are written back as includes");
    let flat = doc.flattened();
    assert!(!flat.has_includes());
    let out = write(dir.path(), "flat.xml", &flat.to_xml());
    let a = sim::stats(&sim::compile_file(&main).unwrap());
    let b = sim::stats(&sim::compile_file(&out).unwrap());
    assert_eq!(a, b);
    assert_eq!(a.nbody, 4);
}

fn include_error(files: &[(&str, &str)]) -> String {
    let dir = tempdir();
    for (name, text) in files {
        write(dir.path(), name, text);
    }
    match Document::load(&dir.path().join(files[0].0)) {
        Err(e @ MjcfError::Include { .. }) => e.to_string(),
        other => panic!("expected an include error, got {other:?}"),
    }
}

#[test]
fn include_cycles_escapes_absolute_and_missing_files_are_clear_errors() {
    let cyc = include_error(&[
        ("a.xml", r#"<mujoco><include file="b.xml"/></mujoco>"#),
        ("b.xml", "<mujoco>\n<include file=\"a.xml\"/></mujoco>"),
    ]);
    assert!(cyc.contains("cycle") && cyc.contains("b.xml:2:1"), "{cyc}");
    let esc = include_error(&[("a.xml", r#"<mujoco><include file="../outside.xml"/></mujoco>"#)]);
    assert!(esc.contains("a.xml:1:9") && (esc.contains("leaves") || esc.contains("cannot open")), "{esc}");
    let abs = include_error(&[("a.xml", r#"<mujoco><include file="/etc/passwd"/></mujoco>"#)]);
    assert!(abs.contains("absolute"), "{abs}");
    let missing = include_error(&[("a.xml", r#"<mujoco><include file="nope.xml"/></mujoco>"#)]);
    assert!(missing.contains("cannot open"), "{missing}");
}

#[test]
fn an_include_escaping_through_a_symlink_is_refused() {
    let outside = tempdir();
    write(outside.path(), "secret.xml", "<mujoco/>");
    let dir = tempdir();
    std::os::unix::fs::symlink(outside.path().join("secret.xml"), dir.path().join("link.xml")).unwrap();
    let main = write(dir.path(), "a.xml", r#"<mujoco><include file="link.xml"/></mujoco>"#);
    let err = Document::load(&main).unwrap_err().to_string();
    assert!(err.contains("leaves the model's folder"), "{err}");
}
