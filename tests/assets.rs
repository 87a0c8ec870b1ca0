//! The bundled reference creatures: each compiles, stays stable for a few seconds under zero
//! control, and is a valid species of its template's design space.

mod common;
use common::*;
use nge::mjcf::{BodyGraph, View};
use nge::sim;

#[test]
fn assets_are_stable_under_zero_control() {
    for path in all_models() {
        let model = sim::compile_file(&path).unwrap();
        sim::stability::zero_control(&model, 3.0).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

#[test]
fn assets_are_valid_species_of_their_templates() {
    for path in assets() {
        let doc = load(&path);
        let view = View::new(&doc).unwrap();
        let graph = BodyGraph::build(&doc, &view).unwrap();
        let space = nge::templates::get(task_of(&path)).unwrap().space().unwrap();
        let v = space.violations(&doc, &view, &graph).unwrap();
        assert!(v.is_empty(), "{}: {v:?}", path.display());
    }
}

#[test]
fn an_unstable_robot_is_reported_not_a_crash() {
    let dir = tempdir();
    let f = write(
        dir.path(),
        "boom.xml",
        r#"<mujoco><option timestep="0.01"/><worldbody>
      <body><freejoint/><geom size="0.01" mass="1e-9"/>
        <body pos="0.02 0 0"><joint name="j" axis="0 0 1"/><geom size="0.01" mass="1e-9"/></body></body>
    </worldbody><actuator><motor joint="j" gear="1e9"/></actuator></mujoco>"#,
    );
    let model = sim::compile_file(&f).unwrap();
    let mut data = mujoco_rs::prelude::MjData::new(&model);
    data.ctrl_mut()[0] = 1.0;
    let mut reason = None;
    for _ in 0..1000 {
        data.step();
        if let Some(r) = sim::stability::instability(&data) {
            reason = Some(r);
            break;
        }
    }
    assert!(reason.is_some(), "an absurd gear on a tiny mass must be detected");
}

#[test]
fn violations_name_what_lies_outside_the_space() {
    let doc = load(&assets()[1]);
    let view = View::new(&doc).unwrap();
    let graph = BodyGraph::build(&doc, &view).unwrap();
    let mut space = nge::templates::get("walker").unwrap().space().unwrap();
    space.bounds.gear = Some([50.0, 60.0]);
    space.max_bodies = 3;
    let v = space.violations(&doc, &view, &graph).unwrap();
    assert!(v.iter().any(|s| s.contains("7 bodies")), "{v:?}");
    assert_eq!(v.iter().filter(|s| s.contains("gear")).count(), 6, "{v:?}");
}

#[test]
fn a_template_space_widens_to_hold_a_users_robot() {
    let doc = load(&assets()[1]);
    let view = View::new(&doc).unwrap();
    let graph = BodyGraph::build(&doc, &view).unwrap();
    let template = nge::templates::get("walker").unwrap().space().unwrap();
    // A space that holds the robot already is left as it is.
    let (same, none) = template.clone().holding(&doc, &view, &graph).unwrap();
    assert!(none.is_empty(), "{none:?}");
    assert_eq!(same, template);
    // The hand walker's gears are 30-35, its hinges 90-120 degrees wide, its bodies 7.
    let mut narrow = template.clone();
    narrow.bounds.gear = Some([50.0, 60.0]);
    narrow.bounds.joint_range_deg = [10.0, 20.0];
    narrow.max_bodies = 3;
    narrow.min_bodies = 2;
    let (held, widened) = narrow.holding(&doc, &view, &graph).unwrap();
    assert!(held.violations(&doc, &view, &graph).unwrap().is_empty(), "{widened:?}");
    assert_eq!(held.bounds.gear, Some([30.0, 60.0]));
    assert_eq!(held.bounds.joint_range_deg, [10.0, 120.0]);
    assert_eq!((held.min_bodies, held.max_bodies), (2, 7));
    assert_eq!(held.bounds.radius, template.bounds.radius, "bounds the robot lies within stay");
    assert_eq!(widened.len(), 3, "{widened:?}");
    assert!(widened.contains(&"gear [50.0, 60.0] to [30.0, 60.0]".to_string()), "{widened:?}");
}
