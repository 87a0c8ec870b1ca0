//! The graph hypernetwork policy (the default network): an MLP on the robot's flat observation
//! whose input and output weights are generated, node by node, from the robot's graph. Each node
//! gets a context vector c_u: random Fourier features `sin(W A(u) + b)` of its attributes (so
//! that nodes whose attributes differ a little still get clearly different contexts), optionally
//! refined by a transformer over the body graph with a learned attention bias per hop distance.
//! Linear maps per node kind turn c_u into that node's block of the first layer's weights (one
//! row per observation feature, plus a bias row) and, for the nodes that drive actuators, into
//! the output layer's weights, bias and log-std. The hidden layer in between is ordinary and
//! shared. So per sample the network costs what an MLP costs, every node's weights differ as an
//! MLP's do, and no weight shape depends on the graph: a parent's weights generate a child's
//! network of any topology (policy sharing). The value function is a second generated MLP, from
//! contexts of its own. The generators are scaled so that one Adam step moves a generated weight
//! about as much as it moves an MLP's (else the KL-adaptive learning rate falls tenfold).

use super::gnn::{GraphTensors, KINDS, SLOTS, Step, attr_features};
use super::precision::Precision;
use super::transformer::{TransformerConfig, Trunk};
use crate::mjcf::graph::NodeKind;
use crate::sim::obs;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// Sizes of the graph hypernetwork.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HyperConfig {
    /// Width of the node contexts.
    pub context_width: i64,
    /// Attention blocks of the context transformer (0: each node's context is its own
    /// attributes' embedding).
    pub context_layers: i64,
    /// Attention heads of the context transformer.
    pub heads: i64,
    /// Hop distances beyond this share one attention bias.
    pub max_distance: i64,
    /// Width of the generated MLP's hidden layers.
    pub hidden: i64,
    /// Initial log standard deviation of the actions.
    pub init_log_std: f64,
    /// Scale of the random Fourier features the node attributes are embedded with
    /// (`sin(W a + b)`, W's entries drawn with this standard deviation; 0: a tanh-linear
    /// embedding). Nodes whose attributes differ a little get clearly different contexts, so
    /// their generated weights can differ as an MLP's do.
    #[serde(default)]
    pub fourier: f64,
    /// Whether the value's weights come from contexts of their own (an embedding and context
    /// transformer of the value's), so that value gradients never move the policy's contexts.
    #[serde(default)]
    pub separate_value: bool,
}

impl Default for HyperConfig {
    fn default() -> Self {
        HyperConfig {
            context_width: 64,
            context_layers: 0,
            heads: 2,
            max_distance: 8,
            hidden: 64,
            init_log_std: -0.5,
            fourier: 3.0,
            separate_value: true,
        }
    }
}

/// One generated MLP (policy or value): first-layer generators per node kind and the shared
/// hidden layer.
#[derive(Debug)]
struct Generated {
    first: Vec<nn::Linear>,
    hidden: nn::Linear,
    width: i64,
}

impl Generated {
    fn new(p: nn::Path, c: &HyperConfig) -> Generated {
        let h = c.hidden;
        // The generators' parameters have unit variance and their output is scaled by
        // 1/sqrt(context width) in `first_layer`: generated entries start with unit
        // variance, and one Adam step moves them about as much as it moves an MLP's weight.
        let init = nn::LinearConfig { ws_init: nn::Init::Randn { mean: 0.0, stdev: 1.0 }, ..Default::default() };
        let first = KINDS
            .iter()
            .map(|&k| nn::linear(&p / "first" / name(k), c.context_width, (obs::features(k) as i64 + 1) * h, init))
            .collect();
        let hidden = nn::linear(
            &p / "hidden",
            h,
            h,
            nn::LinearConfig { ws_init: nn::Init::Orthogonal { gain: 1.0 }, ..Default::default() },
        );
        Generated { first, hidden, width: h }
    }

    /// The first layer for a graph's contexts `[N, d]`: weights `[Σ_k n_k F_k, hidden]` for the
    /// nodes' features and a bias `[hidden]`. Each node generates a weight row per feature and one
    /// bias row; the bias rows multiply a constant 1, so they are summed here once rather than fed
    /// a column of ones every step. Each kind's generator runs on its nodes' contexts; the weight
    /// and bias rows are then gathered from the stack of their outputs by precomputed indices
    /// (two operations, not a narrow, reshape and select per kind).
    fn first_layer(&self, g: &GraphTensors, ctx: &Tensor) -> (Tensor, Tensor) {
        let per_kind = ctx.split_with_sizes(g.counts.as_slice(), 0);
        let blocks: Vec<Tensor> = (0..KINDS.len())
            .filter(|&ki| g.counts[ki] > 0)
            .map(|ki| self.first[ki].forward(&per_kind[ki]).view([-1, self.width]))
            .collect();
        let all = Tensor::cat(&blocks, 0);
        let scale = 1.0 / ((ctx.size()[1] as f64).sqrt() * (all.size()[0] as f64).sqrt());
        let bias = all.index_select(0, &g.bias_rows).sum_dim_intlist(0, false, Kind::Float);
        (all.index_select(0, &g.feature_rows) * scale, bias * scale)
    }

    /// The last hidden layer's output `[B, hidden]` for flat features `[B, D]`.
    fn forward(&self, x: &Tensor, (w, b): &(Tensor, Tensor), p: Precision) -> Tensor {
        p.linear(&(p.matmul(x, w) + b).tanh(), &self.hidden).tanh()
    }
}

fn name(k: NodeKind) -> String {
    format!("{k:?}").to_lowercase()
}

/// Node contexts: a per-kind embedding of A(u), then the context transformer.
#[derive(Debug)]
struct Contexts {
    embed: Vec<nn::Linear>,
    trunk: Option<Trunk>,
    fourier: bool,
}

impl Contexts {
    fn new(p: nn::Path, config: &HyperConfig) -> Contexts {
        let d = config.context_width;
        let tc = TransformerConfig {
            width: d,
            layers: config.context_layers,
            heads: config.heads,
            ff: 2 * d,
            max_distance: config.max_distance,
            attention: true,
            value_layers: 0,
            init_log_std: config.init_log_std,
        };
        let lc = if config.fourier > 0.0 {
            let pi = std::f64::consts::PI;
            nn::LinearConfig {
                ws_init: nn::Init::Randn { mean: 0.0, stdev: config.fourier },
                bs_init: Some(nn::Init::Uniform { lo: -pi, up: pi }),
                bias: true,
            }
        } else {
            Default::default()
        };
        let embed = KINDS.iter().map(|&k| nn::linear(&p / "embed" / name(k), attr_features(k), d, lc));
        let trunk = (config.context_layers > 0).then(|| Trunk::new(&p / "context", &tc, config.context_layers, |_| d));
        Contexts { embed: embed.collect(), trunk, fourier: config.fourier > 0.0 }
    }

    /// The node contexts of a graph, `[N, d]` in network node order. The kinds' embeddings are
    /// one product: the attribute block against their weights and biases side by side.
    fn of(&self, g: &GraphTensors) -> Tensor {
        let mut parts: Vec<&Tensor> = self.embed.iter().map(|l| &l.ws).collect();
        let biases: Vec<Tensor> = self.embed.iter().filter_map(|l| l.bs.as_ref()).map(|b| b.unsqueeze(1)).collect();
        parts.extend(biases.iter());
        let x = g.attr_block.matmul(&Tensor::cat(&parts, 1).transpose(0, 1));
        let tokens = if self.fourier { x.sin() } else { x.tanh() };
        match &self.trunk {
            Some(t) => {
                let per_kind: Vec<Tensor> =
                    tokens.split_with_sizes(g.counts.as_slice(), 0).iter().map(|t| t.unsqueeze(0)).collect();
                t.forward(g, &per_kind).squeeze_dim(0)
            }
            None => tokens,
        }
    }
}

/// The network. Its parameters depend on the config only, never on a graph.
#[derive(Debug)]
pub struct GraphHyperNet {
    /// Sizes.
    pub config: HyperConfig,
    context: Contexts,
    value_context: Option<Contexts>,
    policy: Generated,
    value: Generated,
    value_out: nn::Linear,
    /// Per node: output weights and bias of each of its slots.
    out: nn::Linear,
    /// Per node: the log-std of each of its slots, relative to the initial one.
    out_std: nn::Linear,
    /// The number format of the generated MLPs' products (not a parameter: set per run).
    pub precision: Precision,
}

/// What a graph's contexts generate: the weights of its MLPs. Computed once per graph and
/// parameter version, then used for any batch.
#[derive(Debug)]
pub struct Generation {
    /// The policy's first layer: weights `[features, hidden]` and bias `[hidden]`.
    policy_first: (Tensor, Tensor),
    /// The value's first layer.
    value_first: (Tensor, Tensor),
    /// `[hidden, nu]`.
    out_w: Tensor,
    /// `[nu]`.
    out_b: Tensor,
    log_std: Tensor,
}

impl GraphHyperNet {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: HyperConfig) -> GraphHyperNet {
        let d = config.context_width;
        let h = config.hidden;
        // Output weights small at init (the MLP's last layer has gain 0.01), log-std a constant.
        // Both are scaled by 1/width: one Adam step moves a generated output weight or log-std
        // about as much as it moves one of the MLP's.
        let dd = d as f64;
        let randn = |stdev| nn::LinearConfig { ws_init: nn::Init::Randn { mean: 0.0, stdev }, ..Default::default() };
        let zero = nn::LinearConfig { ws_init: nn::Init::Const(0.0), bs_init: Some(nn::Init::Const(0.0)), bias: true };
        let out = nn::linear(p / "out", d, SLOTS * (h + 1), randn(0.01 * dd.sqrt()));
        let out_std = nn::linear(p / "out_std", d, SLOTS, zero);
        GraphHyperNet {
            // The policy's contexts live at the top level of the checkpoint ("embed", "context").
            context: Contexts::new(p.clone(), &config),
            value_context: config.separate_value.then(|| Contexts::new(p / "value_context", &config)),
            policy: Generated::new(p / "policy", &config),
            value: Generated::new(p / "value", &config),
            value_out: nn::linear(p / "value_out", h, 1, Default::default()),
            out,
            out_std,
            config,
            precision: Precision::Fp32,
        }
    }

    /// The policy's node contexts of a graph, `[N, d]` in network node order.
    pub fn contexts(&self, g: &GraphTensors) -> Tensor {
        self.context.of(g)
    }

    /// The weights a graph's contexts generate.
    pub fn generate(&self, g: &GraphTensors) -> Generation {
        let all = self.context.of(g);
        let h = self.config.hidden;
        let driving = all.index_select(0, &g.act_nodes);
        let width = self.config.context_width as f64;
        let per = (self.out.forward(&driving) / width).view([-1, h + 1]).index_select(0, &g.act_index);
        let log_std = (self.out_std.forward(&driving) / width).view([-1]).index_select(0, &g.act_index)
            + self.config.init_log_std;
        Generation {
            policy_first: self.policy.first_layer(g, &all),
            value_first: match &self.value_context {
                Some(c) => self.value.first_layer(g, &c.of(g)),
                None => self.value.first_layer(g, &all),
            },
            out_w: per.narrow(1, 0, h).transpose(0, 1),
            out_b: per.select(1, h),
            log_std,
        }
    }

    /// The policy this network is for one graph, as a plain MLP: `(weight [in, out], bias [out])`
    /// per layer (tanh after all but the last) and the log-std per actuator. Its input is, per
    /// node in network order, the node's normalized features.
    pub fn as_mlp(&self, g: &GraphTensors) -> (Vec<(Tensor, Tensor)>, Tensor) {
        tch::no_grad(|| {
            let w = self.generate(g);
            let h = self.config.hidden;
            let hidden = (
                self.policy.hidden.ws.transpose(0, 1).copy(),
                self.policy
                    .hidden
                    .bs
                    .as_ref()
                    .map_or_else(|| Tensor::zeros([h], (Kind::Float, Device::Cpu)), Tensor::copy),
            );
            let (first_w, first_b) = w.policy_first;
            (vec![(first_w, first_b), hidden, (w.out_w.contiguous(), w.out_b)], w.log_std)
        })
    }

    /// A placeholder state `[B, 1, 1]` (nothing is carried between steps).
    pub fn zero_state(&self, batch: i64) -> Tensor {
        Tensor::zeros([batch, 1, 1], (Kind::Float, Device::Cpu))
    }

    /// One step for a batch with generated weights; `hidden` is passed through.
    pub fn step_with(&self, w: &Generation, obs: &[Tensor], hidden: &Tensor) -> Step {
        let b = obs[0].size()[0];
        let flat: Vec<Tensor> = obs.iter().filter(|o| o.numel() > 0).map(|o| o.view([b, -1])).collect();
        let x = Tensor::cat(&flat, 1);
        let p = self.precision;
        let hp = self.policy.forward(&x, &w.policy_first, p);
        let mean = p.matmul(&hp, &w.out_w) + &w.out_b;
        let hv = self.value.forward(&x, &w.value_first, p);
        let value = p.linear(&hv, &self.value_out).squeeze_dim(-1);
        Step { mean, log_std: w.log_std.shallow_clone(), value, hidden: hidden.shallow_clone() }
    }

    /// One step for a batch; `hidden` is passed through.
    pub fn step(&self, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        self.step_with(&self.generate(g), obs, hidden)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mjcf::Document;
    use crate::sim::{Species, TaskConfig};

    /// The contexts by one embedding per kind: the definition the batched product must match.
    fn contexts_per_kind(c: &Contexts, g: &GraphTensors) -> Tensor {
        let tokens: Vec<Tensor> = (0..KINDS.len()).map(|ki| c.embed[ki].forward(&g.attrs[ki]).sin()).collect();
        Tensor::cat(&tokens, 0)
    }

    /// The first layer by one generator per kind.
    fn first_layer_per_kind(net: &Generated, g: &GraphTensors, ctx: &Tensor) -> (Tensor, Tensor) {
        let ctx = ctx.split_with_sizes(g.counts.as_slice(), 0);
        let (mut w, mut b, mut rows) = (Vec::new(), Vec::new(), 0);
        for (ki, &k) in KINDS.iter().enumerate().filter(|(ki, _)| g.counts[*ki] > 0) {
            let f = obs::features(k) as i64;
            let block = net.first[ki].forward(&ctx[ki]).view([g.counts[ki], f + 1, net.width]);
            rows += g.counts[ki] * (f + 1);
            w.push(block.narrow(1, 0, f).reshape([-1, net.width]));
            b.push(block.select(1, f));
        }
        let scale = 1.0 / ((ctx[0].size()[1] as f64).sqrt() * (rows as f64).sqrt());
        (Tensor::cat(&w, 0) * scale, Tensor::cat(&b, 0).sum_dim_intlist(0, false, Kind::Float) * scale)
    }

    fn close(a: &Tensor, b: &Tensor) -> bool {
        a.size() == b.size() && f64::try_from((a - b).abs().max()).unwrap() < 1e-5
    }

    #[test]
    fn batched_generation_matches_one_generator_per_kind() {
        for (robot, task) in [("cheetah", "cheetah"), ("walker", "walker"), ("fish", "fish")] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(format!("{robot}.xml"));
            let s = Species::new(&Document::load(&path).unwrap(), &TaskConfig::named(task, None).unwrap()).unwrap();
            let g = GraphTensors::new(&s.graph, super::super::gnn::Aggregation::Mean);
            let vs = nn::VarStore::new(Device::Cpu);
            let net = GraphHyperNet::new(&vs.root(), HyperConfig::default());
            let ctx = net.context.of(&g);
            assert!(close(&ctx, &contexts_per_kind(&net.context, &g)), "{robot}: contexts");
            let (w, b) = net.policy.first_layer(&g, &ctx);
            let (w0, b0) = first_layer_per_kind(&net.policy, &g, &ctx);
            assert!(close(&w, &w0) && close(&b, &b0), "{robot}: first layer");
        }
    }
}
