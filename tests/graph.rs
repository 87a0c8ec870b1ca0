//! The body graph on the bundled creatures and on hand-written robots: node kinds, edges, the
//! node driving each actuator, attribute vector lengths, and MuJoCo ids that match MuJoCo's own.

mod common;
use common::*;
use mujoco_rs::prelude::*;
use nge::mjcf::graph::{BODY_ATTRS, JOINT_ATTRS, ROOT_ATTRS, RootKind};
use nge::mjcf::{BodyGraph, Document, NodeKind, View};
use nge::sim;

fn graph_of(doc: &Document) -> BodyGraph {
    let view = View::new(doc).unwrap();
    BodyGraph::build(doc, &view).unwrap()
}

#[test]
fn bundled_creatures_have_the_expected_graphs() {
    let expect = [
        ("fish", 4, 9, RootKind::Free),
        ("walker", 7, 6, RootKind::Planar),
        ("cheetah", 7, 6, RootKind::Planar),
        ("hopper", 4, 3, RootKind::Planar),
    ];
    for (path, (name, bodies, joints, root)) in assets().iter().zip(expect) {
        let g = graph_of(&load(path));
        assert_eq!(g.body_count(), bodies, "{name}");
        assert_eq!(g.of_kind(NodeKind::Joint).len(), joints, "{name}");
        assert_eq!(g.root_kind, root, "{name}");
        assert_eq!(g.actuators.len(), joints, "{name}: every actuator maps to a node");
        for n in &g.nodes {
            let len = match n.kind {
                NodeKind::Root => ROOT_ATTRS,
                NodeKind::Body => BODY_ATTRS,
                NodeKind::Joint => JOINT_ATTRS,
                NodeKind::Tendon => nge::mjcf::graph::TENDON_ATTRS,
            };
            assert_eq!(n.attributes.len(), len, "{name} node {}", n.name);
            assert!(
                n.attributes.iter().all(|x| x.is_finite() && x.abs() <= 2.0),
                "{name} {}: {:?}",
                n.name,
                n.attributes
            );
        }
    }
}

#[test]
fn mujoco_ids_of_nodes_match_mujoco_names() {
    for path in all_models() {
        let doc = load(&path);
        let g = graph_of(&doc);
        let model = sim::compile_file(&path).unwrap();
        for n in g.nodes.iter().filter(|n| !n.name.starts_with("body") || n.kind == NodeKind::Root) {
            let obj = match n.kind {
                NodeKind::Root | NodeKind::Body => MjtObjBase::mjOBJ_BODY,
                NodeKind::Joint => MjtObjBase::mjOBJ_JOINT,
                NodeKind::Tendon => MjtObjBase::mjOBJ_TENDON,
            };
            assert_eq!(model.name_to_id(obj, &n.name), Some(n.mj_id), "{}: {}", path.display(), n.name);
        }
        for a in &g.actuators {
            if let Some(name) = &a.name {
                assert_eq!(model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name), Some(a.index));
            }
        }
    }
}

const TENDON_ROBOT: &str = r#"<mujoco>
  <compiler angle="radian"/>
  <default>
    <default class="limb"><joint type="hinge" axis="0 1 0" range="-1 1"/><geom type="capsule" size="0.05"/></default>
  </default>
  <worldbody>
    <body name="static" pos="3 0 0"><geom size="0.1"/></body>
    <body name="base" pos="0 0 1" childclass="limb">
      <freejoint name="free"/>
      <geom type="box" size="0.2 0.1 0.05"/>
      <frame pos="0.2 0 0" euler="0 0 1.5708">
        <body name="arm" pos="0 0 0">
          <joint name="a1"/>
          <joint name="a2" axis="1 0 0"/>
          <geom fromto="0 0 0 0.3 0 0"/>
          <site name="tip" pos="0.3 0 0"/>
          <body name="hand" pos="0.3 0 0"><geom fromto="0 0 0 0.1 0 0"/></body>
        </body>
      </frame>
    </body>
  </worldbody>
  <tendon><fixed name="coupled"><joint joint="a1" coef="1"/><joint joint="a2" coef="-1"/></fixed></tendon>
  <actuator>
    <motor name="m_a1" joint="a1"/>
    <position name="p_t" tendon="coupled" kp="10"/>
    <general name="g_site" site="tip" gear="0 0 1 0 0 0"/>
  </actuator>
</mujoco>"#;

#[test]
fn tendons_frames_sites_childclass_and_static_bodies() {
    let doc = Document::parse_str(TENDON_ROBOT, "t.xml").unwrap();
    let g = graph_of(&doc);
    let names: Vec<(&str, NodeKind)> = g.nodes.iter().map(|n| (n.name.as_str(), n.kind)).collect();
    assert_eq!(names[0], ("base", NodeKind::Root));
    assert!(names.contains(&("arm", NodeKind::Body)) && names.contains(&("hand", NodeKind::Body)));
    assert!(names.contains(&("a1", NodeKind::Joint)) && names.contains(&("coupled", NodeKind::Tendon)));
    let node = |n: &str| g.nodes.iter().find(|x| x.name == n).unwrap().id;
    let driven: Vec<usize> = g.actuators.iter().map(|a| a.node).collect();
    assert_eq!(driven, vec![node("a1"), node("coupled"), node("arm")]);
    let tendon_edges = g.edges.iter().filter(|(a, _, _)| *a == node("coupled")).count();
    assert_eq!(tendon_edges, 2);
    let model = nge::sim::compile_doc(&doc).unwrap();
    assert_eq!(model.name_to_id(MjtObjBase::mjOBJ_BODY, "arm"), Some(g.nodes[node("arm")].mj_id));
    assert_eq!(model.name_to_id(MjtObjBase::mjOBJ_JOINT, "a2"), Some(g.nodes[node("a2")].mj_id));
    // The hinge a1 turns about y in the arm's frame, which the frame turned 90 degrees about z.
    let a = &g.nodes[node("a1")].attributes;
    assert!((a[3] + 1.0).abs() < 1e-3 && a[4].abs() < 1e-3, "axis in parent frame: {a:?}");
}

#[test]
fn an_actuator_on_a_missing_joint_is_an_error_with_a_position() {
    let doc = Document::parse_str("<mujoco>\n<worldbody><body><joint name=\"j\"/><geom size=\"1\"/></body></worldbody>\n<actuator><motor joint=\"k\"/></actuator></mujoco>", "x.xml").unwrap();
    let view = View::new(&doc).unwrap();
    let err = BodyGraph::build(&doc, &view).unwrap_err().to_string();
    assert!(err.starts_with("x.xml:3:11") && err.contains("no such joint"), "{err}");
}

#[test]
fn defaults_and_compiler_settings_are_resolved_in_the_view_only() {
    let src = r#"<mujoco><compiler angle="radian" eulerseq="zyx"/>
      <default><geom type="capsule"/><default class="big"><geom size="0.5 1"/></default></default>
      <worldbody><body name="b" childclass="big"><joint type="slide"/><geom euler="0 0 1.5707963"/></body></worldbody></mujoco>"#;
    let doc = Document::parse_str(src, "d.xml").unwrap();
    let view = View::new(&doc).unwrap();
    let body = doc.root().child("worldbody").unwrap().child("body").unwrap();
    let geom = body.child("geom").unwrap();
    assert_eq!(view.get(geom, "size"), Some("0.5 1"));
    assert_eq!(view.get(geom, "type"), Some("capsule"));
    assert_eq!(geom.attr("size"), None, "the author's attributes are untouched");
    let q = view.orientation(geom).unwrap();
    let x = q * nalgebra::Vector3::x();
    assert!((x - nalgebra::Vector3::x()).norm() < 1e-6, "euler with zyx: first angle about z ({x:?})");
    assert!(doc.to_xml().contains(r#"<geom euler="0 0 1.5707963"/>"#));
}

#[test]
fn coordinate_global_is_refused_with_a_hint() {
    let doc = Document::parse_str(r#"<mujoco><compiler coordinate="global"/><worldbody/></mujoco>"#, "g.xml").unwrap();
    let err = View::new(&doc).unwrap_err().to_string();
    assert!(err.contains("g.xml:1:9") && err.contains("local coordinates"), "{err}");
}

/// Our reading of every orientation form agrees with MuJoCo's compiled body orientation.
#[test]
fn orientations_agree_with_mujoco() {
    let forms = [
        ("", r#"euler="30 60 -20""#),
        (r#"<compiler eulerseq="XYZ"/>"#, r#"euler="30 60 -20""#),
        (r#"<compiler eulerseq="zyx"/>"#, r#"euler="10 -40 70""#),
        (r#"<compiler eulerseq="ZXZ" angle="radian"/>"#, r#"euler="0.3 1.1 -0.4""#),
        ("", r#"axisangle="1 2 3 45""#),
        ("", r#"quat="0.3 0.1 -0.5 0.8""#),
        ("", r#"xyaxes="0 1 0.2 -1 0 0.4""#),
        ("", r#"zaxis="0.2 -0.4 1""#),
        ("", r#"zaxis="0 0 -1""#),
    ];
    for (compiler, attr) in forms {
        let src = format!(
            "<mujoco>{compiler}<worldbody><body name=\"b\" {attr}><geom size=\"0.1\"/></body></worldbody></mujoco>"
        );
        let doc = Document::parse_str(&src, "o.xml").unwrap();
        let view = View::new(&doc).unwrap();
        let body = doc.root().child("worldbody").unwrap().child("body").unwrap();
        let ours = view.orientation(body).unwrap();
        let model = nge::sim::compile_doc(&doc).unwrap();
        let q = nge::sim::stability::body_frames(&model)[1].1;
        let theirs = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        assert!(ours.angle_to(&theirs) < 1e-6, "{compiler} {attr}: ours {ours:?} vs MuJoCo {theirs:?}");
    }
}

#[test]
fn mirrored_limbs_get_different_attributes() {
    // The walker's two legs are the same but for their side: a policy that makes weights from
    // attributes would otherwise drive both legs alike.
    let g = graph_of(&load(&root().join("assets/walker.xml")));
    let attrs = |name: &str| g.nodes.iter().find(|n| n.name == name).unwrap().attributes.clone();
    for part in ["hip", "knee", "ankle", "thigh", "leg", "foot"] {
        let (l, r) = (attrs(&format!("left_{part}")), attrs(&format!("right_{part}")));
        assert_ne!(l, r, "{part}");
        let gap = l.iter().zip(&r).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(gap > 0.5, "{part}: the sides differ by {gap} only");
    }
}

#[test]
fn a_limb_turned_by_its_frame_points_another_way_in_its_attributes() {
    // Pert-Graph turns a limb by giving its body a quat: the limb's direction (A(u) 12..15) is
    // read in the root's frame, so the turn shows; the geom alone did not change.
    let doc = load(&root().join("assets/cheetah.xml"));
    let turned =
        doc.to_xml().replace(r#"name="bthigh" pos="-0.5 0 0""#, r#"name="bthigh" pos="-0.5 0 0" quat="0 0 1 0""#);
    let turned = Document::parse_str(&turned, "turned.xml").unwrap();
    let axis = |d: &Document| {
        let g = graph_of(d);
        g.nodes.iter().find(|n| n.name == "bthigh" && n.kind == NodeKind::Body).unwrap().attributes[12..15].to_vec()
    };
    let (before, after) = (axis(&doc), axis(&turned));
    for i in 0..3 {
        assert!((after[i] + before[i]).abs() < 1e-6, "turned half a circle about y: {before:?} -> {after:?}");
    }
    assert!(before[0].abs() + before[2].abs() > 0.5, "the thigh has a direction in the plane: {before:?}");
}

#[test]
fn a_body_plan_is_the_tree_without_its_numbers() {
    let paths = assets();
    let (walker, cheetah, hopper) = (load(&paths[1]), load(&paths[2]), load(&paths[3]));
    let leg = "J(B(J(B(J(B())))))";
    assert_eq!(graph_of(&walker).plan(), format!("R({leg}{leg})"), "two legs of three hinged segments");
    // The cheetah's tree is the walker's with other sizes, names and poses.
    assert_eq!(graph_of(&cheetah).plan(), graph_of(&walker).plan());
    assert_eq!(graph_of(&hopper).plan(), format!("R({leg})"));
    // Limbs in the other order in the file: the same plan; one more hinge: another.
    let robot = |limbs: [&str; 2]| {
        let xml = format!(
            r#"<mujoco><worldbody><body name="torso"><freejoint/><geom size="0.1"/>{}{}</body></worldbody></mujoco>"#,
            limbs[0], limbs[1]
        );
        graph_of(&Document::parse_str(&xml, "plan.xml").unwrap()).plan()
    };
    let short = r#"<body pos="0.2 0 0"><joint axis="0 1 0"/><geom size="0.05"/></body>"#;
    let long = r#"<body pos="-0.3 0 0"><joint axis="0 0 1"/><geom size="0.02"/>
        <body pos="0.1 0 0"><joint/><geom size="0.02"/></body></body>"#;
    assert_eq!(robot([short, long]), robot([long, short]));
    assert_eq!(robot([short, long]), "R(J(B())J(B(J(B()))))");
    let stiff = r#"<body pos="0.2 0 0"><geom size="0.05"/></body>"#;
    assert_eq!(robot([stiff, long]), "R(B()J(B(J(B()))))", "a welded body is a node without a joint");
}
