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
