//! Plausibility at birth, judged by MuJoCo: robots built by hand with a limb inside the floor, a
//! limb on top of another, or colliding limbs are caught; the author's own overlaps (2D legs in
//! one plane) are not held against a child; every mutation chain of every template and asset
//! yields robots whose new geoms penetrate nothing they collide with.

mod common;
use common::*;
use nge::mjcf::{Document, Op, Request};
use nge::sim::TaskConfig;
use nge::sim::plausible::{judge, mutate_plausibly};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A planar biped on a floor; `extra` goes into its torso.
fn biped(extra: &str) -> Document {
    biped_legs(0.7, extra)
}

/// The biped with a left leg `left` metres long.
fn biped_legs(left: f64, extra: &str) -> Document {
    let xml = format!(
        r#"<mujoco><compiler angle="degree"/>
  <default><joint type="hinge" axis="0 1 0" range="-60 60" damping="1" armature="0.1"/>
    <geom type="capsule" size="0.05" contype="1" conaffinity="0" density="300"/>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="30"/></default>
  <worldbody><geom name="floor" type="plane" size="10 10 0.1" contype="1" conaffinity="1"/>
    <body name="torso" pos="0 0 1.0">
      <joint name="rootz" type="slide" axis="0 0 1" limited="false"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false"/>
      <geom name="torso" fromto="0 0 0.2 0 0 -0.2"/>
      <body name="left" pos="0 0 -0.2"><joint name="left"/><geom name="left" fromto="0 0 0 0 0 -{left}"/></body>
      <body name="right" pos="0 0 -0.2"><joint name="right"/><geom name="right" fromto="0 0 0 0 0 -0.7"/></body>
      {extra}
    </body>
  </worldbody>
  <actuator><motor joint="left"/><motor joint="right"/></actuator></mujoco>"#
    );
    Document::parse_str(&xml, "biped").unwrap()
}

fn forward() -> TaskConfig {
    TaskConfig::named("forward", None).unwrap()
}

#[test]
fn a_limb_born_inside_the_floor_is_caught() {
    let parent = biped("");
    let child = biped(
        r#"<body name="new" pos="0 0 0.2"><joint name="new"/><geom name="new" fromto="0 0 0 0.3 0 -1.3"/></body>"#,
    );
    let reasons = judge(&parent, &child, &forward()).unwrap();
    assert!(reasons.iter().any(|r| r.contains("'new'") && r.contains("inside") && r.contains("floor")), "{reasons:?}");
}

#[test]
fn a_copy_landing_on_an_existing_limb_is_caught() {
    let parent =
        biped(r#"<body name="arm" pos="0 0 0.2"><joint name="arm"/><geom name="arm" fromto="0 0 0 0.3 0 0"/></body>"#);
    let child = biped(
        r#"<body name="arm" pos="0 0 0.2"><joint name="arm"/><geom name="arm" fromto="0 0 0 0.3 0 0"/></body>
           <body name="arm_1" pos="0 0 0.2"><joint name="arm_1"/><geom name="arm_1" fromto="0 0 0 0.3 0 0"/></body>"#,
    );
    let reasons = judge(&parent, &child, &forward()).unwrap();
    assert!(reasons.iter().any(|r| r.contains("'arm_1'") && r.contains("lands on")), "{reasons:?}");
}

#[test]
fn limbs_that_collide_and_overlap_are_caught_and_the_authors_own_overlaps_are_not() {
    // A new limb through the torso's other limb, both colliding (contype/conaffinity 1).
    let colliding = r#"<body name="arm" pos="0.3 0 0"><joint name="arm"/>
        <geom name="arm" fromto="0 0 0 0.3 0 0" contype="1" conaffinity="1"/></body>"#;
    let parent = biped(colliding);
    let child = biped(&format!(
        r#"{colliding}<body name="spike" pos="0 0 0.2"><joint name="spike"/>
        <geom name="spike" fromto="0 0 0 0.45 0 -0.2" contype="1" conaffinity="1"/></body>"#
    ));
    let reasons = judge(&parent, &child, &forward()).unwrap();
    assert!(reasons.iter().any(|r| r.contains("'spike'") && r.contains("inside")), "{reasons:?}");
    // The biped's legs coincide (a 2D robot's legs in one plane): a child that changes one leg
    // is not blamed for the overlap its parent already had.
    let reasons = judge(&biped(""), &biped_legs(0.72, ""), &forward()).unwrap();
    assert!(reasons.is_empty(), "{reasons:?}");
}

#[test]
fn a_plausible_child_passes() {
    let parent = biped("");
    let arm = r#"<body name="arm" pos="0 0 0.2"><joint name="arm"/><geom name="arm" fromto="0 0 0 0.3 0 0"/></body>"#;
    assert_eq!(judge(&parent, &biped(arm), &forward()).unwrap(), Vec::<String>::new());
}

#[test]
fn mirroring_onto_an_occupied_place_is_redrawn_or_refused() {
    // The bundled fish is symmetric: a mirrored copy of a fin lands on the other fin, of the tail
    // on the tail. Every proposal is occupied, so the mutation is refused with the reason.
    let fish = load(&assets()[0]);
    let space = nge::templates::get("fish").unwrap().space().unwrap();
    let task = TaskConfig::named("fish", None).unwrap();
    let req = Request { op: Some(Op::AddGraph), mirror: Some(true), keep_topology: false };
    let err =
        mutate_plausibly(&fish, &space, req, &task, &mut ChaCha8Rng::seed_from_u64(0)).map(|(_, m)| m).unwrap_err();
    assert!(err.to_string().contains("lands on"), "{err}");
    // The command says so and exits non-zero; without the check it writes the copy.
    let dir = tempdir();
    let out = dir.path().join("out.xml");
    let fish_file = assets()[0].clone();
    let args = ["mutate", fish_file.to_str().unwrap(), "--task", "fish", "--op", "add-graph", "--mirror", "-o"];
    let o = nge().args(args).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("no plausible mutation"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = nge().args(args).arg(&out).arg("--no-check").output().unwrap();
    assert!(o.status.success() && out.is_file());
}

/// Contacts at the initial pose deeper than a tolerance, as (geom name or id, geom name or id).
fn deep_contacts(doc: &Document, task: &TaskConfig) -> Vec<(String, String)> {
    use mujoco_rs::prelude::*;
    let model = nge::sim::compile_doc(&nge::sim::task::compose(doc, task).unwrap()).unwrap();
    let mut data = MjData::new(&model);
    data.forward();
    let name = |g: i32| model.id_to_name(MjtObjBase::mjOBJ_GEOM, g as usize).map_or(format!("#{g}"), str::to_string);
    let thin = |g: i32| model.geom_size()[g as usize][0];
    data.contact()
        .iter()
        .filter(|c| c.exclude == 0 && c.dist < -(0.25 * thin(c.geom[0]).min(thin(c.geom[1]))).max(5e-4))
        .map(|c| (name(c.geom[0]), name(c.geom[1])))
        .collect()
}

fn chain_strategy() -> impl Strategy<Value = (usize, u64, usize)> {
    (0..all_models().len(), any::<u64>(), 3usize..12)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// Plausible mutation chains on every template and asset: each step is found within the
    /// redraws, and no step leaves a colliding geom deeper inside something than the start did.
    #[test]
    fn every_mutation_of_every_template_and_asset_is_plausible((model, seed, len) in chain_strategy()) {
        let path = &all_models()[model];
        let task = TaskConfig::named(task_of(path), None).unwrap();
        let mut space = nge::templates::get(task_of(path)).unwrap().space().unwrap();
        // Half the chains also split limbs (Add-Node's knee, off in the bundled spaces).
        space.limb.split = if seed % 2 == 0 { 0.0 } else { 0.5 };
        let mut doc = load(path);
        let start = deep_contacts(&doc, &task);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for step in 0..len {
            let (next, m) = mutate_plausibly(&doc, &space, Request::default(), &task, &mut rng)
                .unwrap_or_else(|e| panic!("{} step {step}: {e}", path.display()));
            let deep: Vec<_> = deep_contacts(&next, &task).into_iter().filter(|c| !start.contains(c)).collect();
            prop_assert!(deep.is_empty(), "{} step {step} ({:?} on {}): {deep:?}", path.display(), m.op, m.target);
            doc = next;
        }
    }
}

/// A fish of the bundled template with the given limbs on its torso (contacts are off in water).
fn fish_with(limbs: &str) -> Document {
    let xml = format!(
        r#"<mujoco><compiler angle="degree"/>
  <option timestep="0.004" density="5000" viscosity="0.0001" gravity="0 0 0"><flag contact="disable" gravity="disable"/></option>
  <default><joint type="hinge" limited="true" range="-40 40" damping="2e-5" armature="1e-5"/>
    <geom type="ellipsoid" density="1000"/><position kp="5e-4" ctrlrange="-1 1" ctrllimited="true"/></default>
  <worldbody><body name="torso"><freejoint name="root"/>
    <geom name="torso" size="0.012 0.03 0.01"/><site name="head" pos="0 0.03 0" size="0.002"/>
    {limbs}
  </body></worldbody></mujoco>"#
    );
    Document::parse_str(&xml, "fish").unwrap()
}

/// A flat plate on the torso at `at`, along the same axis as its neighbours.
fn plate(name: &str, at: &str, size: &str) -> String {
    format!(
        r#"<body name="{name}" pos="{at}"><joint name="{name}_j" axis="1 0 0"/>
        <geom name="{name}" pos="0.0101 -0.0229 -0.0082" zaxis="0.383 -0.869 -0.312" size="{size}"/></body>"#
    )
}

#[test]
fn plates_through_each_other_in_water_are_caught_and_plates_side_by_side_are_not() {
    // With contacts off nothing collides, yet each body takes its own share of the fluid's
    // force: a plate grown through another pushes the water twice from one place.
    let task = TaskConfig::named("fish", None).unwrap();
    let one = plate("limb_1", "0.0065 -0.0156 -0.0066", "0.0099 0.0022 0.0263");
    let parent = fish_with(&one);
    let through = fish_with(&format!("{one}{}", plate("limb_3", "0.0145 -0.0156 -0.0066", "0.016 0.004 0.045")));
    let reasons = judge(&parent, &through, &task).unwrap();
    assert!(reasons.iter().any(|r| r.contains("'limb_3'") && r.contains("overlaps")), "{reasons:?}");
    // The triple tail a search from scratch found: parallel plates 3-6 mm apart, not touching.
    let beside = fish_with(&format!("{one}{}", plate("limb_3", "0.0011 -0.0108 0.0093", "0.0127 0.0032 0.0315")));
    assert_eq!(judge(&parent, &beside, &task).unwrap(), Vec::<String>::new());
}

#[test]
fn a_robot_whose_limbs_do_not_reach_the_floor_is_lowered_onto_it_and_a_small_drop_is_kept() {
    use nge::sim::plausible::lift_onto_floor;
    let task = forward();
    // Legs of 0.7 m: the feet are 5 cm above the floor, a small drop, kept as the author wrote it.
    let standing = biped("");
    assert_eq!(lift_onto_floor(&standing, &standing, &task).unwrap().to_xml(), standing.to_xml());
    // Legs of 0.2 m: the feet hover 0.55 m up (more than a quarter of the torso's 1 m), so the
    // robot would drop and count as fallen; it is lowered until its feet touch the floor.
    let xml = biped_legs(0.2, "").to_xml().replace("0 0 0 0 0 -0.7", "0 0 0 0 0 -0.2");
    let hovering = Document::parse_str(&xml, "short").unwrap();
    let lowered = lift_onto_floor(&hovering, &hovering, &task).unwrap();
    let torso = lowered.root().descendants().into_iter().find(|e| e.attr("name") == Some("torso")).unwrap();
    let z: f64 = torso.attr("pos").unwrap().split_whitespace().nth(2).unwrap().parse().unwrap();
    assert!((z - 0.45).abs() < 1e-3, "the torso is lowered from 1.0 to 0.45, not {z}");
    assert!(nge::sim::plausible::inspect(&lowered, &task).unwrap().iter().all(|r| !r.contains("inside")));
}

/// The height of a robot's body named `torso`.
fn torso_z(doc: &Document) -> f64 {
    let torso = doc.root().descendants().into_iter().find(|e| e.attr("name") == Some("torso")).unwrap();
    torso.attr("pos").unwrap().split_whitespace().nth(2).unwrap().parse().unwrap()
}

#[test]
fn a_leg_grown_under_a_robot_that_stood_lifts_it_as_far_as_the_leg_needs() {
    use nge::sim::plausible::lift_onto_floor;
    let task = forward();
    // The biped stands (feet 5 cm up); its left leg grows from 0.7 m to 1.5 m and reaches 0.75 m
    // below the floor, three quarters of the torso's height: the robot is lifted onto it.
    let (parent, child) = (biped(""), biped_legs(1.5, ""));
    let lifted = lift_onto_floor(&parent, &child, &task).unwrap();
    assert!((torso_z(&lifted) - 1.75).abs() < 2e-3, "lifted by 0.75 m: torso at {}", torso_z(&lifted));
    assert_eq!(judge(&parent, &lifted, &task).unwrap(), Vec::<String>::new());
    // A robot whose own legs are 0.55 m in the floor (its parent's too) is lifted by a quarter of
    // its height at most: it is left as it is, and the check names the floor.
    let deep = biped_legs(1.3, "").to_xml().replace("0 0 0 0 0 -0.7", "0 0 0 0 0 -1.3");
    let deep = Document::parse_str(&deep, "deep").unwrap();
    assert_eq!(lift_onto_floor(&deep, &deep, &task).unwrap().to_xml(), deep.to_xml());
    let reasons = nge::sim::plausible::inspect(&deep, &task).unwrap();
    assert!(reasons.iter().any(|r| r.contains("inside") && r.contains("floor")), "{reasons:?}");
}

#[test]
fn a_planar_legs_mirror_image_is_itself_so_its_copy_goes_beside_it_and_a_partners_place_stays_taken() {
    let task = TaskConfig::named("walker", None).unwrap();
    let template = nge::templates::get("walker").unwrap();
    // Any sub-tree may be copied (the template keeps legs chains, a thigh without room for a
    // second shin).
    let mut space = template.space().unwrap();
    space.limb.max_children = 0;
    let mirror = Request { op: Some(Op::AddGraph), mirror: Some(true), keep_topology: false };
    // The template's torso standing on one leg in its own plane (y = 0).
    let torso = r#"<geom name="torso" type="capsule" fromto="0 0 0.3 0 0 -0.3" size="0.07"/>"#;
    let leg = r#"<body name="leg" pos="0 0 -0.37"><joint name="hip" type="hinge" axis="0 1 0" range="-60 60"/>
        <geom name="leg" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05"/></body>"#;
    let xml = template.document().unwrap().to_xml().replace(torso, &format!("{torso}{leg}"));
    let doc = Document::parse_str(&xml.replace(r#"pos="0 0 1.3""#, r#"pos="0 0 0.92""#), "one leg").unwrap();
    let (two, m) = nge::mjcf::mutate::mutate(&doc, &space, mirror, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    assert_eq!(m.copied_from, vec!["leg".to_string()]);
    assert_eq!(judge(&doc, &two, &task).unwrap(), Vec::<String>::new(), "a second leg beside the first");
    let copy = two.root().descendants().into_iter().find(|e| e.attr("name") == Some(m.added[0].as_str())).unwrap();
    let pos: Vec<f64> = copy.attr("pos").unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert!(pos[0].abs() < 1e-9 && (pos[2] + 0.37).abs() < 1e-9, "at the same hip in x-z: {pos:?}");
    assert!(pos[1] >= 0.1, "beside it, at least two radii across the plane: {pos:?}");
    // The hand walker's thighs are a pair already (y = ±0.05): a thigh's mirrored copy lands on
    // the other thigh and is refused.
    let hand = load(&root().join("assets/walker.xml"));
    let mut refused = 0;
    for seed in 0..40 {
        let (child, m) =
            nge::mjcf::mutate::mutate(&hand, &space, mirror, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        if m.copied_from[0].ends_with("_thigh") {
            let reasons = judge(&hand, &child, &task).unwrap();
            assert!(reasons.iter().any(|r| r.contains("lands on")), "seed {seed}: {reasons:?}");
            refused += 1;
        }
    }
    assert!(refused >= 3, "thighs drawn as sources ({refused} of 40)");
}
