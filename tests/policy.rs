//! The graph networks on real libtorch: one VarStore fits every topology (a parent's weights run a
//! child with more and with fewer nodes) for the hypernetwork, the transformer and NerveNet++;
//! the hypernetwork's precomputed weights act as its direct forward; attention reaches every node
//! in one step; NerveNet++'s GRU state carries and its messages propagate one hop per step.

mod common;
use common::*;
use nge::mjcf::mutate::mutate;
use nge::mjcf::{Document, Op, Request};
use nge::policy::gnn::{GnnConfig, GraphTensors, NerveNet};
use nge::policy::net::{Net, NetKind};
use nge::sim::{Species, TaskConfig, VecEnv};
use rand::SeedableRng;
use tch::{Device, Tensor, nn};

fn obs_tensors(env: &VecEnv) -> Vec<Tensor> {
    nge::policy::gnn::obs_tensors(&env.obs, &env.layout, None)
}

fn run(net: &Net, s: &Species, task: &TaskConfig) -> (Tensor, Tensor) {
    let env = VecEnv::new(s, task, 3, 0);
    let g = GraphTensors::new(&s.graph, net.aggregation());
    let step = net.step(&g, &obs_tensors(&env), &net.zero_state(&g, 3));
    assert_eq!(step.mean.size(), vec![3, s.model.nu()]);
    assert_eq!(step.value.size(), vec![3]);
    assert_eq!(step.log_std.size(), vec![s.model.nu()]);
    (step.mean, step.value)
}

const GRAPH_NETS: [NetKind; 4] = [NetKind::Hyper, NetKind::Transformer, NetKind::Nervenet, NetKind::Bodyshare];

#[test]
fn one_varstore_runs_parents_and_children_of_any_size() {
    tch::manual_seed(0);
    let path = &assets()[0];
    let task = TaskConfig::named("fish", None).unwrap();
    let parent = Document::load(path).unwrap();
    let space = nge::templates::get("fish").unwrap().space().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let bigger = mutate(&parent, &space, Request { op: Some(Op::AddNode), ..Default::default() }, &mut rng).unwrap().0;
    let smaller =
        mutate(&parent, &space, Request { op: Some(Op::DelGraph), ..Default::default() }, &mut rng).unwrap().0;
    let g0 = GraphTensors::new(&Species::new(&parent, &task).unwrap().graph, nge::policy::gnn::Aggregation::Mean);
    for kind in GRAPH_NETS {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Net::new(&vs.root(), kind.config(&g0));
        let dir = tempdir();
        let file = dir.path().join("policy.safetensors");
        vs.save(&file).unwrap();
        let mut vs2 = nn::VarStore::new(Device::Cpu);
        let net2 = Net::new(&vs2.root(), kind.config(&g0));
        vs2.load(&file).unwrap();
        for doc in [&parent, &bigger, &smaller] {
            let s = Species::new(doc, &task).unwrap();
            let (m1, v1) = run(&net, &s, &task);
            let (m2, v2) = run(&net2, &s, &task);
            assert!(
                m1.allclose(&m2, 1e-6, 1e-6, false) && v1.allclose(&v2, 1e-6, 1e-6, false),
                "{kind:?}: loaded weights act the same"
            );
            assert!(bool::try_from(m1.isfinite().all()).unwrap(), "{kind:?}");
        }
    }
    let n = |d: &Document| Species::new(d, &task).unwrap().graph.nodes.len();
    assert!(n(&bigger) > n(&parent) && n(&smaller) < n(&parent));
}

#[test]
fn the_hypernetworks_generated_weights_act_as_its_forward() {
    tch::manual_seed(4);
    let task = TaskConfig::named("cheetah", None).unwrap();
    let s = Species::new(&Document::load(&assets()[2]).unwrap(), &task).unwrap();
    let env = VecEnv::new(&s, &task, 5, 0);
    let g = GraphTensors::new(&s.graph, nge::policy::gnn::Aggregation::Mean);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = Net::new(&vs.root(), NetKind::Hyper.config(&g));
    let (obs, h) = (obs_tensors(&env), net.zero_state(&g, 5));
    let plan = net.plan(&g);
    assert!(matches!(plan, nge::policy::net::Plan::Hyper(_)));
    let (a, b) = (net.step(&g, &obs, &h), net.step_planned(&plan, &g, &obs, &h));
    assert!(a.mean.allclose(&b.mean, 1e-6, 1e-6, false) && a.value.allclose(&b.value, 1e-6, 1e-6, false));
    // Every actuator's output comes from a different generated row: the means differ.
    let m: Vec<f32> = Vec::try_from(a.mean.get(0)).unwrap();
    let distinct = m.iter().zip(m.iter().skip(1)).all(|(x, y)| (x - y).abs() > 1e-7);
    assert!(distinct, "actuators share outputs: {m:?}");
}

#[test]
fn attention_carries_a_far_nodes_observation_in_one_step_and_bodyshare_does_not() {
    tch::manual_seed(5);
    let task = TaskConfig::named("walker", None).unwrap();
    let s = Species::new(&Document::load(&assets()[1]).unwrap(), &task).unwrap();
    let env = VecEnv::new(&s, &task, 1, 0);
    let g = GraphTensors::new(&s.graph, nge::policy::gnn::Aggregation::Mean);
    for (kind, reaches) in [(NetKind::Transformer, true), (NetKind::Bodyshare, false), (NetKind::Hyper, true)] {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Net::new(&vs.root(), kind.config(&g));
        let obs = obs_tensors(&env);
        let poked = obs.iter().map(|t| t.copy()).collect::<Vec<_>>();
        // The left ankle's observation changes; the right hip's actuator (output 0) is far away.
        let _ = poked[2].get(0).get(5).fill_(3.0);
        let h = net.zero_state(&g, 1);
        let out = |o: &[Tensor]| net.step(&g, o, &h).mean.get(0).get(0).double_value(&[]);
        let moved = (out(&obs) - out(&poked)).abs();
        assert_eq!(moved > 1e-7, reaches, "{kind:?}: the right hip hears the left ankle: {moved}");
    }
}

#[test]
fn messages_carry_other_nodes_observations_only_with_message_passing() {
    tch::manual_seed(1);
    let task = TaskConfig::named("walker", None).unwrap();
    let s = Species::new(&Document::load(&assets()[1]).unwrap(), &task).unwrap();
    let env = VecEnv::new(&s, &task, 1, 0);
    for mp in [true, false] {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = GnnConfig { message_passing: mp, ..GnnConfig::default() };
        let net = NerveNet::new(&vs.root(), config);
        let g = GraphTensors::new(&s.graph, net.config.aggregation);
        let obs = obs_tensors(&env);
        let poked = obs.iter().map(|t| t.copy()).collect::<Vec<_>>();
        // Change the left ankle's observation; watch the left knee's actuator, two hops away.
        let _ = poked[2].get(0).get(5).fill_(3.0);
        // Information moves one hop per step: run four, then compare the knee node's state.
        let knee = 1 + env.layout.bodies.len() as i64 + 4;
        let after = |o: &[Tensor]| {
            let mut h = net.zero_state(&g, 1);
            for _ in 0..4 {
                h = net.step(&g, o, &h).hidden;
            }
            h.get(0).get(knee)
        };
        let moved = (after(&obs) - after(&poked)).abs().sum(tch::Kind::Float).double_value(&[]);
        if mp {
            assert!(moved > 1e-3, "with messages the knee hears the ankle ({moved})");
        } else {
            assert!(moved == 0.0, "without messages it cannot ({moved})");
        }
    }
}

#[test]
fn global_context_and_neighbour_views_reach_a_joint_in_one_step() {
    tch::manual_seed(1);
    let task = TaskConfig::named("walker", None).unwrap();
    let s = Species::new(&Document::load(&assets()[1]).unwrap(), &task).unwrap();
    let env = VecEnv::new(&s, &task, 1, 0);
    let knee = 1 + env.layout.bodies.len() as i64 + 4;
    // Without messages, a joint hears the root (kind 0) only through the global context and the
    // bodies (kind 1) only through the neighbour view.
    for (global, neighbour) in [(false, false), (true, false), (false, true)] {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = GnnConfig {
            message_passing: false,
            global_context: global,
            neighbour_obs: neighbour,
            ..GnnConfig::default()
        };
        let net = NerveNet::new(&vs.root(), config);
        let g = GraphTensors::new(&s.graph, net.config.aggregation);
        let obs = obs_tensors(&env);
        let hears = |kind: usize| {
            let mut poked = obs.iter().map(|t| t.copy()).collect::<Vec<_>>();
            let _ = poked[kind].fill_(2.0);
            let h = net.zero_state(&g, 1);
            let after = |o: &[Tensor]| net.step(&g, o, &h).hidden.get(0).get(knee);
            (after(&obs) - after(&poked)).abs().sum(tch::Kind::Float).double_value(&[]) > 1e-6
        };
        assert_eq!(hears(0), global, "global context {global}: the knee hears the root");
        assert_eq!(hears(1), neighbour, "neighbour view {neighbour}: the knee hears its bodies");
    }
}

#[test]
fn the_hidden_state_carries_across_steps() {
    tch::manual_seed(2);
    let task = TaskConfig::named("cheetah", None).unwrap();
    let s = Species::new(&Document::load(&assets()[2]).unwrap(), &task).unwrap();
    let env = VecEnv::new(&s, &task, 2, 0);
    let vs = nn::VarStore::new(Device::Cpu);
    let net = NerveNet::new(&vs.root(), GnnConfig::default());
    let g = GraphTensors::new(&s.graph, net.config.aggregation);
    let obs = obs_tensors(&env);
    let first = net.step(&g, &obs, &net.zero_state(&g, 2));
    let second = net.step(&g, &obs, &first.hidden);
    assert!(!first.hidden.allclose(&second.hidden, 1e-6, 1e-6, false));
    assert_eq!(first.hidden.size(), vec![2, s.graph.nodes.len() as i64, 64]);
}

/// A small regression problem: the loss of `w · x` against `y`.
fn quadratic(w: &Tensor) -> Tensor {
    let x = Tensor::from_slice(&[1.0f32, -2.0, 0.5, 3.0]);
    (w * &x - Tensor::from_slice(&[0.3f32, 1.0, -0.7, 2.0])).square().sum(tch::Kind::Float)
}

#[test]
fn our_adam_matches_libtorchs_and_its_state_survives_a_save() {
    use nge::policy::adam::Adam;
    let make = || {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var("w", &[4], nn::Init::Const(0.5));
        (vs, w)
    };
    let (vs_a, w_a) = make();
    let (vs_b, w_b) = make();
    let mut ours = Adam::new(&vs_a, 0.05);
    let mut theirs = nn::OptimizerConfig::build(nn::Adam::default(), &vs_b, 0.05).unwrap();
    for _ in 0..20 {
        ours.backward_step_clip_norm(&quadratic(&w_a), 1e9);
        theirs.backward_step(&quadratic(&w_b));
    }
    assert!(w_a.allclose(&w_b, 1e-5, 1e-6, false), "{w_a} vs {w_b}");
    // Save after 20 steps, load into a fresh optimizer, continue: same as never stopping.
    let dir = tempdir();
    ours.save(&dir.path().join("opt.safetensors")).unwrap();
    let (vs_c, w_c) = make();
    tch::no_grad(|| w_c.shallow_clone().copy_(&w_a));
    let mut resumed = Adam::new(&vs_c, 0.05);
    resumed.load(&dir.path().join("opt.safetensors")).unwrap();
    for _ in 0..5 {
        ours.backward_step_clip_norm(&quadratic(&w_a), 1e9);
        resumed.backward_step_clip_norm(&quadratic(&w_c), 1e9);
    }
    assert!(w_a.allclose(&w_c, 1e-6, 1e-7, false), "resumed {w_c} vs continuous {w_a}");
    // The clip bounds the first step's size.
    let (vs_d, w_d) = make();
    let mut clipped = Adam::new(&vs_d, 1.0);
    let before = w_d.copy();
    clipped.backward_step_clip_norm(&(quadratic(&w_d) * 1e6), 1e-3);
    assert!(bool::try_from((&w_d - before).abs().max().le(1.0 + 1e-4)).unwrap());
    // Several parameters share one flat state; one the loss never reaches stays where it is, as
    // in libtorch's Adam, and the others still match it.
    let make2 = || {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var("w", &[4], nn::Init::Const(0.5));
        let x = vs.root().var("x", &[2, 3], nn::Init::Const(-0.25));
        let u = vs.root().var("u", &[3], nn::Init::Const(2.0));
        (vs, w, x, u)
    };
    let loss2 = |w: &Tensor, x: &Tensor| quadratic(w) + (x * 3.0 - 1.0).square().sum(tch::Kind::Float);
    let ((vs_e, w_e, x_e, u_e), (vs_f, w_f, x_f, u_f)) = (make2(), make2());
    let mut ours = Adam::new(&vs_e, 0.05);
    let mut theirs = nn::OptimizerConfig::build(nn::Adam::default(), &vs_f, 0.05).unwrap();
    for _ in 0..20 {
        ours.backward_step_clip_norm(&loss2(&w_e, &x_e), 1e9);
        theirs.backward_step(&loss2(&w_f, &x_f));
    }
    assert!(w_e.allclose(&w_f, 1e-5, 1e-6, false) && x_e.allclose(&x_f, 1e-5, 1e-6, false), "{x_e} vs {x_f}");
    assert!(u_e.allclose(&u_f, 0.0, 0.0, false) && u_e.allclose(&Tensor::from_slice(&[2.0f32; 3]), 0.0, 0.0, false));
}
