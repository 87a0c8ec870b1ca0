//! NerveNet++ (the paper's section 3.2 and appendix A): per node kind an observation encoder Φ and
//! an attribute encoder ζ, input x_u = [Φ(o_u); ζ(A(u))]; one propagation step per environment
//! step with messages M(h_v) from the neighbours, aggregated by mean or sum; a GRU per node kind
//! whose state is carried across steps; a shared output MLP giving the Gaussian mean of each
//! actuator from its node, a state-independent log-std per node kind, and a value readout over
//! all nodes (so children inherit the value function too).
//!
//! Nodes are ordered by kind (root, bodies, joints, tendons), matching the per-kind observation
//! buffers of `sim::obs`.

use crate::mjcf::graph::{self, BodyGraph, NodeKind};
use crate::sim::obs;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// The node kinds in network order.
pub const KINDS: [NodeKind; 4] = [NodeKind::Root, NodeKind::Body, NodeKind::Joint, NodeKind::Tendon];

/// Output slots per node (a node driving several actuators gives each its own slot).
pub const SLOTS: i64 = 4;

/// How messages are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Aggregation {
    /// Mean over neighbours (the reference implementation's).
    Mean,
    /// Sum over neighbours (the paper's text).
    Sum,
}

/// Sizes of the network.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GnnConfig {
    /// Width of Φ's output.
    pub obs_embed: i64,
    /// Width of ζ's output.
    pub attr_embed: i64,
    /// GRU hidden size.
    pub hidden: i64,
    /// Message aggregation.
    pub aggregation: Aggregation,
    /// Whether messages are passed at all (off: the ESS-BodyShare baseline).
    pub message_passing: bool,
    /// Propagation steps per environment step (the reference: 1).
    #[serde(default = "one")]
    pub propagation: i64,
    /// Whether the GRU state is carried across environment steps (the reference: yes); without
    /// it every step starts from a zero state and the network is feed-forward.
    #[serde(default = "yes")]
    pub carry: bool,
    /// Whether the value has its own trunk (Φ, ζ, messages, GRU) instead of reading the policy's.
    #[serde(default)]
    pub separate_value: bool,
    /// Initial log standard deviation of the actions.
    #[serde(default = "init_log_std")]
    pub init_log_std: f64,
    /// Orthogonal-init gain of the output MLP.
    #[serde(default = "output_gain")]
    pub output_gain: f64,
    /// Global context: every node's input also holds the root's encoded observation Φ(o_root),
    /// so each limb sees the body's motion without waiting for messages (off in the reference).
    #[serde(default)]
    pub global_context: bool,
    /// Per-node view of the neighbours: every node's input also holds the mean of its
    /// neighbours' encoded observations, so a joint sees the bodies it moves in the same step
    /// (off in the reference, where that arrives one step late through the carried messages).
    #[serde(default)]
    pub neighbour_obs: bool,
}

fn one() -> i64 {
    1
}
fn yes() -> bool {
    true
}
fn init_log_std() -> f64 {
    -0.5
}
fn output_gain() -> f64 {
    0.01
}

impl Default for GnnConfig {
    fn default() -> Self {
        GnnConfig {
            obs_embed: 32,
            attr_embed: 32,
            hidden: 64,
            aggregation: Aggregation::Mean,
            message_passing: true,
            propagation: one(),
            carry: yes(),
            separate_value: false,
            init_log_std: init_log_std(),
            output_gain: output_gain(),
            global_context: false,
            neighbour_obs: false,
        }
    }
}

fn kind_index(k: NodeKind) -> usize {
    KINDS.iter().position(|&x| x == k).unwrap_or(0)
}

fn obs_features(k: NodeKind) -> i64 {
    obs::features(k) as i64
}

/// The attribute block and the per-node row indices of [`GraphTensors`], from the nodes' counts and
/// attributes per kind.
fn blocks(counts: &[i64; 4], attrs: &[Tensor]) -> (Tensor, Tensor, Tensor) {
    let widths: Vec<i64> = KINDS.iter().map(|&k| attr_features(k)).collect();
    let total: i64 = widths.iter().sum::<i64>() + KINDS.len() as i64;
    let parts: Vec<Tensor> = (0..KINDS.len())
        .map(|ki| {
            let block = Tensor::zeros([counts[ki], total], (Kind::Float, Device::Cpu));
            let before: i64 = widths[..ki].iter().sum();
            block.narrow(1, before, widths[ki]).copy_(&attrs[ki]);
            let _ = block.narrow(1, total - KINDS.len() as i64 + ki as i64, 1).fill_(1.0);
            block
        })
        .collect();
    let (mut features, mut bias, mut row) = (Vec::new(), Vec::new(), 0i64);
    for (ki, &k) in KINDS.iter().enumerate() {
        let f = obs::features(k) as i64;
        for _ in 0..counts[ki] {
            features.extend(row..row + f);
            bias.push(row + f);
            row += f + 1;
        }
    }
    (Tensor::cat(&parts, 0), Tensor::from_slice(&features), Tensor::from_slice(&bias))
}

pub(crate) fn attr_features(k: NodeKind) -> i64 {
    (match k {
        NodeKind::Root => graph::ROOT_ATTRS,
        NodeKind::Body => graph::BODY_ATTRS,
        NodeKind::Joint => graph::JOINT_ATTRS,
        NodeKind::Tendon => graph::TENDON_ATTRS,
    }) as i64
}

/// One robot's graph as tensors: node counts per kind, attributes, edges and actuator outputs.
#[derive(Debug)]
pub struct GraphTensors {
    /// Nodes of each kind (in [`KINDS`] order).
    pub counts: [i64; 4],
    /// A(u) per kind, `[n_k, A_k]`.
    pub attrs: Vec<Tensor>,
    /// Edge sources (both directions), network node order.
    pub src: Tensor,
    /// Edge destinations.
    pub dst: Tensor,
    /// Per node: 1 / degree (mean) or 1 (sum), `[N, 1]`.
    pub scale: Tensor,
    /// The nodes that drive an actuator (network order), `[A]`.
    pub act_nodes: Tensor,
    /// Per actuator: index into the flattened `[A * SLOTS]` outputs of `act_nodes`.
    pub act_index: Tensor,
    /// Per actuator: its node's kind index (for the log-std).
    pub act_kind: Tensor,
    /// Hop distances between nodes along the graph's edges, `[N, N]` (unreachable: `N`).
    pub distance: Tensor,
    /// Every node's A(u) in its kind's block of columns, then a one-hot of its kind (`[N, A + 4]`,
    /// A the kinds' attribute widths summed): one product with the kinds' weights and biases side
    /// by side embeds every node with its own kind's.
    pub attr_block: Tensor,
    /// Per node (network order) and observation feature of its kind: its row in the stack of
    /// every node's block of `F_k + 1` rows (its features' rows, then its bias row), in network
    /// order; `[Σ_k n_k F_k]`.
    pub feature_rows: Tensor,
    /// Per node, its bias row in the same stack, `[N]`.
    pub bias_rows: Tensor,
}

impl GraphTensors {
    /// Tensors for a graph.
    pub fn new(g: &BodyGraph, aggregation: Aggregation) -> GraphTensors {
        let mut order = Vec::new();
        let mut counts = [0i64; 4];
        let mut attrs = Vec::new();
        for (ki, &k) in KINDS.iter().enumerate() {
            let ids: Vec<usize> = g.nodes.iter().filter(|n| n.kind == k).map(|n| n.id).collect();
            counts[ki] = ids.len() as i64;
            let flat: Vec<f32> = ids.iter().flat_map(|&i| g.nodes[i].attributes.clone()).collect();
            attrs.push(Tensor::from_slice(&flat).view([ids.len() as i64, attr_features(k)]));
            order.extend(ids);
        }
        let pos = |id: usize| order.iter().position(|&x| x == id).unwrap_or(0) as i64;
        let (mut src, mut dst) = (Vec::new(), Vec::new());
        for &(a, b, _) in &g.edges {
            src.extend([pos(a), pos(b)]);
            dst.extend([pos(b), pos(a)]);
        }
        let n = order.len();
        let mut degree = vec![0f32; n];
        dst.iter().for_each(|&d| degree[d as usize] += 1.0);
        let scale: Vec<f32> = match aggregation {
            Aggregation::Mean => degree.iter().map(|&d| 1.0 / d.max(1.0)).collect(),
            Aggregation::Sum => vec![1.0; n],
        };
        let mut used = vec![0i64; n];
        let (mut act_nodes, mut act_index, mut act_kind) = (Vec::<i64>::new(), Vec::new(), Vec::new());
        for a in &g.actuators {
            let p = pos(a.node);
            let row = act_nodes.iter().position(|&x| x == p).unwrap_or_else(|| {
                act_nodes.push(p);
                act_nodes.len() - 1
            }) as i64;
            act_index.push(row * SLOTS + used[p as usize].min(SLOTS - 1));
            used[p as usize] += 1;
            act_kind.push(kind_index(g.nodes[a.node].kind) as i64);
        }
        let distance = hop_distances(n, &src, &dst);
        let (attr_block, feature_rows, bias_rows) = blocks(&counts, &attrs);
        GraphTensors {
            counts,
            attrs,
            attr_block,
            feature_rows,
            bias_rows,
            distance: Tensor::from_slice(&distance).view([n as i64, n as i64]),
            src: Tensor::from_slice(&src),
            dst: Tensor::from_slice(&dst),
            scale: Tensor::from_slice(&scale).view([n as i64, 1]),
            act_nodes: Tensor::from_slice(&act_nodes),
            act_index: Tensor::from_slice(&act_index),
            act_kind: Tensor::from_slice(&act_kind),
        }
    }

    /// A copy sharing the tensors' storage.
    pub fn shallow_copy(&self) -> GraphTensors {
        GraphTensors {
            counts: self.counts,
            attrs: self.attrs.iter().map(Tensor::shallow_clone).collect(),
            src: self.src.shallow_clone(),
            dst: self.dst.shallow_clone(),
            scale: self.scale.shallow_clone(),
            act_nodes: self.act_nodes.shallow_clone(),
            act_index: self.act_index.shallow_clone(),
            act_kind: self.act_kind.shallow_clone(),
            distance: self.distance.shallow_clone(),
            attr_block: self.attr_block.shallow_clone(),
            feature_rows: self.feature_rows.shallow_clone(),
            bias_rows: self.bias_rows.shallow_clone(),
        }
    }

    /// Total nodes.
    pub fn nodes(&self) -> i64 {
        self.counts.iter().sum()
    }

    /// Actuators.
    pub fn actuators(&self) -> i64 {
        self.act_index.size()[0]
    }
}

/// All-pairs hop distances (breadth-first from every node) over directed edge lists that hold
/// both directions; `n` where unreachable.
fn hop_distances(n: usize, src: &[i64], dst: &[i64]) -> Vec<i64> {
    let mut adj = vec![Vec::new(); n];
    src.iter().zip(dst).for_each(|(&a, &b)| adj[a as usize].push(b as usize));
    let mut out = vec![n as i64; n * n];
    for s in 0..n {
        let row = &mut out[s * n..(s + 1) * n];
        row[s] = 0;
        let mut queue = std::collections::VecDeque::from([s]);
        while let Some(u) = queue.pop_front() {
            for &v in &adj[u] {
                if row[v] > row[u] + 1 {
                    row[v] = row[u] + 1;
                    queue.push_back(v);
                }
            }
        }
    }
    out
}

/// One environment batch's observations as the network's per-kind inputs `[B, n_k, F_k]`,
/// normalized by `norms` (one per kind, in [`KINDS`] order) when given.
pub fn obs_tensors(
    obs: &obs::ObsBuffers,
    layout: &obs::ObsLayout,
    norms: Option<&[super::RunningNorm]>,
) -> Vec<Tensor> {
    let counts = [1, layout.bodies.len(), layout.joints.len(), layout.tendons.len()];
    let bufs = [&obs.root, &obs.body, &obs.joint, &obs.tendon];
    let b = obs.envs as i64;
    let mut out = Vec::with_capacity(KINDS.len());
    for (i, (&k, buf)) in KINDS.iter().zip(bufs).enumerate() {
        let t = match norms {
            Some(n) => {
                let mut x = buf.clone();
                n[i].apply(&mut x);
                Tensor::from_slice(&x)
            }
            None => Tensor::from_slice(buf),
        };
        out.push(t.view([b, counts[i] as i64, obs_features(k)]));
    }
    out
}

/// A GRU cell whose parameters live under one path.
#[derive(Debug)]
pub(crate) struct GruCell {
    ih: nn::Linear,
    hh: nn::Linear,
}

impl GruCell {
    pub(crate) fn new(p: nn::Path, input: i64, hidden: i64) -> GruCell {
        let c = nn::LinearConfig { ws_init: nn::Init::Orthogonal { gain: 1.0 }, ..Default::default() };
        GruCell { ih: nn::linear(&p / "ih", input, 3 * hidden, c), hh: nn::linear(&p / "hh", hidden, 3 * hidden, c) }
    }

    pub(crate) fn step(&self, x: &Tensor, h: &Tensor) -> Tensor {
        let gi = self.ih.forward(x).chunk(3, -1);
        let gh = self.hh.forward(h).chunk(3, -1);
        let r = (&gi[0] + &gh[0]).sigmoid();
        let z = (&gi[1] + &gh[1]).sigmoid();
        let n = (&gi[2] + r * &gh[2]).tanh();
        (1.0 - &z) * n + z * h
    }
}

/// A tanh MLP with orthogonal init (`gain` on every layer).
pub(crate) fn mlp(p: nn::Path, sizes: &[i64], gain: f64) -> nn::Sequential {
    let mut s = nn::seq();
    for (i, w) in sizes.windows(2).enumerate() {
        let c = nn::LinearConfig { ws_init: nn::Init::Orthogonal { gain }, ..Default::default() };
        s = s.add(nn::linear(&p / format!("l{i}"), w[0], w[1], c));
        if i + 2 < sizes.len() {
            s = s.add_fn(|x| x.tanh());
        }
    }
    s
}

/// Encoders, messages and GRUs: what turns observations into node states.
#[derive(Debug)]
struct Propagator {
    phi: Vec<nn::Linear>,
    zeta: Vec<nn::Linear>,
    message: nn::Sequential,
    gru: Vec<GruCell>,
}

impl Propagator {
    fn new(p: &nn::Path, config: &GnnConfig) -> Propagator {
        let lin = |q: nn::Path, i, o| {
            nn::linear(q, i, o, nn::LinearConfig { ws_init: nn::Init::Orthogonal { gain: 1.0 }, ..Default::default() })
        };
        let name = |k: NodeKind| format!("{k:?}").to_lowercase();
        let views = 1 + config.global_context as i64 + config.neighbour_obs as i64;
        let x = views * config.obs_embed + config.attr_embed;
        let h = config.hidden;
        Propagator {
            phi: KINDS.iter().map(|&k| lin(p / "phi" / name(k), obs_features(k), config.obs_embed)).collect(),
            zeta: KINDS.iter().map(|&k| lin(p / "zeta" / name(k), attr_features(k), config.attr_embed)).collect(),
            message: mlp(p / "message", &[h, h, h, h], 1.0),
            gru: KINDS.iter().map(|&k| GruCell::new(p / "gru" / name(k), x + h, h)).collect(),
        }
    }
}

/// The network. Its parameters depend on the config only, never on a graph.
#[derive(Debug)]
pub struct NerveNet {
    /// Sizes.
    pub config: GnnConfig,
    policy: Propagator,
    value_trunk: Option<Propagator>,
    output: nn::Sequential,
    value: nn::Sequential,
    /// Log standard deviation per node kind.
    pub log_std: Tensor,
}

/// What one forward step gives.
#[derive(Debug)]
pub struct Step {
    /// Gaussian means, `[B, nu]`.
    pub mean: Tensor,
    /// Log standard deviations, `[nu]`.
    pub log_std: Tensor,
    /// State values, `[B]`.
    pub value: Tensor,
    /// New hidden state, `[B, N, H]`.
    pub hidden: Tensor,
}

impl NerveNet {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: GnnConfig) -> NerveNet {
        let h = config.hidden;
        NerveNet {
            policy: Propagator::new(p, &config),
            value_trunk: config.separate_value.then(|| Propagator::new(&(p / "value_trunk"), &config)),
            output: mlp(p / "output", &[h, h, SLOTS], config.output_gain),
            value: mlp(p / "value", &[h, h, 1], 1.0),
            log_std: p.var("log_std", &[4], nn::Init::Const(config.init_log_std)),
            config,
        }
    }

    /// A zero hidden state for `batch` copies of a graph (`[B, N, H]`, or `[B, N, 2H]` with a
    /// separate value trunk).
    pub fn zero_state(&self, g: &GraphTensors, batch: i64) -> Tensor {
        let trunks = 1 + self.value_trunk.is_some() as i64;
        Tensor::zeros([batch, g.nodes(), trunks * self.config.hidden], (Kind::Float, Device::Cpu))
    }

    /// One environment step: `propagation` propagation steps. `obs[k]` is `[B, n_k, F_k]`
    /// (normalized), `hidden` as [`NerveNet::zero_state`].
    pub fn step(&self, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        let b = hidden.size()[0];
        let hd = self.config.hidden;
        let h = self.propagate(&self.policy, g, obs, &hidden.narrow(2, 0, hd), b);
        let driving = h.index_select(1, &g.act_nodes);
        let out = self.output.forward(&driving).view([b, g.act_nodes.size()[0] * SLOTS]);
        let mean = out.index_select(1, &g.act_index);
        let (hv, carried) = match &self.value_trunk {
            Some(t) => {
                let hv = self.propagate(t, g, obs, &hidden.narrow(2, hd, hd), b);
                let both = Tensor::cat(&[&h, &hv], 2);
                (hv, both)
            }
            None => (h.shallow_clone(), h),
        };
        let value = self.value.forward(&hv.mean_dim(1, false, Kind::Float)).squeeze_dim(-1);
        let hidden = if self.config.carry { carried } else { hidden.shallow_clone() };
        Step { mean, log_std: self.log_std.index_select(0, &g.act_kind), value, hidden }
    }

    fn propagate(&self, t: &Propagator, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor, b: i64) -> Tensor {
        let x = self.inputs(t, g, obs, b);
        let mut h = hidden.shallow_clone();
        for _ in 0..self.config.propagation.max(1) {
            let agg = self.messages(t, g, &h);
            let u = Tensor::cat(&[&x, &agg], 2);
            let mut parts = Vec::new();
            let mut off = 0;
            for (ki, &n) in g.counts.iter().enumerate() {
                if n > 0 {
                    parts.push(t.gru[ki].step(&u.narrow(1, off, n), &h.narrow(1, off, n)));
                }
                off += n;
            }
            h = Tensor::cat(&parts, 1);
        }
        h
    }

    fn inputs(&self, t: &Propagator, g: &GraphTensors, obs: &[Tensor], b: i64) -> Tensor {
        let (mut os, mut attrs) = (Vec::new(), Vec::new());
        for (ki, &n) in g.counts.iter().enumerate() {
            if n == 0 {
                continue;
            }
            os.push(t.phi[ki].forward(&obs[ki]).tanh());
            attrs.push(
                t.zeta[ki].forward(&g.attrs[ki]).tanh().unsqueeze(0).expand([b, n, self.config.attr_embed], false),
            );
        }
        let o = Tensor::cat(&os, 1);
        let mut parts = vec![o.shallow_clone(), Tensor::cat(&attrs, 1)];
        if self.config.global_context {
            parts.push(o.narrow(1, 0, 1).expand([b, g.nodes(), self.config.obs_embed], false));
        }
        if self.config.neighbour_obs {
            parts.push(neighbour_mean(g, &o));
        }
        Tensor::cat(&parts, 2)
    }

    fn messages(&self, t: &Propagator, g: &GraphTensors, hidden: &Tensor) -> Tensor {
        let zeros = hidden.zeros_like();
        if !self.config.message_passing || g.src.size()[0] == 0 {
            return zeros;
        }
        neighbour_mean(g, &t.message.forward(hidden))
    }
}

/// Per node, the (mean- or sum-)aggregate of `x` (`[B, N, F]`) over its neighbours.
fn neighbour_mean(g: &GraphTensors, x: &Tensor) -> Tensor {
    let zeros = x.zeros_like();
    if g.src.size()[0] == 0 {
        return zeros;
    }
    zeros.index_add(1, &g.dst, &x.index_select(1, &g.src)) * &g.scale
}
