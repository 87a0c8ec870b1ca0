//! The four mutations: every result compiles in MuJoCo (long random chains on every template and
//! asset, proptest), results are deterministic for a seed, bookkeeping repairs what refers to
//! removed parts, and mirrored copies are the exact reflection in MuJoCo's compiled positions.

mod common;
use common::*;
use nalgebra::Vector3;
use nge::mjcf::mutate::{mutate, mutate_chain};
use nge::mjcf::{BodyGraph, DesignSpace, Document, ElementRef, Op, Request, View};
use nge::sim;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn space_for(path: &std::path::Path) -> DesignSpace {
    nge::templates::get(task_of(path)).unwrap().space().unwrap()
}

fn with_op(op: Op) -> Request {
    Request { op: Some(op), ..Request::default() }
}

fn compiles(doc: &Document, what: &str) -> mujoco_rs::prelude::MjModel {
    sim::compile_doc(doc).unwrap_or_else(|e| panic!("{what}: {e}\n{}", doc.to_xml()))
}

#[test]
fn each_operator_on_each_bundled_model_compiles_and_changes_what_it_should() {
    for path in all_models() {
        let doc = load(&path);
        let space = space_for(&path);
        let before = sim::stats(&compiles(&doc, "original"));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut rng).unwrap();
        let s = sim::stats(&compiles(&grown, "add-node"));
        // One limb, or a leg of up to `leg_segments` (the walker's: 2), each with its joints; with
        // `pair` (the walker's) maybe twice that.
        let limbs = m.added.len();
        let most = space.limb.leg_segments * if space.mutation.pair > 0.0 { 2 } else { 1 };
        assert!((1..=most).contains(&limbs), "{}: {limbs} limbs", path.display());
        assert_eq!(s.nbody, before.nbody + limbs, "{}", path.display());
        assert_eq!(s.nu, before.nu + limbs * space.limb.joint_axes.len());
        assert_eq!(s.njnt, before.njnt + limbs * space.limb.joint_axes.len());
        let (copied, m) = mutate(&grown, &space, with_op(Op::AddGraph), &mut rng).unwrap();
        let s2 = sim::stats(&compiles(&copied, "add-graph"));
        assert_eq!(s2.nbody, s.nbody + m.added.len());
        assert!(s2.nu > s.nu, "copied joints get actuators");
        let (smaller, m) = mutate(&copied, &space, with_op(Op::DelGraph), &mut rng).unwrap();
        let s3 = sim::stats(&compiles(&smaller, "del-graph"));
        assert_eq!(s3.nbody, s2.nbody - m.removed.len());
        let (perturbed, _) = mutate(&smaller, &space, with_op(Op::PertGraph), &mut rng).unwrap();
        let s4 = sim::stats(&compiles(&perturbed, "pert-graph"));
        assert_eq!((s4.nbody, s4.njnt, s4.nu), (s3.nbody, s3.njnt, s3.nu), "pert keeps the topology");
    }
}

#[test]
fn mutations_are_deterministic_for_a_seed() {
    let path = &assets()[1];
    let doc = load(path);
    let space = space_for(path);
    let run = |seed| {
        mutate_chain(&doc, &space, Request::default(), 8, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap().0.to_xml()
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

#[test]
fn the_inferred_design_space_of_an_imported_robot_is_usable() {
    for path in assets() {
        let doc = load(&path);
        let view = View::new(&doc).unwrap();
        let graph = BodyGraph::build(&doc, &view).unwrap();
        let space = DesignSpace::infer(&doc, &view, &graph).unwrap();
        space.check().unwrap();
        let (out, _) = mutate_chain(&doc, &space, Request::default(), 12, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        compiles(&out, &format!("inferred chain on {}", path.display()));
    }
    let fish = load(&assets()[0]);
    let view = View::new(&fish).unwrap();
    let space = DesignSpace::infer(&fish, &view, &BodyGraph::build(&fish, &view).unwrap()).unwrap();
    assert_eq!(space.symmetry_normal, [1.0, 0.0, 0.0], "the fish's fins mirror about x");
    assert_eq!(space.limb.geom, "ellipsoid");
    assert_eq!(space.limb.joint_axes.len(), 3);
}

const BOOKKEEPING: &str = r#"<mujoco>
  <worldbody>
    <body name="torso" pos="0 0 1">
      <freejoint name="root"/>
      <geom name="torso" type="capsule" fromto="-0.3 0 0 0.3 0 0" size="0.05"/>
      <body name="leg" pos="0.3 0 0">
        <joint name="hip" axis="0 1 0" range="-45 45"/>
        <geom name="leg" type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/>
        <site name="foot_site" pos="0 0 -0.3"/>
        <body name="foot" pos="0 0 -0.3">
          <joint name="ankle" axis="0 1 0" range="-30 30"/>
          <geom name="foot" type="capsule" fromto="0 0 0 0.1 0 0" size="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><exclude body1="torso" body2="foot"/><pair geom1="torso" geom2="foot"/></contact>
  <tendon><fixed name="t"><joint joint="hip" coef="1"/><joint joint="ankle" coef="1"/></fixed></tendon>
  <equality><joint joint1="hip" joint2="ankle"/></equality>
  <actuator><motor name="m_hip" joint="hip"/><motor name="m_ankle" joint="ankle"/><motor name="m_t" tendon="t"/></actuator>
  <sensor><jointpos joint="ankle"/><touch site="foot_site"/><actuatorfrc actuator="m_hip"/></sensor>
  <keyframe><key name="k" qpos="0 0 1 1 0 0 0 0.1 0.2" ctrl="1 2 3"/></keyframe>
</mujoco>"#;

fn small_space() -> DesignSpace {
    let mut s = walker_template().1;
    s.limb.planar = false;
    s.min_bodies = 1;
    s.mutation.pair = 0.0;
    s
}

#[test]
fn deleting_a_subtree_repairs_actuators_sensors_tendons_contacts_equalities_and_keys() {
    let doc = Document::parse_str(BOOKKEEPING, "b.xml").unwrap();
    compiles(&doc, "original");
    let space = small_space();
    // Try seeds until Del-Graph removes the foot only (the leg alone would take everything).
    for seed in 0..50 {
        let (out, m) = mutate(&doc, &space, with_op(Op::DelGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&out, "del-graph");
        let xml = out.to_xml();
        if m.removed == vec!["foot".to_string()] {
            assert!(!xml.contains("exclude") && !xml.contains("<pair"), "{xml}");
            assert!(xml.contains(r#"<joint joint="hip" coef="1"/>"#) && !xml.contains(r#"joint="ankle""#), "{xml}");
            let equality_joints = out
                .root()
                .descendants()
                .into_iter()
                .filter(|e| e.tag() == "equality")
                .flat_map(|e| e.elements())
                .filter(|e| e.tag() == "joint")
                .count();
            assert_eq!(equality_joints, 0, "the joint equality on the removed ankle is gone: {xml}");
            assert!(xml.contains("m_hip") && xml.contains("m_t") && !xml.contains("m_ankle"), "{xml}");
            assert!(xml.contains("foot_site") && xml.contains("actuatorfrc"), "{xml}");
            assert!(xml.contains(r#"qpos="0 0 1 1 0 0 0 0.1""#), "qpos keeps the hip's value: {xml}");
            assert!(xml.contains(r#"ctrl="1 3""#), "ctrl keeps the remaining actuators: {xml}");
            return;
        }
    }
    panic!("no seed removed the foot alone");
}

#[test]
fn adding_to_a_model_with_keyframes_extends_them() {
    let doc = Document::parse_str(BOOKKEEPING, "b.xml").unwrap();
    let (out, _) = mutate(&doc, &small_space(), with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let model = compiles(&out, "add-node");
    assert_eq!(model.nq(), 10);
    assert!(out.to_xml().contains(r#"qpos="0 0 1 1 0 0 0 0.1 0.2 0""#), "{}", out.to_xml());
}

/// A mirrored Add-Graph copy is the exact reflection of its source in MuJoCo's compiled body
/// frames, in the frame of the parent it is attached to.
#[test]
fn mirrored_copies_are_exact_reflections_in_mujoco() {
    use nalgebra::{Matrix3, Quaternion, UnitQuaternion};
    let frame = |f: &([f64; 3], [f64; 4])| {
        (Vector3::from(f.0), UnitQuaternion::from_quaternion(Quaternion::new(f.1[0], f.1[1], f.1[2], f.1[3])))
    };
    for path in assets() {
        let doc = load(&path);
        let mut space = space_for(&path);
        // Any sub-tree may be copied, a shin beside a shin too (the walker's template keeps legs
        // chains, where a thigh has no room for a second shin).
        (space.max_bodies, space.limb.max_children) = (40, 0);
        let mut checked = 0;
        for seed in 0..6 {
            let req = Request { op: Some(Op::AddGraph), mirror: Some(true), keep_topology: false };
            let (out, m) = mutate(&doc, &space, req, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            assert!(m.mirrored);
            let model = compiles(&out, "mirror");
            let frames = sim::stability::body_frames(&model);
            let id = |name: &str| sim::stability::body_id(&model, name).unwrap_or_else(|| panic!("no body {name}"));
            let (pp, pr) = frame(&frames[id(&m.target)]);
            let root = BodyGraph::build(&out, &View::new(&out).unwrap()).unwrap().nodes[0].mj_id;
            let n = pr.inverse() * (frame(&frames[root]).1 * Vector3::from(space.symmetry_normal).normalize());
            let mirror = Matrix3::identity() - 2.0 * n * n.transpose();
            // A planar robot's limb in its own plane, its own image, has its copy moved beside it
            // along the normal (the whole copied sub-tree alike).
            let at = |name: &str| pr.inverse() * (frame(&frames[id(name)]).0 - pp);
            let (src0, copy0) = (at(&m.copied_from[0]), at(&m.added[0]));
            let shift = copy0 - mirror * src0;
            if shift.norm() > 1e-7 {
                assert!(space.limb.planar && (mirror * src0 - src0).norm() < 1e-9, "{}: moved copy", path.display());
                assert!(shift.cross(&n).norm() < 1e-7 && shift.dot(&n) > 0.0, "{}: beside along n", path.display());
            }
            for (src, copy) in m.copied_from.iter().zip(&m.added) {
                let (sp, sr) = frame(&frames[id(src)]);
                let (cp, cr) = frame(&frames[id(copy)]);
                let expected = mirror * (pr.inverse() * (sp - pp)) + shift;
                let got = pr.inverse() * (cp - pp);
                assert!((got - expected).norm() < 1e-7, "{}: {copy} at {got:?}, expected {expected:?}", path.display());
                let want_rot = mirror * (pr.inverse() * sr).to_rotation_matrix().matrix() * mirror;
                let got_rot = (pr.inverse() * cr).to_rotation_matrix().into_inner();
                assert!((got_rot - want_rot).norm() < 1e-7, "{}: {copy} orientation", path.display());
                checked += 1;
            }
        }
        assert!(checked >= 6, "{}: only {checked} mirrored bodies checked", path.display());
    }
}

fn chain_strategy() -> impl Strategy<Value = (usize, u64, usize)> {
    (0..all_models().len(), any::<u64>(), 5usize..40)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Long random chains of mutations on every template and asset always compile.
    #[test]
    fn random_mutation_chains_always_compile((model, seed, len) in chain_strategy()) {
        let path = &all_models()[model];
        let mut space = space_for(path);
        // Half the chains also split limbs (Add-Node's knee, off in the bundled spaces).
        space.limb.split = if seed % 2 == 0 { 0.0 } else { 0.5 };
        let mut doc = load(path);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for step in 0..len {
            match mutate(&doc, &space, Request::default(), &mut rng) {
                Ok((next, _)) => doc = next,
                Err(nge::mjcf::MjcfError::Mutation { .. }) => continue,
                Err(e) => panic!("{}: step {step}: {e}", path.display()),
            }
            let model = compiles(&doc, &format!("{} step {step}", path.display()));
            let n = BodyGraph::build(&doc, &View::new(&doc).unwrap()).unwrap().body_count();
            prop_assert!(n >= space.min_bodies && n <= space.max_bodies);
            prop_assert_eq!(model.nbody() as usize - 1 - static_bodies(&doc), n);
        }
    }
}

/// Bodies of the worldbody that are not part of the robot.
fn static_bodies(doc: &Document) -> usize {
    let wb = doc.root().child("worldbody").unwrap();
    wb.elements().iter().filter(|e| e.tag() == "body").count() - 1
}

const MESH_ROBOT: &str = r#"<mujoco>
  <compiler meshdir="meshes"/>
  <asset><mesh name="tet" file="tet.obj"/></asset>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 0.5">
      <freejoint/>
      <geom type="mesh" mesh="tet"/>
      <body name="leg" pos="0.05 0 0">
        <joint name="hip" axis="0 1 0" range="-30 30"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02"/>
        <geom type="mesh" mesh="tet" pos="0 0 -0.2"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="hip" gear="5"/></actuator>
</mujoco>"#;

/// Mesh geoms are kept (opaque to the graph) and their files still resolve when a mutated
/// robot is compiled from memory.
#[test]
fn robots_with_mesh_geoms_mutate_and_compile() {
    let dir = tempdir();
    write(
        dir.path(),
        "meshes/tet.obj",
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    );
    let path = write(dir.path(), "robot.xml", MESH_ROBOT);
    let doc = load(&path);
    let view = View::new(&doc).unwrap();
    let graph = BodyGraph::build(&doc, &view).unwrap();
    assert_eq!(graph.body_count(), 2);
    let space = DesignSpace::infer(&doc, &view, &graph).unwrap();
    assert_eq!(space.limb.geom, "capsule");
    let (out, _) = mutate_chain(&doc, &space, Request::default(), 10, &mut ChaCha8Rng::seed_from_u64(2)).unwrap();
    let model = compiles(&out, "mesh robot");
    assert!(model.nmesh() >= 1);
    assert!(out.to_xml().contains(r#"<mesh name="tet" file="tet.obj"/>"#), "assets are written back as they were");
}

#[test]
fn a_copied_tendon_driven_limb_keeps_all_its_actuators() {
    let xml = r#"<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>
      <body name="torso" pos="0 0 0.5"><freejoint/><geom name="torso" type="sphere" size="0.1"/>
        <body name="thigh" pos="0.1 0 0"><joint name="hip" axis="0 1 0" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03"/><site name="thigh_site" pos="0.1 0 0.03"/>
          <body name="shin" pos="0.2 0 0"><joint name="knee" axis="0 1 0" range="-30 30"/>
            <geom type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/><site name="shin_site" pos="0 0 -0.1"/></body></body>
      </body></worldbody>
      <tendon>
        <fixed name="leg"><joint joint="hip" coef="1"/><joint joint="knee" coef="0.5"/></fixed>
        <spatial name="cable"><site site="thigh_site"/><site site="shin_site"/></spatial>
        <fixed name="torso_to_leg"><joint joint="hip" coef="1"/></fixed>
      </tendon>
      <actuator><motor name="leg_drive" tendon="leg" gear="5"/><motor name="cable_drive" tendon="cable" gear="5"/>
        <motor name="hip_motor" joint="hip"/></actuator></mujoco>"#;
    let doc = Document::parse_str(xml, "tendons").unwrap();
    let view = View::new(&doc).unwrap();
    let space = DesignSpace::infer(&doc, &view, &BodyGraph::build(&doc, &view).unwrap()).unwrap();
    let req = Request { op: Some(Op::AddGraph), mirror: Some(false), keep_topology: false };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (copy, m) = (0..20)
        .map(|_| mutate(&doc, &space, req, &mut rng).unwrap())
        .find(|(_, m)| m.copied_from.first().is_some_and(|s| s == "thigh"))
        .expect("a copy of the thigh within 20 draws");
    let before = sim::stats(&compiles(&doc, "original"));
    let after = sim::stats(&compiles(&copy, "copy"));
    // The copied leg has its hip motor, its tendon drive and its cable drive; the third tendon
    // spans only the hip, so it lies within the copy and is copied too (it has no actuator).
    assert_eq!(m.added.len(), 2);
    assert_eq!(after.nu, before.nu + 3, "{}", copy.to_xml());
    let xml = copy.to_xml();
    for t in ["leg_1", "cable_1", "torso_to_leg_1"] {
        assert!(xml.contains(&format!("name=\"{t}\"")), "tendon {t} copied: {xml}");
    }
    let graph = BodyGraph::build(&copy, &View::new(&copy).unwrap()).unwrap();
    assert_eq!(graph.actuators.len(), 6, "every actuator has its driving node");
}

#[test]
fn limbs_grown_on_a_robot_without_limbs_fit_its_size() {
    let xml = r#"<mujoco><worldbody><body name="head"><freejoint/><geom type="sphere" size="0.04"/></body>
      </worldbody></mujoco>"#;
    let doc = Document::parse_str(xml, "head").unwrap();
    let view = View::new(&doc).unwrap();
    let space = DesignSpace::infer(&doc, &view, &BodyGraph::build(&doc, &view).unwrap()).unwrap();
    assert!(space.bounds.radius[1] <= 0.04 && space.bounds.length[1] <= 0.04, "{:?}", space.bounds);
    let (grown, _) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    let model = compiles(&grown, "grown head");
    let masses = model.body_mass();
    assert!(masses[2] < 2.0 * masses[1], "the new limb weighs {} against the head's {}", masses[2], masses[1]);
    let gear = space.bounds.gear.expect("a gear sized by the robot's weight");
    // A 0.27 kg head's weight times 4 cm is 0.1 N m: gears around that, not 1 or 100.
    assert!(gear[0] > 0.02 && gear[1] < 0.25, "{gear:?}");
}

#[test]
fn a_copy_of_unnamed_bodies_names_them_and_reports_each() {
    let xml = r#"<mujoco><worldbody><body name="t"><freejoint/><geom size="0.1"/>
      <body pos="0.1 0 0"><joint name="j" axis="0 1 0" range="-30 30"/><geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03"/>
        <body pos="0.2 0 0"><joint name="k" axis="0 1 0" range="-30 30"/><geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.03"/></body>
      </body></body></worldbody><actuator><motor joint="j"/><motor joint="k"/></actuator></mujoco>"#;
    let doc = Document::parse_str(xml, "unnamed").unwrap();
    let view = View::new(&doc).unwrap();
    let space = DesignSpace::infer(&doc, &view, &BodyGraph::build(&doc, &view).unwrap()).unwrap();
    let req = Request { op: Some(Op::AddGraph), mirror: Some(false), keep_topology: false };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (copy, m) = (0..30)
        .map(|_| mutate(&doc, &space, req, &mut rng).unwrap())
        .find(|(_, m)| m.added.len() == 2)
        .expect("a copy of the two-body limb within 30 draws");
    let graph = BodyGraph::build(&copy, &View::new(&copy).unwrap()).unwrap();
    for name in &m.added {
        assert!(graph.nodes.iter().any(|n| &n.name == name), "{name} is a body of the result");
    }
}

#[test]
fn a_robot_with_absurd_sizes_gets_an_error_not_a_design_space_of_infinities() {
    let text = r#"<mujoco><worldbody><body name="t" pos="0 0 1"><freejoint/><geom size="0.1"/>
        <body name="leg"><joint name="h" axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 -0.4" size="1e308"/>
        </body></body></worldbody><actuator><motor joint="h"/></actuator></mujoco>"#;
    let doc = Document::parse_str(text, "absurd.xml").unwrap();
    // Refused when read (numbers beyond ±1e15), before a design space could be inferred from it.
    let err = View::new(&doc).unwrap_err().to_string();
    assert!(err.contains("absurd.xml:2:") && err.contains("1e308 is absurd"), "{err}");
    // Large but allowed sizes still give a design space with finite bounds.
    let big = Document::parse_str(&text.replace("1e308", "1e14"), "big.xml").unwrap();
    let view = View::new(&big).unwrap();
    let graph = BodyGraph::build(&big, &view).unwrap();
    let space = DesignSpace::infer(&big, &view, &graph);
    assert!(space.as_ref().map_or(true, |s| s.bounds.radius[1].is_finite()), "{space:?}");
}

/// The body named `name`.
fn body_named<'a>(doc: &'a Document, name: &str) -> Option<nge::mjcf::ElementRef<'a>> {
    doc.root().descendants().into_iter().find(|e| e.tag() == "body" && e.attr("name") == Some(name))
}

/// `pos` (or `quat`) of the body named `name`.
fn body_nums(doc: &Document, name: &str, attr: &str) -> Option<Vec<f64>> {
    Some(body_named(doc, name)?.attr(attr)?.split_whitespace().map(|x| x.parse().unwrap()).collect())
}

#[test]
fn new_limbs_attach_all_along_a_long_torso_on_its_surface() {
    // The cheetah's torso: a capsule from x = -0.5 to 0.5, radius 0.046. A ray from its center
    // hits the middle for almost every direction (|x| > 0.25 for about 1 in 20).
    let template = nge::templates::get("cheetah").unwrap();
    let (doc, space) = (template.document().unwrap(), template.space().unwrap());
    let xs: Vec<f64> = (0..40)
        .map(|seed| {
            let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            let p = body_nums(&grown, &m.added[0], "pos").unwrap();
            let on_side = p[0].abs() <= 0.5 + 1e-9 && (p[2].abs() - 0.046).abs() < 1e-6;
            let on_cap = p[0].abs() > 0.5 && ((p[0].abs() - 0.5).hypot(p[2]) - 0.046).abs() < 1e-6;
            assert!(on_side || on_cap, "seed {seed}: {p:?} is on the torso's surface");
            p[0]
        })
        .collect();
    let far = xs.iter().filter(|x| x.abs() > 0.25).count();
    assert!(far >= 12, "limbs attach toward the ends too: {far} of 40 beyond 0.25 m ({xs:?})");
    assert!(xs.iter().any(|&x| x < -0.25) && xs.iter().any(|&x| x > 0.25), "both ends: {xs:?}");
}

/// The direction of the limb geom grown in body `name` (its `fromto`'s far end, unit).
fn limb_direction(doc: &Document, name: &str) -> Vector3<f64> {
    let geom = body_named(doc, name).unwrap().elements().into_iter().find(|e| e.tag() == "geom").unwrap();
    let f: Vec<f64> = geom.attr("fromto").unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
    Vector3::new(f[3] - f[0], f[4] - f[1], f[5] - f[2]).normalize()
}

#[test]
fn limbs_grown_on_a_body_in_gravity_are_legs_under_it_as_often_as_its_space_says() {
    // The walker's torso stands (a capsule along z from 0.3 to -0.3, radius 0.07); the cheetah's
    // lies along x. Their spaces give `down = 0.5`: half the limbs grown on the root are born
    // under it pointing down, the rest anywhere on its surface, pointing outward.
    for (task, below) in [("walker", -0.36), ("cheetah", -0.04)] {
        let template = nge::templates::get(task).unwrap();
        let (doc, space) = (template.document().unwrap(), template.space().unwrap());
        assert_eq!(space.limb.down, 0.5, "{task}");
        // Of 60 limbs grown on the root, those under it (below z = `below`) pointing down.
        let legs_in = |space: &DesignSpace| {
            (0..60u64)
                .filter(|&seed| {
                    let (grown, m) =
                        mutate(&doc, space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
                    compiles(&grown, task);
                    let p = body_nums(&grown, &m.added[0], "pos").unwrap();
                    p[2] < below && limb_direction(&grown, &m.added[0]).z < -0.7
                })
                .count()
        };
        let legs = legs_in(&space);
        assert!((24..=54).contains(&legs), "{task}: {legs} of 60 limbs are legs under the torso");
        let mut off = space.clone();
        off.limb.down = 0.0;
        let side_legs = legs_in(&off);
        assert!(side_legs < legs, "{task}: without the bias fewer legs ({side_legs} against {legs})");
    }
    let fish = nge::templates::get("fish").unwrap().space().unwrap();
    assert_eq!(fish.limb.down, 0.0, "a fish has no down");
    let mut bad = fish.clone();
    bad.limb.down = 1.5;
    assert!(bad.check().unwrap_err().contains("limb.down"), "a chance above 1 is refused");
}

#[test]
fn limbs_born_on_a_tip_turn_from_their_parent_by_up_to_the_spaces_angle() {
    // On the hand walker (every limb a capsule in the x-z plane, no body turned), the angle
    // between a limb grown on another limb's tip and that limb's axis: within about 44° by
    // default, up to `tip_turn_deg` (a foot at a right angle) when the space says so.
    let path = root().join("assets/walker.xml");
    let (hand, mut space) = (load(&path), space_for(&path));
    assert_eq!(space.limb.tip_turn_deg, 90.0, "the walker's template turns a foot off a shin by up to 90°");
    space.limb.tip_turn_deg = 0.0;
    let angles = |space: &DesignSpace| -> Vec<f64> {
        (0..80u64)
            .filter_map(|seed| {
                let (grown, m) =
                    mutate(&hand, space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
                compiles(&grown, "a limb on a tip");
                (m.target != "torso").then(|| {
                    let (child, parent) = (limb_direction(&grown, &m.added[0]), limb_direction(&grown, &m.target));
                    assert!(child.y.abs() < 1e-9, "seed {seed}: stays in the plane: {child:?}");
                    child.dot(&parent).clamp(-1.0, 1.0).acos().to_degrees()
                })
            })
            .collect()
    };
    let spread = angles(&space);
    assert!(spread.len() >= 20 && spread.iter().all(|&a| a < 45.0), "spread about the axis: {spread:?}");
    space.limb.tip_turn_deg = 90.0;
    let turned = angles(&space);
    assert!(turned.len() >= 20 && turned.iter().all(|&a| a <= 90.0 + 1e-6), "at most 90°: {turned:?}");
    assert!(turned.iter().filter(|&&a| a > 60.0).count() >= 5, "feet at steep angles are born: {turned:?}");
    space.limb.tip_turn_deg = 200.0;
    assert!(space.check().unwrap_err().contains("tip_turn_deg"), "an angle past 180 is refused");
    // In 3D (the ant's inferred space: capsules on tips, three hinge axes), a limb on a named
    // leg's tip turns by up to the angle about an axis across its parent's.
    let path = root().join("assets/ant.xml");
    let ant = load(&path);
    let view = View::new(&ant).unwrap();
    let mut space = DesignSpace::infer(&ant, &view, &BodyGraph::build(&ant, &view).unwrap()).unwrap();
    (space.limb.planar, space.limb.tip_turn_deg) = (false, 90.0);
    let turned: Vec<f64> = (0..80u64)
        .filter_map(|seed| {
            let (grown, m) = mutate(&ant, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            compiles(&grown, "a limb on an ant's tip");
            body_named(&ant, &m.target).filter(|_| m.target != "torso")?;
            let (child, parent) = (limb_direction(&grown, &m.added[0]), limb_direction(&grown, &m.target));
            Some(child.dot(&parent).clamp(-1.0, 1.0).acos().to_degrees())
        })
        .collect();
    assert!(turned.len() >= 10 && turned.iter().all(|&a| a <= 90.0 + 1e-6), "at most 90° in 3D: {turned:?}");
    assert!(turned.iter().any(|&a| a > 45.0), "beyond the default's spread in 3D: {turned:?}");
}

/// The walker's template and its design space.
fn walker_template() -> (Document, DesignSpace) {
    let template = nge::templates::get("walker").unwrap();
    (template.document().unwrap(), template.space().unwrap())
}

/// The walker's template with a space that grows every new limb on the torso as a single leg of
/// `segments` limbs under it.
fn walker_legs(segments: usize) -> (Document, DesignSpace) {
    let (doc, mut space) = walker_template();
    (space.limb.down, space.limb.leg_segments, space.mutation.pair) = (1.0, segments, 0.0);
    (doc, space)
}

#[test]
fn legs_born_under_the_torso_have_as_many_segments_as_the_space_allows_each_on_the_last_ones_tip() {
    let task = sim::TaskConfig::named("walker", None).unwrap();
    let (doc, mut space) = walker_legs(3);
    let mut counts = [0usize; 4];
    for seed in 0..40u64 {
        let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&grown, "a leg");
        // As evolution does: a leg that reaches below the floor lifts the torso onto it.
        let grown = sim::plausible::lift_onto_floor(&doc, &grown, &task).unwrap();
        let reasons = sim::plausible::judge(&doc, &grown, &task).unwrap();
        assert!(reasons.is_empty(), "seed {seed}: a leg of {} segments is implausible: {reasons:?}", m.added.len());
        counts[m.added.len()] += 1;
        for pair in m.added.windows(2) {
            let child = body_named(&grown, &pair[1]).unwrap();
            assert_eq!(child.parent().and_then(|p| p.attr("name")), Some(pair[0].as_str()), "a chain: {pair:?}");
            let (up, down) = (limb_direction(&grown, &pair[0]), limb_direction(&grown, &pair[1]));
            assert!(up.dot(&down) > 0.7, "a segment continues the last one ({up:?} then {down:?})");
            let tip = body_named(&grown, &pair[0]).unwrap().elements().into_iter().find(|e| e.tag() == "geom");
            let end: Vec<f64> =
                tip.unwrap().attr("fromto").unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
            let pos = body_nums(&grown, &pair[1], "pos").unwrap();
            assert!((0..3).all(|i| (pos[i] - end[3 + i]).abs() < 1e-6), "born on the tip: {pos:?} against {end:?}");
        }
    }
    assert_eq!(counts[0], 0);
    assert!(counts[1..].iter().all(|&c| c >= 5), "one, two and three segments all drawn: {counts:?}");
    // No room for a chain: one body.
    space.max_bodies = BodyGraph::build(&doc, &View::new(&doc).unwrap()).unwrap().body_count() + 1;
    for seed in 0..10u64 {
        let (_, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        assert_eq!(m.added.len(), 1, "max_bodies is kept");
    }
    space.limb.leg_segments = 0;
    assert!(space.check().unwrap_err().contains("leg_segments"), "a leg of no segments is refused");
}

#[test]
fn legs_born_with_a_foot_end_in_a_short_limb_at_a_right_angle_on_an_ankle_that_swings_both_ways() {
    // `foot = 1`: every leg under the walker's torso (1 or 2 segments, knees one-sided) carries
    // one more limb on its last tip, turned 90° forward or back, half-length 0.1-0.2 (the
    // bounds' 0.1-0.3), its hinge centred; with `foot = 0` no leg does.
    let task = sim::TaskConfig::named("walker", None).unwrap();
    let (doc, mut space) = walker_legs(2);
    space.limb.foot = 1.0;
    let (mut forward, mut back) = (0, 0);
    for seed in 0..30u64 {
        let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&grown, "a leg with a foot");
        let grown = sim::plausible::lift_onto_floor(&doc, &grown, &task).unwrap();
        let reasons = sim::plausible::judge(&doc, &grown, &task).unwrap();
        assert!(reasons.is_empty(), "seed {seed}: a leg with a foot is implausible: {reasons:?}");
        assert!((2..=3).contains(&m.added.len()), "seed {seed}: a leg of 1-2 segments and a foot: {:?}", m.added);
        let (shin, foot) = (&m.added[m.added.len() - 2], &m.added[m.added.len() - 1]);
        assert_eq!(body_named(&grown, foot).unwrap().parent().and_then(|p| p.attr("name")), Some(shin.as_str()));
        let (down, along) = (limb_direction(&grown, shin), limb_direction(&grown, foot));
        assert!(
            down.dot(&along).abs() < 1e-6 && along.y.abs() < 1e-9,
            "seed {seed}: a right angle in the plane: {down:?} {along:?}"
        );
        if along.x > 0.0 {
            forward += 1
        } else {
            back += 1
        }
        let geom = body_named(&grown, foot).unwrap().elements().into_iter().find(|e| e.tag() == "geom").unwrap();
        let f: Vec<f64> = geom.attr("fromto").unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
        let half = 0.5 * Vector3::new(f[3] - f[0], f[4] - f[1], f[5] - f[2]).norm();
        assert!((0.1 - 1e-9..=0.2 + 1e-9).contains(&half), "seed {seed}: a short foot, half-length {half}");
        let [lo, hi] = joint_range(&grown, foot);
        assert!((lo + hi).abs() < 1e-9 && hi > 0.0, "seed {seed}: an ankle swings both ways: {lo} {hi}");
    }
    assert!(forward >= 5 && back >= 5, "feet point forward ({forward}) and back ({back})");
    space.limb.foot = 0.0;
    for seed in 0..10u64 {
        let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let ends = m.added.windows(2).map(|p| limb_direction(&grown, &p[0]).dot(&limb_direction(&grown, &p[1])));
        assert!(ends.into_iter().all(|d| d > 0.7), "seed {seed}: without feet a leg continues its segments");
    }
    space.limb.foot = 1.5;
    assert!(space.check().unwrap_err().contains("limb.foot"), "a chance above 1 is refused");
}

fn parse_pair(text: &str) -> [f64; 2] {
    let r: Vec<f64> = text.split_whitespace().map(|x| x.parse().unwrap()).collect();
    [r[0], r[1]]
}

/// The `range` of the joint in the body named `body`.
fn joint_range(doc: &Document, body: &str) -> [f64; 2] {
    let joint = body_named(doc, body).unwrap().elements().into_iter().find(|e| e.tag() == "joint").unwrap();
    parse_pair(joint.attr("range").unwrap())
}

#[test]
fn knees_fold_one_way_from_where_they_were_born_as_often_as_the_space_says_and_keep_their_stop() {
    // Two-segment legs under the walker's torso: the thigh grows on the root (centred range),
    // the shin on the thigh (one-sided with `one_sided = 1`, centred with 0).
    let (doc, mut space) = walker_legs(2);
    assert_eq!(space.limb.one_sided, 1.0, "the walker's template's knees fold one way");
    let (mut folds_back, mut folds_forward) = (0, 0);
    for one_sided in [0.0, 1.0] {
        space.limb.one_sided = one_sided;
        for seed in 0..30u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut rng).unwrap();
            compiles(&grown, "a leg with a knee");
            let thigh = joint_range(&grown, &m.added[0]);
            assert!((thigh[0] + thigh[1]).abs() < 1e-9, "a limb on the root is centred: {thigh:?}");
            let Some(shin) = m.added.get(1) else { continue };
            let knee = joint_range(&grown, shin);
            let width = knee[1] - knee[0];
            let b = space.bounds.joint_range_deg;
            assert!(b[0] - 1e-9 <= width && width <= b[1] + 1e-9, "the width stays in the bounds: {knee:?}");
            if one_sided == 0.0 {
                assert!((knee[0] + knee[1]).abs() < 1e-9, "seed {seed}: centred without one_sided: {knee:?}");
            } else if knee[0] == 0.0 {
                folds_back += 1;
            } else {
                assert_eq!(knee[1], 0.0, "seed {seed}: a one-sided knee stops at its born direction: {knee:?}");
                folds_forward += 1;
            }
        }
    }
    assert!(folds_back >= 3 && folds_forward >= 3, "both ways drawn: {folds_back} and {folds_forward}");
    // Pert-Graph keeps a stop where it is: the hand walker's knees (0 to 120) stay one-sided, its
    // hips (-100 to 20) keep their centre.
    let path = root().join("assets/walker.xml");
    let (hand, space) = (load(&path), space_for(&path));
    let mut changed = 0;
    for seed in 0..20u64 {
        let (p, _) = mutate(&hand, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let (knee, hip) = (joint_range(&p, "right_leg"), joint_range(&p, "right_thigh"));
        assert_eq!(knee[0], 0.0, "seed {seed}: the knee's stop stays at 0: {knee:?}");
        assert!((hip[0] + hip[1] + 80.0).abs() < 1e-6, "seed {seed}: the hip keeps its centre (-40): {hip:?}");
        changed += usize::from((knee[1] - 120.0).abs() > 1e-6);
    }
    assert!(changed > 0, "Pert-Graph changed some knee's width");
    // On every asset, a hinge whose range held the rest pose (0) holds it after Pert-Graph, even
    // with noise wide enough to narrow an off-centre range past 0 (the cheetah's thighs).
    for path in assets() {
        let (doc, mut space) = (load(&path), space_for(&path));
        space.mutation.pert_sigma = 1.0;
        let ranges = |d: &Document| -> Vec<(String, [f64; 2])> {
            let joints = d.root().descendants().into_iter().filter(|e| e.tag() == "joint");
            let ranged = joints.filter_map(|j| Some((j.attr("name")?.to_string(), j.attr("range")?.to_string())));
            ranged.map(|(n, r)| (n, parse_pair(&r))).collect()
        };
        let before = ranges(&doc);
        for seed in 0..20u64 {
            let (p, _) = mutate(&doc, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            for (name, r) in ranges(&p) {
                let Some((_, r0)) = before.iter().find(|(n, _)| *n == name) else { continue };
                let holds = |r: [f64; 2]| r[0] <= 0.0 && 0.0 <= r[1];
                assert!(!holds(*r0) || holds(r), "{}: {name} {r0:?} became {r:?}", path.display());
            }
        }
    }
    let mut bad = space;
    bad.limb.one_sided = -0.1;
    assert!(bad.check().unwrap_err().contains("one_sided"), "a negative chance is refused");
}

#[test]
fn hips_are_born_off_centre_as_often_as_the_space_says_and_pert_graph_moves_their_centre() {
    // Legs of one segment under the walker's torso: every hip two-sided, centred with
    // `off_centre = 0` (the template's), anywhere around the rest pose with 1.
    let (doc, mut space) = walker_legs(1);
    assert_eq!(space.limb.off_centre, 0.0, "the walker's template centres its hips");
    let b = space.bounds.joint_range_deg;
    let (mut forward, mut backward) = (0, 0);
    for off_centre in [0.0, 1.0] {
        space.limb.off_centre = off_centre;
        for seed in 0..30u64 {
            let (grown, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            compiles(&grown, "a leg with an off-centre hip");
            let hip = joint_range(&grown, &m.added[0]);
            let (width, centre) = (hip[1] - hip[0], (hip[0] + hip[1]) / 2.0);
            assert!(
                b[0] - 1e-9 <= width && width <= b[1] + 1e-9,
                "seed {seed}: the width stays in the bounds: {hip:?}"
            );
            assert!(centre.abs() <= 0.45 * width + 1e-9, "seed {seed}: the rest pose stays inside: {hip:?}");
            if off_centre == 0.0 {
                assert!(centre.abs() < 1e-9, "seed {seed}: centred without off_centre: {hip:?}");
            } else if centre.abs() > 0.05 * width {
                *(if centre > 0.0 { &mut forward } else { &mut backward }) += 1;
            }
        }
    }
    assert!(forward >= 3 && backward >= 3, "both ways drawn: {forward} and {backward}");
    // Pert-Graph on the hand walker: with off_centre its hips' centres (-40) move and the rest
    // pose stays inside with a margin; its knees keep their stop.
    let path = root().join("assets/walker.xml");
    let (hand, mut space) = (load(&path), space_for(&path));
    space.limb.off_centre = 1.0;
    let mut moved = 0;
    for seed in 0..20u64 {
        let mut p = hand.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..10 {
            p = mutate(&p, &space, with_op(Op::PertGraph), &mut rng).unwrap().0;
        }
        let (knee, hip) = (joint_range(&p, "right_leg"), joint_range(&p, "right_thigh"));
        assert_eq!(knee[0], 0.0, "seed {seed}: the knee's stop stays at 0: {knee:?}");
        let (width, centre) = (hip[1] - hip[0], (hip[0] + hip[1]) / 2.0);
        assert!(centre.abs() <= 0.45 * width + 1e-9, "seed {seed}: the hip holds its rest pose inside: {hip:?}");
        moved += usize::from((centre + 40.0).abs() > 1.0);
    }
    assert!(moved >= 10, "Pert-Graph moved most hips' centres: {moved} of 20");
    space.limb.off_centre = 1.5;
    assert!(space.check().unwrap_err().contains("off_centre"), "a chance above 1 is refused");
}

#[test]
fn the_walkers_template_fine_tunes_hinges_within_a_bound_of_its_own() {
    // It grows hinges 90-150 wide and fine-tunes them within 30-120.
    let grow = walker_template().1;
    assert_eq!(grow.bounds.joint_range_deg, [90.0, 150.0]);
    assert_eq!(grow.clone().for_finetuning().bounds.joint_range_deg, [30.0, 120.0]);
    let mut bad = grow;
    bad.bounds.finetune_joint_range_deg = Some([120.0, 30.0]);
    assert!(bad.check().unwrap_err().contains("finetune_joint_range_deg"), "an unordered bound is refused");
}

#[test]
fn pert_graph_slides_hips_along_the_torso_and_turns_limbs_in_the_plane() {
    let path = root().join("assets/cheetah.xml");
    let (doc, space) = (load(&path), space_for(&path));
    let hips = ["bthigh", "fthigh"];
    let (mut slid, mut turned) = (0, 0);
    for seed in 0..30 {
        let (p, _) = mutate(&doc, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&p, "pert-graph");
        for hip in hips {
            let (before, after) = (body_nums(&doc, hip, "pos").unwrap(), body_nums(&p, hip, "pos").unwrap());
            if (after[0] - before[0]).abs() > 1e-6 {
                slid += 1;
                assert!(after[0].abs() <= 0.546 + 1e-9, "{hip} stays on the torso: {after:?}");
                assert_eq!((after[1], after[2]), (before[1], before[2]), "{hip} moves along the axis only");
            }
        }
        for body in ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"] {
            if let Some(q) = body_nums(&p, body, "quat") {
                turned += 1;
                assert!(q[1].abs() < 1e-12 && q[3].abs() < 1e-12, "{body} turns about y only: {q:?}");
                let angle = 2.0 * q[2].abs().asin();
                assert!(angle > 1e-6 && angle < 0.6, "{body} turns a little: {angle} rad");
            }
        }
    }
    assert!(slid >= 5, "hips slide along the torso ({slid} of 30 perturbations)");
    assert!(turned >= 10, "limbs turn ({turned})");
}

#[test]
fn a_split_limb_keeps_its_shape_and_mass_and_gains_a_knee_with_a_motor() {
    // The hand walker with `split = 1`: Add-Node cuts one of its limbs in two, in MuJoCo the
    // same bodies at the same places and the same mass, plus one body on a new hinge at the cut.
    let path = root().join("assets/walker.xml");
    let task = sim::TaskConfig::named("walker", None).unwrap();
    let (doc, mut space) = (load(&path), space_for(&path));
    // Legs of one segment: a grown limb is one body, as a split one is.
    (space.limb.one_sided, space.limb.leg_segments, space.mutation.pair) = (1.0, 1, 0.0);
    let before = compiles(&doc, "the hand walker");
    let (frames0, stats0) = (sim::stability::body_frames(&before), sim::stats(&before));
    let mass = |m: &mujoco_rs::prelude::MjModel| m.body_mass().iter().sum::<f64>();
    let fromto = |d: &Document, body: &str| -> Vec<f64> {
        let geom = body_named(d, body).unwrap().elements().into_iter().find(|e| e.tag() == "geom").unwrap();
        geom.attr("fromto").unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect()
    };
    let mut targets = std::collections::BTreeSet::new();
    for (split, seeds) in [(0.0, 0..10u64), (1.0, 0..24u64)] {
        space.limb.split = split;
        for seed in seeds {
            let (out, m) = mutate(&doc, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            let after = compiles(&out, "a split limb");
            let s = sim::stats(&after);
            assert_eq!((s.nbody, s.njnt, s.nu), (stats0.nbody + 1, stats0.njnt + 1, stats0.nu + 1), "seed {seed}");
            let cut = fromto(&out, &m.target) != fromto(&doc, &m.target);
            assert_eq!(cut, split == 1.0, "seed {seed}: split {split}, {} cut: {cut}", m.target);
            if split == 0.0 {
                continue;
            }
            targets.insert(m.target.clone());
            assert!((mass(&after) - mass(&before)).abs() < 1e-9 * mass(&before), "seed {seed}: the mass is kept");
            let frames = sim::stability::body_frames(&after);
            for (i, f0) in frames0.iter().enumerate().skip(1) {
                let name = before.id_to_name(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, i).unwrap();
                let j = sim::stability::body_id(&after, name).unwrap();
                let d = (Vector3::from(frames[j].0) - Vector3::from(f0.0)).norm();
                assert!(d < 1e-9, "seed {seed}: {name} moved by {d} when {} was split", m.target);
            }
            // The new body sits on the cut, between 35% and 65% of the old geom, carrying its far
            // part, and whatever hung beyond the cut (the shin below a thigh) hangs from it.
            let (old, near, far) = (fromto(&doc, &m.target), fromto(&out, &m.target), fromto(&out, &m.added[0]));
            let (a, b) = (Vector3::new(old[0], old[1], old[2]), Vector3::new(old[3], old[4], old[5]));
            let c = Vector3::new(near[3], near[4], near[5]);
            let t = (c - a).dot(&(b - a)) / (b - a).norm_squared();
            assert!((0.35 - 1e-9..=0.65 + 1e-9).contains(&t) && ((c - a) - (b - a) * t).norm() < 1e-9, "cut at {t}");
            assert!((Vector3::new(far[3], far[4], far[5]) - (b - c)).norm() < 1e-9, "the far part: {far:?}");
            let knee = joint_range(&out, &m.added[0]);
            assert!(knee[0] == 0.0 || knee[1] == 0.0, "seed {seed}: a one-sided knee, straight at rest: {knee:?}");
            for child in body_named(&doc, &m.target).unwrap().elements().into_iter().filter(|e| e.tag() == "body") {
                let name = child.attr("name").unwrap();
                let parent = body_named(&out, name).unwrap().parent().and_then(|p| p.attr("name")).map(str::to_string);
                assert_eq!(parent.as_deref(), Some(m.added[0].as_str()), "seed {seed}: {name} hangs from the knee");
            }
            // No geom inside another (a knee may still make the hand walker fold where it stood
            // unpowered: the stability part of the check, which evolution redraws).
            let reasons = sim::plausible::judge(&doc, &out, &task).unwrap();
            let inside = |r: &String| ["inside", "lands on", "overlaps"].iter().any(|w| r.contains(w));
            assert!(!reasons.iter().any(inside), "seed {seed}: a split puts geoms into others: {reasons:?}");
        }
    }
    assert!(targets.len() >= 4, "different limbs split: {targets:?}");
    space.limb.split = 1.5;
    assert!(space.check().unwrap_err().contains("split"), "a chance above 1 is refused");
}

/// Every attribute of the elements below a body but names, in document order (tags included).
fn limb_attrs(doc: &Document, body: &str) -> Vec<(String, Vec<(String, String)>)> {
    let b = body_named(doc, body).unwrap_or_else(|| panic!("no body {body}"));
    let all = b.descendants().into_iter().skip(1);
    let unnamed = |e: nge::mjcf::ElementRef| e.attrs().iter().filter(|(k, _)| k != "name").cloned().collect();
    all.map(|e| (e.tag().to_string(), unnamed(e))).collect()
}

/// The gears of the walker's motors, by name.
fn gear(doc: &Document, motor: &str) -> String {
    let m = doc.section_items("actuator").into_iter().find(|a| a.attr("name") == Some(motor)).unwrap();
    m.attr("gear").unwrap().to_string()
}

#[test]
fn pert_graph_changes_a_mirror_twin_alike_when_the_space_says_so() {
    // The hand walker's legs are mirror images about y = 0: with `symmetric = 1` every
    // Pert-Graph on one leg (or a part of it) changes the other alike; with 0 the legs drift apart.
    let path = root().join("assets/walker.xml");
    let (hand, mut space) = (load(&path), space_for(&path));
    let frame_of = |model: &mujoco_rs::prelude::MjModel, name: &str| {
        sim::stability::body_frames(model)[sim::stability::body_id(model, name).unwrap()]
    };
    let (mut twinned, mut apart) = (0, 0);
    for symmetric in [1.0, 0.0] {
        space.mutation.symmetric = symmetric;
        for seed in 0..20u64 {
            let (p, m) = mutate(&hand, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            let model = compiles(&p, "symmetric pert-graph");
            let same = ["thigh", "leg", "foot"].iter().all(|part| {
                let (r, l) = (format!("right_{part}"), format!("left_{part}"));
                let (fr, fl) = (frame_of(&model, &r), frame_of(&model, &l));
                let mirrored = (fr.0[0] - fl.0[0]).abs() < 1e-9 && (fr.0[1] + fl.0[1]).abs() < 1e-9;
                let turned = fr.1.iter().zip(&fl.1).all(|(a, b)| (a - b).abs() < 1e-9);
                mirrored && (fr.0[2] - fl.0[2]).abs() < 1e-9 && turned
            }) && limb_attrs(&p, "right_thigh") == limb_attrs(&p, "left_thigh");
            let strong = ["hip", "knee", "ankle"]
                .iter()
                .all(|j| gear(&p, &format!("right_{j}")) == gear(&p, &format!("left_{j}")));
            if symmetric == 1.0 {
                assert!(m.mirrored, "seed {seed}: every limb of the hand walker has a twin ({})", m.target);
                assert!(same && strong, "seed {seed}: the legs stay mirror images after {}:\n{}", m.target, p.to_xml());
                twinned += usize::from(p.to_xml() != hand.to_xml());
            } else {
                assert!(!m.mirrored, "seed {seed}: no twin changed with symmetric = 0");
                apart += usize::from(!(same && strong));
            }
        }
    }
    assert!(twinned >= 18 && apart >= 18, "changed alike {twinned} of 20, apart {apart} of 20");
    // An asymmetric robot has no twins: the cheetah's back and front legs stay their own.
    let path = root().join("assets/cheetah.xml");
    let (cheetah, mut space) = (load(&path), space_for(&path));
    space.mutation.symmetric = 1.0;
    for seed in 0..10u64 {
        let (p, m) = mutate(&cheetah, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        assert!(!m.mirrored, "seed {seed}: the cheetah's {} has no twin", m.target);
        let other = if m.target.starts_with('b') { "fthigh" } else { "bthigh" };
        if !m.target.starts_with(other.chars().next().unwrap()) {
            assert_eq!(limb_attrs(&p, other), limb_attrs(&cheetah, other), "seed {seed}: {other} untouched");
        }
    }
}

#[test]
fn del_graph_removes_a_mirror_twin_alike_when_the_space_says_so() {
    // With `symmetric = 1` a Del-Graph on one of the hand walker's legs (or a part of it) removes
    // the twin part of the other leg too, so the walker stays two-legged and symmetric; with 0
    // only the one sub-tree goes. A body count that leaves no room for both removes one.
    let path = root().join("assets/walker.xml");
    let (hand, mut space) = (load(&path), space_for(&path));
    let bodies = |d: &Document| d.root().descendants().into_iter().filter(|e| e.tag() == "body").count();
    let motors = |d: &Document| d.section_items("actuator").len();
    let (before, before_motors) = (bodies(&hand), motors(&hand));
    let mut pairs = 0;
    for symmetric in [1.0, 0.0] {
        space.mutation.symmetric = symmetric;
        for seed in 0..12u64 {
            let (p, m) = mutate(&hand, &space, with_op(Op::DelGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            compiles(&p, "symmetric del-graph");
            let side = if m.target.starts_with("right") { "right" } else { "left" };
            let part = m.target.trim_start_matches(side);
            let other = if side == "right" { "left" } else { "right" };
            let twin = format!("{other}{part}");
            let gone = m.removed.len();
            assert_eq!(bodies(&p), before - gone, "seed {seed}: removed bodies are counted");
            assert_eq!(motors(&p), before_motors - gone, "seed {seed}: one motor per removed body");
            if symmetric == 1.0 {
                assert!(m.mirrored, "seed {seed}: {} has a twin", m.target);
                assert!(m.removed.contains(&twin) && body_named(&p, &twin).is_none(), "seed {seed}: {twin} goes too");
                assert_eq!(gone % 2, 0, "seed {seed}: both sides lose the same bodies: {:?}", m.removed);
                pairs += 1;
            } else {
                assert!(!m.mirrored && body_named(&p, &twin).is_some(), "seed {seed}: {twin} stays");
            }
        }
    }
    assert_eq!(pairs, 12);
    // No room for both: with at least 5 bodies, removing both thighs (6 bodies) would leave 1.
    (space.mutation.symmetric, space.min_bodies) = (1.0, 5);
    for seed in 0..12u64 {
        let (p, m) = mutate(&hand, &space, with_op(Op::DelGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        assert!(bodies(&p) >= 5, "seed {seed}: {} bodies left after {:?}", bodies(&p), m.removed);
    }
}

#[test]
fn a_planar_limb_and_its_copy_beside_it_stay_alike_under_a_symmetric_pert_graph() {
    // A leg grown on the walker template's torso, then its mirrored copy (planar: beside it along
    // y): Pert-Graph with `symmetric = 1` keeps the copy the leg's, offset along y kept.
    let (doc, mut space) = walker_template();
    (space.limb.down, space.mutation.pair) = (1.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (one, grown) = mutate(&doc, &space, with_op(Op::AddNode), &mut rng).unwrap();
    let req = Request { op: Some(Op::AddGraph), mirror: Some(true), keep_topology: false };
    let (two, copy) = mutate(&one, &space, req, &mut rng).unwrap();
    let (leg, twin) = (grown.added[0].clone(), copy.added[0].clone());
    let offset = |d: &Document| {
        let (a, b) = (body_nums(d, &leg, "pos").unwrap(), body_nums(d, &twin, "pos").unwrap());
        Vector3::new(b[0] - a[0], b[1] - a[1], b[2] - a[2])
    };
    let beside = offset(&two);
    assert!(beside.y.abs() > 1e-3 && beside.x.abs() < 1e-12 && beside.z.abs() < 1e-12, "beside along y: {beside:?}");
    space.mutation.symmetric = 1.0;
    let mut changed = 0;
    for seed in 0..12u64 {
        let (p, m) = mutate(&two, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&p, "symmetric pert-graph beside");
        assert!(m.mirrored, "seed {seed}: {} has a twin", m.target);
        assert_eq!(limb_attrs(&p, &leg), limb_attrs(&p, &twin), "seed {seed}: alike after {}", m.target);
        assert!((offset(&p) - beside).norm() < 1e-9, "seed {seed}: the copy stays beside: {:?}", offset(&p));
        changed += usize::from(
            limb_attrs(&p, &leg) != limb_attrs(&two, &leg)
                || body_nums(&p, &leg, "pos") != body_nums(&two, &leg, "pos"),
        );
    }
    assert!(changed >= 10, "Pert-Graph changed the pair ({changed} of 12)");
    space.mutation.symmetric = 1.5;
    assert!(space.check().unwrap_err().contains("mutation.symmetric"), "a chance above 1 is refused");
}

/// `steps` random mutations of `start` under `space` (a mutation that cannot be made is skipped),
/// calling `each` with the step and the robot after every one made. Returns the last robot.
fn random_walk(
    start: &Document,
    space: &DesignSpace,
    seed: u64,
    steps: usize,
    mut each: impl FnMut(usize, &Document),
) -> Document {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut doc = start.clone();
    for step in 0..steps {
        match mutate(&doc, space, Request::default(), &mut rng) {
            Ok((next, _)) => doc = next,
            Err(nge::mjcf::MjcfError::Mutation { .. }) => continue,
            Err(e) => panic!("seed {seed} step {step}: {e}"),
        }
        each(step, &doc);
    }
    doc
}

#[test]
fn limbs_carry_at_most_max_children_limbs() {
    // `max_children = 1` on the walker's template: random mutation chains grow legs as chains
    // (a limb carries one limb at most; the torso any number); with 0 some thigh forks.
    let (start, mut space) = walker_template();
    let most_carried = |d: &Document| {
        let limbs = d.root().descendants().into_iter().filter(|e| e.tag() == "body");
        let on_limbs = limbs.filter(|e| e.parent().is_some_and(|p| p.tag() == "body"));
        on_limbs.map(|e| e.elements().into_iter().filter(|c| c.tag() == "body").count()).max().unwrap_or(0)
    };
    let mut forked = 0;
    for most in [1, 0] {
        space.limb.max_children = most;
        for seed in 0..24u64 {
            let doc = random_walk(&start, &space, seed, 16, |step, doc| {
                if most == 1 {
                    assert!(most_carried(doc) <= 1, "seed {seed} step {step}: a limb forks:\n{}", doc.to_xml());
                }
            });
            forked += usize::from(most == 0 && most_carried(&doc) > 1);
        }
    }
    assert!(forked >= 3, "without the bound some chains fork a limb ({forked} of 24)");
}

#[test]
fn legs_reach_at_most_max_depth_limbs_from_the_torso() {
    // `max_depth = 3` on the walker's template (thigh, shin, foot): random mutation chains, with
    // Add-Graph copies and splits in the mix, never stack a fourth segment; with 0 some do.
    let (start, mut space) = walker_template();
    let deepest = |d: &Document| {
        let torso = d.root().descendants().into_iter().find(|e| e.tag() == "body").unwrap();
        let limbs = torso.descendants().into_iter().filter(|e| e.tag() == "body" && e.id() != torso.id());
        let depth = |e: ElementRef| std::iter::successors(Some(e), |b| b.parent()).position(|b| b.id() == torso.id());
        limbs.filter_map(depth).max().unwrap_or(0)
    };
    (space.limb.split, space.mutation.add_graph, space.max_bodies) = (0.3, 0.3, 14);
    let mut deeper = 0;
    for most in [3, 0] {
        space.limb.max_depth = most;
        for seed in 0..24u64 {
            let doc = random_walk(&start, &space, seed, 20, |step, doc| {
                if most == 3 {
                    assert!(deepest(doc) <= 3, "seed {seed} step {step}: too deep:\n{}", doc.to_xml());
                }
            });
            deeper += usize::from(most == 0 && deepest(&doc) > 3);
        }
    }
    assert!(deeper >= 3, "without the bound some legs grow deeper than 3 ({deeper} of 24)");
}

#[test]
fn add_node_grows_limbs_in_pairs_when_the_space_says_so() {
    // `pair = 1`: a limb grown on the hand walker's torso comes with its copy beside it (planar:
    // the same limb offset along y), one grown on a leg with the same limb on the other leg,
    // mirrored about y = 0 as the legs are.
    let walker = walker_template().1;
    assert_eq!(walker.mutation.pair, 1.0, "the walker's template grows its legs in pairs");
    let path = root().join("assets/walker.xml");
    let (hand, mut space) = (load(&path), space_for(&path));
    // Room for both limbs of a pair (a leg of two segments and its copy on a body of 7); without
    // room for the pair a limb grows single.
    (space.mutation.pair, space.max_bodies) = (1.0, 11);
    let (mut on_torso, mut on_legs) = (0, 0);
    for seed in 0..30u64 {
        let (p, m) = mutate(&hand, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let model = compiles(&p, "paired add-node");
        assert!(m.mirrored && m.added.len() % 2 == 0, "seed {seed}: a pair on {}: {:?}", m.target, m.added);
        assert!(sim::stats(&model).nbody <= 12, "seed {seed}: within 11 bodies and the world");
        let (first, second) = (&m.added[0], &m.added[m.added.len() / 2]);
        let parent = |b: &str| body_named(&p, b).unwrap().parent().unwrap().attr("name").unwrap().to_string();
        let at = |b: &str| sim::stability::body_frames(&model)[sim::stability::body_id(&model, b).unwrap()].0;
        let (a, b) = (at(first), at(second));
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[2] - b[2]).abs() < 1e-9, "seed {seed}: {a:?} and {b:?}");
        assert_eq!(limb_attrs(&p, first), limb_attrs(&p, second), "seed {seed}: the pair alike");
        if m.target == "torso" {
            assert_eq!(parent(second), "torso");
            assert!((a[1] - b[1]).abs() > 1e-3, "seed {seed}: the copy beside the limb: {a:?} {b:?}");
            on_torso += 1;
        } else {
            let twin = m.target.replace("right_", "RIGHT").replace("left_", "right_").replace("RIGHT", "left_");
            assert_eq!((parent(first), parent(second)), (m.target.clone(), twin), "seed {seed}");
            assert!((a[1] + b[1]).abs() < 1e-9, "seed {seed}: mirrored about y = 0: {a:?} {b:?}");
            on_legs += 1;
        }
    }
    assert!(on_torso >= 2 && on_legs >= 15, "on the torso {on_torso}, on the legs {on_legs} of 30");
    // The cheetah's legs have no twins: a limb grown on one stays single.
    let path = root().join("assets/cheetah.xml");
    let (cheetah, mut space) = (load(&path), space_for(&path));
    space.mutation.pair = 1.0;
    let mut single = 0;
    for seed in 0..12u64 {
        let (p, m) = mutate(&cheetah, &space, with_op(Op::AddNode), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        compiles(&p, "paired add-node on the cheetah");
        if m.target != "torso" {
            assert!(!m.mirrored && m.added.len() <= space.limb.leg_segments, "seed {seed}: {:?}", m.added);
            single += 1;
        }
    }
    assert!(single >= 6, "{single} of 12 grew on a leg");
    space.mutation.pair = -0.5;
    assert!(space.check().unwrap_err().contains("mutation.pair"), "a negative chance is refused");
}

/// A 2D hopper written as gymnasium's robots are: capsules as `pos` and `size`, each limb's hinge
/// at its top, away from its body's origin (the shin's origin is its middle).
const POS_SIZE_HOPPER: &str = r#"<mujoco><compiler angle="degree"/>
  <worldbody><geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 1.25"><joint name="rootx" type="slide" axis="1 0 0" pos="0 0 -1.25"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 -1.25"/><joint name="rooty" axis="0 1 0"/>
      <geom type="capsule" size="0.05 0.2"/>
      <body name="thigh" pos="0 0 -0.2"><joint name="hip" axis="0 -1 0" range="-150 0"/>
        <geom type="capsule" pos="0 0 -0.225" size="0.05 0.225"/>
        <body name="leg" pos="0 0 -0.7"><joint name="knee" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom type="capsule" size="0.04 0.25"/>
          <body name="foot" pos="0.13 0 -0.35"><joint name="ankle" axis="0 -1 0" pos="-0.13 0 0.1" range="-45 45"/>
            <geom type="capsule" pos="-0.065 0 0.1" quat="0.7071068 0 -0.7071068 0" size="0.06 0.195"/>
          </body></body></body></body></worldbody>
  <actuator><motor joint="hip" gear="30"/><motor joint="knee" gear="30"/><motor joint="ankle" gear="30"/></actuator>
</mujoco>"#;

#[test]
fn pert_graph_changes_a_pos_size_limbs_length_joint_to_joint() {
    use mujoco_rs::prelude::*;
    let hopper = Document::parse_str(POS_SIZE_HOPPER, "hopper.xml").unwrap();
    let mut space = nge::templates::get("walker").unwrap().space().unwrap();
    space.mutation.pert_sigma = 0.3;
    let (mut longer, mut shorter) = (0, 0);
    for seed in 0..12u64 {
        let (p, _) = mutate(&hopper, &space, with_op(Op::PertGraph), &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        let model = compiles(&p, "Pert-Graph on a pos/size hopper");
        let mut data = MjData::new(&model);
        data.forward();
        // Each limb's capsule runs from its own hinge to its child's (MuJoCo's frames, world
        // coordinates): the knee at the thigh's lower end, the ankle at the shin's.
        let end = |g: usize, sign: f64| {
            let m = data.geom_xmat()[g];
            let (c, h) = (Vector3::from(data.geom_xpos()[g]), model.geom_size()[g][1]);
            c + Vector3::new(m[2], m[5], m[8]) * (sign * h)
        };
        let anchor = |j: usize| Vector3::from(data.xanchor()[j]);
        let (thigh, leg) = (2, 3);
        let (hip, knee, ankle) = (3, 4, 5);
        let xml = p.to_xml();
        assert!((end(thigh, 1.0) - anchor(hip)).norm() < 1e-6, "seed {seed}: the thigh starts at the hip\n{xml}");
        assert!((end(thigh, -1.0) - anchor(knee)).norm() < 1e-6, "seed {seed}: the knee at the thigh's end\n{xml}");
        assert!((end(leg, 1.0) - anchor(knee)).norm() < 1e-6, "seed {seed}: the shin starts at the knee\n{xml}");
        assert!((end(leg, -1.0) - anchor(ankle)).norm() < 1e-6, "seed {seed}: the ankle at the shin's end\n{xml}");
        let thigh_len = (anchor(knee) - anchor(hip)).norm();
        longer += usize::from(thigh_len > 0.451);
        shorter += usize::from(thigh_len < 0.449);
    }
    assert!(longer > 0 && shorter > 0, "the thigh's joint-to-joint length changes: {longer} longer, {shorter} shorter");
}
