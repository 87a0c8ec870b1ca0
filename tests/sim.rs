//! Tasks, the VecEnv and per-node observations on real MuJoCo: determinism, index tables against
//! MuJoCo's own named access, termination and truncation, unstable robots, imported robots,
//! parallel rollouts.

mod common;
use common::*;
use mujoco_rs::prelude::*;
use nge::mjcf::{Document, NodeKind};
use nge::sim::obs::{BODY_OBS, JOINT_OBS, ROOT_OBS};
use nge::sim::rollout::{FixedPolicy, rollout, rollout_many};
use nge::sim::{Species, TaskConfig, VecEnv};

fn species(path: &std::path::Path, task: &TaskConfig) -> Species {
    Species::new(&Document::load(path).unwrap(), task).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn short(name: &str, steps: usize) -> TaskConfig {
    TaskConfig { episode_steps: steps, ..TaskConfig::named(name, None).unwrap() }
}

#[test]
fn zero_policy_returns_are_deterministic_for_a_seed() {
    for path in assets() {
        let task = short(task_of(&path), 60);
        let s = species(&path, &task);
        let a = rollout(&s, &task, FixedPolicy::Zero, 2, 5);
        let b = rollout(&s, &task, FixedPolicy::Zero, 2, 5);
        let c = rollout(&s, &task, FixedPolicy::Zero, 2, 6);
        assert_eq!((&a.returns, &a.lengths), (&b.returns, &b.lengths), "{}", path.display());
        assert_ne!(a.returns, c.returns, "reset noise depends on the seed");
        assert!(a.lengths.iter().all(|&l| (1..=60).contains(&l)), "{:?}", a.lengths);
        assert!(a.invalid.is_none() && a.returns.iter().all(|r| r.is_finite()));
    }
}

#[test]
fn observation_tables_match_mujoco_named_access() {
    for path in assets() {
        let task = short(task_of(&path), 1000);
        let s = species(&path, &task);
        let mut env = VecEnv::new(&s, &task, 3, 1);
        let actions: Vec<f32> = (0..env.envs() * env.nu()).map(|i| ((i % 7) as f32 - 3.0) / 3.0).collect();
        for _ in 0..5 {
            env.step(&actions);
        }
        let model = env.model().clone();
        let joints: Vec<_> = s.graph.nodes.iter().filter(|n| n.kind == NodeKind::Joint).collect();
        let bodies: Vec<_> = s.graph.nodes.iter().filter(|n| n.kind == NodeKind::Body).collect();
        for e in 0..env.envs() {
            let data = env.data(e);
            for (k, n) in joints.iter().enumerate() {
                let q = data.joint(&n.name).unwrap().view(data).qpos[0];
                let v = data.joint(&n.name).unwrap().view(data).qvel[0];
                let o = &env.obs.joint[(e * joints.len() + k) * JOINT_OBS..][..JOINT_OBS];
                assert!(
                    (o[0] as f64 - q.sin()).abs() < 1e-5 && (o[1] as f64 - q.cos()).abs() < 1e-5,
                    "{} {}",
                    path.display(),
                    n.name
                );
                assert!((o[2] as f64 - v).abs() < 1e-4 * (1.0 + v.abs()), "{}", n.name);
            }
            let root = model.name_to_id(MjtObjBase::mjOBJ_BODY, &s.graph.nodes[0].name).unwrap();
            let r = &env.obs.root[e * ROOT_OBS..][..ROOT_OBS];
            assert!((r[0] as f64 - data.xpos()[root][2]).abs() < 1e-5);
            for (k, n) in bodies.iter().enumerate() {
                let id = model.name_to_id(MjtObjBase::mjOBJ_BODY, &n.name).unwrap();
                let o = &env.obs.body[(e * bodies.len() + k) * BODY_OBS..][..BODY_OBS];
                for (i, &x) in o[..3].iter().enumerate() {
                    assert!((x as f64 - (data.xpos()[id][i] - data.xpos()[root][i])).abs() < 1e-5, "{}", n.name);
                }
            }
        }
    }
}

#[test]
fn time_limits_truncate_and_fall_heights_terminate() {
    let path = &assets()[1];
    let task = short("walker", 5);
    let s = species(path, &task);
    let mut env = VecEnv::new(&s, &task, 2, 0);
    let a = vec![0.0; env.envs() * env.nu()];
    for step in 1..=5 {
        env.step(&a);
        assert_eq!(env.truncated, vec![step == 5; 2]);
        assert_eq!(env.terminated, vec![false; 2]);
    }
    assert_eq!(env.episodes.len(), 2);
    for i in 0..2 {
        // Without a reset the clock would stand at 5 actions of simulated time.
        assert_eq!(env.data(i).time(), 0.0, "env {i} started a new episode");
    }
    assert_ne!(env.obs.root, env.terminal_obs.root, "the terminal observation is the old episode's last");
    let falls = TaskConfig { fall_height: Some(5.0), ..task };
    let mut env = VecEnv::new(&s, &falls, 1, 0);
    env.step(&a[..env.nu()]);
    assert!(env.terminated[0] && !env.truncated[0]);
}

const UNSTABLE: &str = r#"<mujoco><option timestep="0.01"/><worldbody>
  <body name="torso"><freejoint/><geom size="0.01" mass="1e-9"/>
    <body pos="0.02 0 0"><joint name="j" axis="0 0 1"/><geom size="0.01" mass="1e-9"/></body></body>
</worldbody><actuator><motor joint="j" gear="1e12"/></actuator></mujoco>"#;

#[test]
fn an_unstable_robot_is_invalid_not_a_panic() {
    let dir = tempdir();
    let f = write(dir.path(), "boom.xml", UNSTABLE);
    let task = TaskConfig::named("forward", None).unwrap();
    let s = species(&f, &task);
    let r = rollout(&s, &task, FixedPolicy::Random, 2, 0);
    assert!(r.invalid.is_some(), "{r:?}");
    let out = nge()
        .args(["rollout", f.to_str().unwrap(), "--task", "forward", "--policy", "random", "--json"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["invalid"].is_string(), "{v}");
    assert_eq!(out.status.code(), Some(3));
}

const ANT: &str = r#"<mujoco model="ant">
  <default><joint limited="true" damping="1"/><geom type="capsule" size="0.08" density="5"/><motor ctrlrange="-1 1" ctrllimited="true" gear="15"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1"/>
    <body name="torso" pos="0 0 0.75">
      <freejoint name="root"/>
      <geom type="sphere" size="0.25"/>
      <body name="front_left" pos="0.2 0.2 0"><joint name="hip1" axis="0 0 1" range="-30 30"/><geom fromto="0 0 0 0.2 0.2 0"/>
        <body pos="0.2 0.2 0"><joint name="ankle1" axis="-1 1 0" range="30 70"/><geom fromto="0 0 0 0.4 0.4 0"/></body></body>
      <body name="front_right" pos="-0.2 0.2 0"><joint name="hip2" axis="0 0 1" range="-30 30"/><geom fromto="0 0 0 -0.2 0.2 0"/>
        <body pos="-0.2 0.2 0"><joint name="ankle2" axis="1 1 0" range="-70 -30"/><geom fromto="0 0 0 -0.4 0.4 0"/></body></body>
      <body name="back_left" pos="-0.2 -0.2 0"><joint name="hip3" axis="0 0 1" range="-30 30"/><geom fromto="0 0 0 -0.2 -0.2 0"/>
        <body pos="-0.2 -0.2 0"><joint name="ankle3" axis="-1 1 0" range="-70 -30"/><geom fromto="0 0 0 -0.4 -0.4 0"/></body></body>
      <body name="back_right" pos="0.2 -0.2 0"><joint name="hip4" axis="0 0 1" range="-30 30"/><geom fromto="0 0 0 0.2 -0.2 0"/>
        <body pos="0.2 -0.2 0"><joint name="ankle4" axis="1 1 0" range="30 70"/><geom fromto="0 0 0 0.4 -0.4 0"/></body></body>
    </body>
  </worldbody>
  <actuator><motor joint="hip1"/><motor joint="ankle1"/><motor joint="hip2"/><motor joint="ankle2"/>
    <motor joint="hip3"/><motor joint="ankle3"/><motor joint="hip4"/><motor joint="ankle4"/></actuator>
</mujoco>"#;

#[test]
fn forward_task_runs_imported_free_and_planar_robots() {
    let dir = tempdir();
    let ant = write(dir.path(), "ant.xml", ANT);
    for (path, axis) in
        [(ant, nge::sim::Axis::X), (assets()[3].clone(), nge::sim::Axis::X), (assets()[0].clone(), nge::sim::Axis::Y)]
    {
        let task = TaskConfig { episode_steps: 100, ..TaskConfig::named("forward", Some(axis)).unwrap() };
        let s = species(&path, &task);
        let r = rollout(&s, &task, FixedPolicy::Random, 2, 3);
        assert!(r.invalid.is_none(), "{}: {r:?}", path.display());
        // A hopper driven at random falls (the forward task's fall rule ends its episodes).
        assert!(r.lengths.iter().all(|&l| (10..=100).contains(&l)), "{}: {r:?}", path.display());
        assert!(r.returns.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn template_grown_creatures_compose_into_their_world() {
    for task_name in ["fish", "walker", "cheetah"] {
        let tpl = nge::templates::get(task_name).unwrap();
        let space = tpl.space().unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(4);
        let req = nge::mjcf::Request { op: Some(nge::mjcf::Op::AddNode), ..Default::default() };
        let (doc, log) = nge::mjcf::mutate::mutate_chain(&tpl.document().unwrap(), &space, req, 3, &mut rng).unwrap();
        let task = short(task_name, 50);
        let s = Species::new(&doc, &task).unwrap();
        // Each Add-Node grows a limb, a leg of segments or (the walker's `pair`) two of either.
        let limbs: usize = log.iter().map(|m| m.added.len()).sum();
        assert!(limbs >= 3, "{task_name}: {limbs} limbs from 3 Add-Nodes");
        assert_eq!(s.model.nu() as usize, limbs * space.limb.joint_axes.len(), "{task_name}");
        let r = rollout(&s, &task, FixedPolicy::Random, 1, 0);
        assert!(r.invalid.is_none(), "{task_name}: {r:?}");
    }
}

#[test]
fn many_species_roll_out_in_parallel_with_the_same_results() {
    let docs: Vec<Document> = assets()[1..].iter().map(|p| Document::load(p).unwrap()).collect();
    let task = short("walker", 40);
    let par = rollout_many(&docs, &task, FixedPolicy::Zero, 2, 9);
    for (doc, r) in docs.iter().zip(par) {
        let seq = rollout(&Species::new(doc, &task).unwrap(), &task, FixedPolicy::Zero, 2, 9);
        assert_eq!(r.unwrap().returns, seq.returns);
    }
}

#[test]
fn rollout_and_bench_commands_print_json() {
    let fish = root().join("assets/fish.xml");
    let out = nge()
        .args(["rollout", fish.to_str().unwrap(), "--task", "fish", "--episodes", "2", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["returns"].as_array().unwrap().len(), 2);
    assert_eq!(v["lengths"][0], 1000);
    assert!(v["invalid"].is_null());
    // The zero policy writes 2 × 1000 actions of every actuator, none beyond its ctrlrange.
    let controls = v["controls"].as_u64().unwrap();
    assert!(controls >= 2000 && controls.is_multiple_of(2000) && v["clipped"] == 0, "{v}");
    let out = nge()
        .args(["bench", "sim", fish.to_str().unwrap(), "--task", "fish", "--envs", "2", "--seconds", "1.5", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("missing {k}: {v}"));
    assert_eq!((v["frame_skip"].as_u64(), v["envs"].as_u64()), (Some(10), Some(2)), "{v}");
    // The fish steps at thousands of MuJoCo steps per second here; the VecEnv's two environments
    // step on up to two threads against the raw loop's one, so it can be at most twice as fast
    // (an idle CI measured 1.58x; 1.5 s: rounds of a quarter second, long enough that a loaded
    // machine's time slices do not decide them).
    assert!(f("raw_mj_steps_per_s") > 1000.0 && f("env_steps_per_s") > 10.0, "{v}");
    assert!(f("env_steps_per_s") * 10.0 <= f("raw_mj_steps_per_s") * 2.0 * 1.5, "{v}");
    let overhead = 1.0 - f("env_steps_per_s") * 10.0 / f("raw_mj_steps_per_s");
    assert!((f("overhead") - overhead).abs() < 1e-9 && f("overhead") < 0.9, "{v}");
    let walker = root().join("assets/walker.xml");
    let out = nge()
        .args(["bench", "mutate", walker.to_str().unwrap(), "--task", "walker", "--count", "3", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("missing {k}: {v}"));
    assert_eq!(v["count"].as_u64(), Some(3), "{v}");
    // A checked mutation compiles the child at least once: it cannot cost less than a compile.
    assert!(f("compile_ms") > 0.0 && f("mutation_ms") >= f("compile_ms") && f("unchecked_ms") > 0.0, "{v}");
}

const HUMANOID: &str = r#"<mujoco model="mini-humanoid">
  <default><joint damping="2" armature="0.02" limited="true"/><geom type="capsule" size="0.05" density="500"/>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="40"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="torso" pos="0 0 1.3">
      <freejoint name="root"/>
      <geom fromto="0 -0.07 0 0 0.07 0" size="0.07"/>
      <body name="head" pos="0 0 0.19"><joint name="neck" type="ball" range="0 30"/><geom type="sphere" size="0.09"/></body>
      <body name="pelvis" pos="0 0 -0.3"><joint name="abdomen" axis="0 1 0" range="-45 45"/><geom fromto="0 -0.07 0 0 0.07 0" size="0.09"/>
        <body name="thigh_r" pos="0 -0.1 -0.04"><joint name="hip_r_x" axis="1 0 0" range="-25 5"/><joint name="hip_r_y" axis="0 1 0" range="-110 20"/>
          <geom fromto="0 0 0 0 0.01 -0.34"/>
          <body name="shin_r" pos="0 0.01 -0.4"><joint name="knee_r" axis="0 -1 0" range="-160 -2"/><geom fromto="0 0 0 0 0 -0.3" size="0.049"/></body></body>
        <body name="thigh_l" pos="0 0.1 -0.04"><joint name="hip_l_x" axis="-1 0 0" range="-25 5"/><joint name="hip_l_y" axis="0 1 0" range="-110 20"/>
          <geom fromto="0 0 0 0 -0.01 -0.34"/>
          <body name="shin_l" pos="0 -0.01 -0.4"><joint name="knee_l" axis="0 -1 0" range="-160 -2"/><geom fromto="0 0 0 0 0 -0.3" size="0.049"/></body></body>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="abdomen"/><motor joint="hip_r_x"/><motor joint="hip_r_y"/><motor joint="knee_r"/>
    <motor joint="hip_l_x"/><motor joint="hip_l_y"/><motor joint="knee_l"/></actuator>
</mujoco>"#;

#[test]
fn a_humanoid_with_a_ball_joint_runs_the_forward_task() {
    let dir = tempdir();
    let f = write(dir.path(), "humanoid.xml", HUMANOID);
    let task = TaskConfig { episode_steps: 80, ..TaskConfig::named("forward", None).unwrap() };
    let s = species(&f, &task);
    let mut env = VecEnv::new(&s, &task, 2, 0);
    let a = vec![0.2; env.envs() * env.nu()];
    env.step(&a);
    let neck = s.graph.nodes.iter().filter(|n| n.kind == NodeKind::Joint).position(|n| n.name == "neck").unwrap();
    let q = &env.obs.joint[neck * JOINT_OBS..][..4];
    let norm: f32 = q.iter().map(|x| x * x).sum();
    assert!((norm - 1.0).abs() < 1e-4, "a ball joint's features are its quaternion: {q:?}");
    let r = rollout(&s, &task, FixedPolicy::Random, 2, 1);
    assert!(r.invalid.is_none() && r.lengths.iter().all(|&l| (10..=80).contains(&l)), "{r:?}");
}

#[test]
fn task_settings_can_be_overridden_from_toml() {
    let base = TaskConfig::named("walker", None).unwrap();
    let t = base.clone().with_overrides("frame_skip = 4\nepisode_steps = 20\nfall_height = 0.5\n", "t.toml").unwrap();
    assert_eq!((t.frame_skip, t.episode_steps, t.fall_height), (4, 20, Some(0.5)));
    assert_eq!(t.ctrl_cost, base.ctrl_cost);
    let err = base.with_overrides("frameskip = 4", "t.toml").unwrap_err().to_string();
    assert!(err.contains("unknown key 'frameskip'"), "{err}");
}

#[test]
fn many_episodes_run_in_bounded_rounds() {
    let task = short("walker", 5);
    let s = species(&assets()[3], &task);
    let n = nge::sim::rollout::MAX_LOCKSTEP + 8;
    let a = rollout(&s, &task, FixedPolicy::Random, n, 2);
    assert_eq!(a.returns.len(), n);
    assert_eq!(a.lengths, vec![5; n]);
    assert_eq!(a.returns, rollout(&s, &task, FixedPolicy::Random, n, 2).returns);
}

#[test]
fn the_forward_task_ends_the_episode_of_an_unpowered_biped_that_falls() {
    let walker = &assets()[1];
    let task = TaskConfig::named("forward", None).unwrap();
    let s = species(walker, &task);
    let r = rollout(&s, &task, FixedPolicy::Zero, 2, 0);
    assert!(r.lengths.iter().all(|&l| l < 200), "an unpowered walker falls within seconds: {r:?}");
    // Its fall rule comes from its initial pose: half its standing height, 75 degrees of tilt.
    let h = nge::sim::health::Health::new(&s.model, &task, s.layout.root_body);
    assert!(h.active());
    // Without the rule the same episodes run to the time limit.
    let off = TaskConfig { fall_fraction: 0.0, max_tilt_deg: 180.0, ..task };
    let r = rollout(&species(walker, &off), &off, FixedPolicy::Zero, 2, 0);
    assert_eq!(r.lengths, vec![1000, 1000]);
    // No rule without gravity (the fish's world), whatever the settings say.
    let fish = &assets()[0];
    let task = TaskConfig { fall_fraction: 0.9, max_tilt_deg: 1.0, ..TaskConfig::named("fish", None).unwrap() };
    let s = species(fish, &task);
    assert!(!nge::sim::health::Health::new(&s.model, &task, s.layout.root_body).active());
}

#[test]
fn a_robot_that_moves_on_its_own_is_caught_and_one_at_rest_is_not() {
    for path in assets() {
        let task = TaskConfig::named(task_of(&path), None).unwrap();
        species(&path, &task).check_idle(&task).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    // A cart whose actuator pushes with a constant bias force even at zero control keeps moving.
    let dir = tempdir();
    let pushed = r#"<mujoco><option gravity="0 0 0"/><worldbody>
      <body name="cart"><joint name="x" type="slide" axis="1 0 0"/><geom type="box" size="0.1 0.1 0.1" mass="1"/>
        <body pos="0.2 0 0"><joint name="h" axis="0 0 1"/><geom size="0.05" mass="0.1"/></body></body>
    </worldbody><actuator><general joint="x" biastype="affine" biasprm="0.5 0 0"/><motor joint="h"/></actuator>
    </mujoco>"#;
    let f = write(dir.path(), "pushed.xml", pushed);
    let task = TaskConfig::named("forward", None).unwrap();
    let err = species(&f, &task).check_idle(&task).unwrap_err();
    assert!(matches!(err, nge::sim::SimError::MovesOnItsOwn { .. }), "{err}");
    assert!(err.to_string().contains("moves on its own"), "{err}");
}

#[test]
fn the_alive_bonus_pays_each_step_that_does_not_end_in_a_fall() {
    let walker = &assets()[1];
    let plain = short("walker", 200);
    let bonus = TaskConfig { alive_bonus: 1.0, ..plain.clone() };
    let a = rollout(&species(walker, &plain), &plain, FixedPolicy::Zero, 1, 3);
    let b = rollout(&species(walker, &bonus), &bonus, FixedPolicy::Zero, 1, 3);
    assert_eq!(a.lengths, b.lengths, "the bonus changes no dynamics");
    let len = a.lengths[0] as f64;
    // A walker left alone falls before 200 steps: every step but the last is paid.
    assert!(len < 200.0, "the idle walker falls ({len} steps)");
    assert!(
        (b.returns[0] - a.returns[0] - (len - 1.0)).abs() < 1e-6,
        "{} vs {} over {len} steps",
        b.returns[0],
        a.returns[0]
    );
}

#[test]
fn a_timestep_too_small_to_simulate_is_refused_at_once_not_a_hang() {
    let dir = tempdir();
    let tiny = r#"<mujoco><option timestep="1e-9"/><worldbody><body name="b"><joint name="h" axis="0 0 1"/>
        <geom size="0.1"/></body></worldbody><actuator><motor joint="h"/></actuator></mujoco>"#;
    let f = write(dir.path(), "tiny.xml", tiny);
    let task = TaskConfig::named("forward", None).unwrap();
    let t0 = std::time::Instant::now();
    let err = species(&f, &task).check_idle(&task).unwrap_err();
    assert!(matches!(err, nge::sim::SimError::TimestepTooSmall { .. }), "{err}");
    assert!(t0.elapsed().as_secs() < 5, "refused before simulating");
}

#[test]
fn a_walker_whose_torso_touches_the_floor_has_fallen() {
    // A torso standing on its end on a stand: upright and at its initial height,
    // so only the torso's contact with the floor says it is not walking.
    let dir = tempdir();
    let stander = r#"<mujoco><worldbody><body name="torso" pos="0 0 0.37">
        <joint name="rootz" type="slide" axis="0 0 1"/><joint name="rootx" type="slide" axis="1 0 0"/>
        <joint name="rooty" axis="0 1 0"/><geom type="capsule" fromto="0 0 0.3 0 0 -0.3" size="0.07"/>
        <body name="stand" pos="0 0 -0.3"><geom type="capsule" fromto="-0.25 0 -0.03 0.25 0 -0.03" size="0.04"/></body>
        <body name="arm" pos="0 0 0.3"><joint name="a" axis="0 1 0" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.04"/></body></body></worldbody>
      <actuator><motor joint="a" gear="20"/></actuator></mujoco>"#;
    let f = write(dir.path(), "stander.xml", stander);
    let task = short("walker", 50);
    assert!(task.root_contact_falls, "the walker task's default");
    let r = rollout(&species(&f, &task), &task, FixedPolicy::Zero, 2, 0);
    assert!(r.lengths.iter().all(|&l| l <= 2), "the torso is on the floor from the start: {r:?}");
    let off = TaskConfig { root_contact_falls: false, ..task };
    let r = rollout(&species(&f, &off), &off, FixedPolicy::Zero, 2, 0);
    assert_eq!(r.lengths, vec![50, 50], "without the rule it stands the whole episode");
    // The hand walker stands on its feet: the rule does not end its first steps.
    let hand = short("walker", 20);
    let r = rollout(&species(&assets()[1], &hand), &hand, FixedPolicy::Zero, 1, 0);
    assert!(r.lengths[0] > 10, "{r:?}");
}

#[test]
fn a_robots_default_geom_does_not_become_the_floors() {
    // Gymnasium's Hopper's default geom is frictionless (condim 1) and soft; in the walker's world
    // its floor must keep the template's contact (condim 3, friction 0.7), its own geoms the robot's.
    let xml = r#"<mujoco><default><geom condim="1" solref="0.05 1" friction="0.2 0.1 0.1" margin="0.001"/></default>
      <worldbody><body name="torso" pos="0 0 1"><joint name="rootz" type="slide" axis="0 0 1"/>
        <joint name="rootx" type="slide" axis="1 0 0"/><joint name="rooty" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0.2 0 0 -0.2" size="0.05"/></body></worldbody></mujoco>"#;
    let doc = Document::parse_str(xml, "soft.xml").unwrap();
    let s = Species::new(&doc, &short("walker", 10)).unwrap();
    let m = &s.model;
    let plane = |g: usize| m.geom_type()[g] == MjtGeomBase::mjGEOM_PLANE;
    let floor = (0..m.ngeom() as usize).find(|&g| plane(g)).expect("the walker world has a floor");
    let torso = (0..m.ngeom() as usize).find(|&g| !plane(g)).unwrap();
    assert_eq!((m.geom_condim()[floor], m.geom_condim()[torso]), (3, 1));
    assert_eq!((m.geom_friction()[floor][0], m.geom_friction()[torso][0]), (0.7, 0.2));
    assert_eq!((m.geom_solref()[floor][0], m.geom_solref()[torso][0]), (0.02, 0.05));
    assert_eq!((m.geom_margin()[floor], m.geom_margin()[torso]), (0.0, 0.001));
}

/// A robot of many overlapping spheres (every pair in contact) with `memory` in its `<size>`.
fn crowded(memory: &str, bodies: usize) -> String {
    let spheres: String = (0..bodies)
        .map(|i| {
            format!(
                r#"<body pos="{} 0 0"><joint type="hinge" axis="0 1 0"/><geom size="0.2"/></body>"#,
                i as f64 * 1e-3
            )
        })
        .collect();
    format!(
        r#"<mujoco><size memory="{memory}"/><worldbody><geom type="plane" size="5 5 0.1"/>
        <body name="r" pos="0 0 0.5"><freejoint/><geom size="0.1"/>{spheres}
        <body name="a"><joint name="a" axis="0 1 0"/><geom size="0.05"/></body></body></worldbody>
        <actuator><motor joint="a"/></actuator></mujoco>"#
    )
}

#[test]
fn a_robot_whose_arena_is_too_small_is_simulated_with_mujocos_default() {
    // With its own 300K arena MuJoCo's broadphase overflows the stack on the first step, a fatal
    // error that ends the process (this test's, were it simulated as written).
    let dir = tempdir();
    let f = write(dir.path(), "crowded.xml", &crowded("300K", 300));
    let task = short("forward", 5);
    let s = species(&f, &task);
    assert!(s.model.narena() > 300 * 1024, "the default arena: {}", s.model.narena());
    let r = rollout(&s, &task, FixedPolicy::Zero, 1, 0);
    assert_eq!(r.returns.len(), 1);
    // An author's arena larger than the default is kept.
    let big = write(dir.path(), "big.xml", &crowded("200M", 3));
    assert_eq!(species(&big, &task).model.narena(), 200 * 1024 * 1024);
}

#[test]
fn mujocos_warnings_go_to_stderr_and_leave_json_on_stdout_alone() {
    let dir = tempdir();
    let f = write(dir.path(), "crowded.xml", &crowded("300K", 300));
    let out = nge()
        .args(["rollout", f.to_str().unwrap(), "--task", "forward", "--policy", "zero", "--episodes", "1", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON only");
    assert_eq!(v["returns"].as_array().map(Vec::len), Some(1), "{v}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("mujoco: warning:"), "MuJoCo's contact warnings: {err}");
    // Repeats are counted, not printed: a few lines per kind of message.
    assert!(err.lines().filter(|l| l.starts_with("mujoco:")).count() <= 2 * nge::sim::messages::REPEATS_SHOWN, "{err}");
}

#[test]
fn procedural_textures_are_compiled_small_and_the_document_keeps_them() {
    let xml = r#"<mujoco><asset>
        <texture name="sky" type="skybox" builtin="gradient" rgb1=".4 .6 .8" rgb2="0 0 0" width="800" height="800" mark="random" markrgb="1 1 1" random="0.01"/>
        <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4" width="300" height="300"/>
        <material name="grid" texture="grid" texrepeat="1 1"/></asset>
      <worldbody><geom type="plane" size="5 5 .1" material="grid"/>
        <body pos="0 0 1"><freejoint/><geom type="sphere" size="0.1"/></body></worldbody></mujoco>"#;
    let doc = Document::parse_str(xml, "sky.xml").unwrap();
    let model = nge::sim::compile_doc(&doc).unwrap();
    assert_eq!(model.ntex(), 2, "both textures are compiled (the material still names one)");
    assert!(model.tex_width().iter().all(|&w| w <= 8), "widths {:?}", model.tex_width());
    // The document, and so every file nge writes from it, keeps the author's sizes.
    assert!(doc.to_xml().contains(r#"width="800""#));
}
