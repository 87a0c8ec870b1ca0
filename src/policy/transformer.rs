//! The default policy: a transformer over the robot's graph nodes. Every node (root, bodies,
//! joints, tendons) is one token, embedded from its normalized observation and its attributes
//! A(u) by a linear map per node kind; pre-norm self-attention blocks let every node read every
//! other node in each environment step, with a learned attention bias per head and hop distance
//! along the body graph (so the graph's structure, not a node's index, tells who is near whom);
//! a linear head per actuated node gives the Gaussian means, and a log-std per actuator comes from
//! its node's attributes. The value function is a second transformer trunk of the same shape with
//! a mean readout, so children inherit it too. No weight shape depends on the graph: one set of
//! weights runs every topology of a task (policy sharing). Feed-forward: no state is carried
//! between steps, so PPO trains on independent samples.

use super::gnn::{GraphTensors, KINDS, SLOTS, Step, attr_features};
use crate::sim::obs;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// Sizes of the transformer.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransformerConfig {
    /// Token width.
    pub width: i64,
    /// Attention blocks of the policy trunk.
    pub layers: i64,
    /// Attention heads.
    pub heads: i64,
    /// Hidden width of each block's feed-forward part.
    pub ff: i64,
    /// Hop distances beyond this share one attention bias.
    pub max_distance: i64,
    /// Whether nodes attend to each other (off: each node sees only itself, the ESS-BodyShare
    /// baseline).
    pub attention: bool,
    /// Attention blocks of the value trunk (0: the value reads the policy trunk).
    pub value_layers: i64,
    /// Initial log standard deviation of the actions.
    pub init_log_std: f64,
}

impl Default for TransformerConfig {
    fn default() -> Self {
        TransformerConfig {
            width: 64,
            layers: 2,
            heads: 2,
            ff: 128,
            max_distance: 8,
            attention: true,
            value_layers: 2,
            init_log_std: -0.5,
        }
    }
}

/// A pre-norm transformer block: `x + attn(ln(x))`, then `x + ff(ln(x))`.
#[derive(Debug)]
struct Block {
    ln1: nn::LayerNorm,
    qkv: nn::Linear,
    out: nn::Linear,
    ln2: nn::LayerNorm,
    ff1: nn::Linear,
    ff2: nn::Linear,
    heads: i64,
}

impl Block {
    fn new(p: nn::Path, c: &TransformerConfig) -> Block {
        let d = c.width;
        let ln = |q| nn::layer_norm(q, vec![d], Default::default());
        let lin = |q, i, o| nn::linear(q, i, o, Default::default());
        Block {
            ln1: ln(&p / "ln1"),
            qkv: lin(&p / "qkv", d, 3 * d),
            out: lin(&p / "out", d, d),
            ln2: ln(&p / "ln2"),
            ff1: lin(&p / "ff1", d, c.ff),
            ff2: lin(&p / "ff2", c.ff, d),
            heads: c.heads,
        }
    }

    /// `x` `[B, N, d]`; `bias` `[heads, N, N]` added to the attention logits.
    fn forward(&self, x: &Tensor, bias: &Tensor) -> Tensor {
        let (b, n, d) = x.size3().expect("tokens are [B, N, d]");
        let dh = d / self.heads;
        let qkv = self.qkv.forward(&self.ln1.forward(x)).view([b, n, 3, self.heads, dh]).permute([2, 0, 3, 1, 4]);
        let (q, k, v) = (qkv.get(0), qkv.get(1), qkv.get(2));
        let logits = q.matmul(&k.transpose(-2, -1)) * (1.0 / (dh as f64).sqrt()) + bias;
        let att = logits.softmax(-1, Kind::Float).matmul(&v).permute([0, 2, 1, 3]).reshape([b, n, d]);
        let x = x + self.out.forward(&att);
        let h = self.ff2.forward(&self.ff1.forward(&self.ln2.forward(&x)).gelu("none"));
        x + h
    }
}

/// A stack of blocks with per-kind token embeddings and a final layer norm.
#[derive(Debug)]
pub(crate) struct Trunk {
    embed: Vec<nn::Linear>,
    blocks: Vec<Block>,
    ln: nn::LayerNorm,
    distance_bias: Tensor,
    max_distance: i64,
    attention: bool,
}

impl Trunk {
    /// A trunk whose tokens of kind `k` are embedded from `inputs(k)` features.
    pub(crate) fn new(
        p: nn::Path,
        c: &TransformerConfig,
        layers: i64,
        inputs: impl Fn(crate::mjcf::graph::NodeKind) -> i64,
    ) -> Trunk {
        let name = |k: crate::mjcf::graph::NodeKind| format!("{k:?}").to_lowercase();
        let embed =
            KINDS.iter().map(|&k| nn::linear(&p / "embed" / name(k), inputs(k), c.width, Default::default())).collect();
        Trunk {
            embed,
            blocks: (0..layers).map(|i| Block::new(&p / format!("block{i}"), c)).collect(),
            ln: nn::layer_norm(&p / "ln", vec![c.width], Default::default()),
            distance_bias: p.var("distance_bias", &[c.max_distance + 2, c.heads], nn::Init::Const(0.0)),
            max_distance: c.max_distance,
            attention: c.attention,
        }
    }

    /// Tokens `[B, N, d]` from per-kind inputs `[B, n_k, X_k]`, in network node order.
    fn tokens(&self, g: &GraphTensors, inputs: &[Tensor]) -> Tensor {
        let xs: Vec<Tensor> =
            (0..KINDS.len()).filter(|&ki| g.counts[ki] > 0).map(|ki| self.embed[ki].forward(&inputs[ki])).collect();
        Tensor::cat(&xs, 1)
    }

    /// `[heads, N, N]` attention bias from the graph's hop distances (without attention: 0 on
    /// the diagonal, a large negative number elsewhere, so each node reads only itself).
    fn bias(&self, g: &GraphTensors) -> Tensor {
        let n = g.nodes();
        if !self.attention {
            let eye = Tensor::eye(n, (Kind::Float, Device::Cpu));
            return ((eye - 1.0) * 1e9).unsqueeze(0);
        }
        let heads = self.distance_bias.size()[1];
        let d = g.distance.clamp_max(self.max_distance + 1).view([-1]);
        self.distance_bias.index_select(0, &d).view([n, n, heads]).permute([2, 0, 1])
    }

    /// Node states `[B, N, d]` from per-kind inputs `[B, n_k, X_k]`.
    pub(crate) fn forward(&self, g: &GraphTensors, inputs: &[Tensor]) -> Tensor {
        let bias = self.bias(g);
        let mut x = self.tokens(g, inputs);
        for blk in &self.blocks {
            x = blk.forward(&x, &bias);
        }
        self.ln.forward(&x)
    }
}

/// The network. Its parameters depend on the config only, never on a graph.
#[derive(Debug)]
pub struct GraphTransformer {
    /// Sizes.
    pub config: TransformerConfig,
    policy: Trunk,
    value_trunk: Option<Trunk>,
    mean_head: nn::Linear,
    value_head: nn::Sequential,
    log_std: Vec<nn::Linear>,
}

impl GraphTransformer {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: TransformerConfig) -> GraphTransformer {
        let d = config.width;
        let small = nn::LinearConfig { ws_init: nn::Init::Orthogonal { gain: 0.01 }, ..Default::default() };
        let log_std = KINDS
            .iter()
            .map(|&k| {
                let c = nn::LinearConfig {
                    ws_init: nn::Init::Const(0.0),
                    bs_init: Some(nn::Init::Const(config.init_log_std)),
                    bias: true,
                };
                nn::linear(p / "log_std" / format!("{k:?}").to_lowercase(), attr_features(k), SLOTS, c)
            })
            .collect();
        let inputs = |k| obs::features(k) as i64 + attr_features(k);
        let value_trunk =
            (config.value_layers > 0).then(|| Trunk::new(p / "value_trunk", &config, config.value_layers, inputs));
        GraphTransformer {
            policy: Trunk::new(p / "policy", &config, config.layers, inputs),
            value_trunk,
            mean_head: nn::linear(p / "mean", d, SLOTS, small),
            value_head: super::gnn::mlp(p / "value", &[d, d, 1], 1.0),
            log_std,
            config,
        }
    }

    /// A placeholder state `[B, 1, 1]` (nothing is carried between steps).
    pub fn zero_state(&self, batch: i64) -> Tensor {
        Tensor::zeros([batch, 1, 1], (Kind::Float, Device::Cpu))
    }

    /// One step for a batch; `hidden` is passed through.
    pub fn step(&self, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        let b = obs[0].size()[0];
        let inputs: Vec<Tensor> = (0..KINDS.len())
            .map(|ki| {
                let a = g.attrs[ki].unsqueeze(0).expand([b, g.counts[ki], attr_features(KINDS[ki])], false);
                Tensor::cat(&[&obs[ki], &a], 2)
            })
            .collect();
        let x = self.policy.forward(g, &inputs);
        let driving = x.index_select(1, &g.act_nodes);
        let out = self.mean_head.forward(&driving).view([b, g.act_nodes.size()[0] * SLOTS]);
        let mean = out.index_select(1, &g.act_index);
        let v = match &self.value_trunk {
            Some(t) => t.forward(g, &inputs),
            None => x,
        };
        let value = self.value_head.forward(&v.mean_dim(1, false, Kind::Float)).squeeze_dim(-1);
        Step { mean, log_std: self.log_std(g), value, hidden: hidden.shallow_clone() }
    }

    /// Per actuator log-std `[nu]`, from its node's attributes.
    fn log_std(&self, g: &GraphTensors) -> Tensor {
        let per_kind: Vec<Tensor> = g
            .counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(ki, _)| self.log_std[ki].forward(&g.attrs[ki]))
            .collect();
        let all = Tensor::cat(&per_kind, 0);
        all.index_select(0, &g.act_nodes).view([-1]).index_select(0, &g.act_index)
    }
}
