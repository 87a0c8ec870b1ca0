//! The policy a trainer holds: the graph hypernetwork (the default, NGE), the graph transformer
//! (and, without attention, ESS-BodyShare), the paper's NerveNet++, or the MLP baseline
//! (ESS-Sims, RGS), behind one `step`.

use super::gnn::{Aggregation, GnnConfig, GraphTensors, NerveNet, Step};
use super::hyper::{GraphHyperNet, HyperConfig};
use super::mlp::{MlpConfig, MlpNet};
use super::transformer::{GraphTransformer, TransformerConfig};
use serde::{Deserialize, Serialize};
use tch::{Tensor, nn};

/// Which network, with its sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum NetConfig {
    /// The graph hypernetwork (shapes independent of the graph).
    Hyper(HyperConfig),
    /// The graph transformer (shapes independent of the graph).
    Transformer(TransformerConfig),
    /// NerveNet++ (shapes independent of the graph).
    Gnn(GnnConfig),
    /// The flat MLP (shapes fixed by one graph).
    Mlp(MlpConfig),
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig::Hyper(HyperConfig::default())
    }
}

/// A network built from a [`NetConfig`].
#[derive(Debug)]
pub enum Net {
    /// The graph hypernetwork.
    Hyper(GraphHyperNet),
    /// The graph transformer.
    Transformer(GraphTransformer),
    /// NerveNet++.
    Gnn(NerveNet),
    /// The MLP baseline.
    Mlp(MlpNet),
}

impl Net {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: NetConfig) -> Net {
        match config {
            NetConfig::Hyper(c) => Net::Hyper(GraphHyperNet::new(p, c)),
            NetConfig::Transformer(c) => Net::Transformer(GraphTransformer::new(p, c)),
            NetConfig::Gnn(c) => Net::Gnn(NerveNet::new(p, c)),
            NetConfig::Mlp(c) => Net::Mlp(MlpNet::new(p, c)),
        }
    }

    /// Sets the number format of the matrix products. Only the graph hypernetwork (the default
    /// network) has a bf16 path; the others stay fp32.
    pub fn set_precision(&mut self, p: super::Precision) {
        if let Net::Hyper(n) = self {
            n.precision = p;
        }
    }

    /// Its configuration.
    pub fn config(&self) -> NetConfig {
        match self {
            Net::Hyper(n) => NetConfig::Hyper(n.config.clone()),
            Net::Transformer(n) => NetConfig::Transformer(n.config.clone()),
            Net::Gnn(n) => NetConfig::Gnn(n.config.clone()),
            Net::Mlp(n) => NetConfig::Mlp(n.config.clone()),
        }
    }

    /// How its graph tensors aggregate messages.
    pub fn aggregation(&self) -> Aggregation {
        match self {
            Net::Gnn(n) => n.config.aggregation,
            Net::Hyper(_) | Net::Transformer(_) | Net::Mlp(_) => Aggregation::Mean,
        }
    }

    /// Whether it carries a recurrent state between steps (then PPO replays chunks of Γ steps).
    pub fn recurrent(&self) -> bool {
        matches!(self, Net::Gnn(n) if n.config.carry)
    }

    /// Whether it can run a graph (a graph network runs any; an MLP only its own shape).
    pub fn fits(&self, g: &GraphTensors) -> bool {
        match self {
            Net::Hyper(_) | Net::Transformer(_) | Net::Gnn(_) => true,
            Net::Mlp(n) => n.fits(g),
        }
    }

    /// A zero recurrent state for `batch` copies of a graph.
    pub fn zero_state(&self, g: &GraphTensors, batch: i64) -> Tensor {
        match self {
            Net::Hyper(n) => n.zero_state(batch),
            Net::Transformer(n) => n.zero_state(batch),
            Net::Gnn(n) => n.zero_state(g, batch),
            Net::Mlp(n) => n.zero_state(batch),
        }
    }

    /// What the network precomputes for a graph with its current weights (the hypernetwork's
    /// generated weights); valid until the weights change.
    pub fn plan(&self, g: &GraphTensors) -> Plan {
        match self {
            Net::Hyper(n) => Plan::Hyper(n.generate(g)),
            _ => Plan::None,
        }
    }

    /// One step for a batch with a plan made by [`Net::plan`] for the same graph and weights.
    pub fn step_planned(&self, plan: &Plan, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        match (self, plan) {
            (Net::Hyper(n), Plan::Hyper(w)) => n.step_with(w, obs, hidden),
            _ => self.step(g, obs, hidden),
        }
    }

    /// The policy for one graph as a plain MLP, for running it outside nge: layers of
    /// `(weight [in, out], bias [out])` with tanh between them and the log-std per actuator; its
    /// input is every node's features in node order. `None` for the networks
    /// that are no MLP for a fixed graph (transformer, nervenet).
    pub fn as_mlp(&self, vs: &tch::nn::VarStore, g: &GraphTensors) -> Option<PlainMlp> {
        match self {
            Net::Hyper(n) => {
                let (layers, log_std) = n.as_mlp(g);
                Some(PlainMlp { layers, log_std })
            }
            Net::Mlp(n) => {
                let (layers, log_std) = n.as_mlp(vs);
                Some(PlainMlp { layers, log_std })
            }
            _ => None,
        }
    }

    /// One step for a batch.
    pub fn step(&self, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        match self {
            Net::Hyper(n) => n.step(g, obs, hidden),
            Net::Transformer(n) => n.step(g, obs, hidden),
            Net::Gnn(n) => n.step(g, obs, hidden),
            Net::Mlp(n) => n.step(obs, hidden),
        }
    }
}

/// A policy for one fixed graph as a plain MLP (see [`Net::as_mlp`]).
#[derive(Debug)]
pub struct PlainMlp {
    /// `(weight [in, out], bias [out])` per layer, tanh between them.
    pub layers: Vec<(Tensor, Tensor)>,
    /// Log standard deviation per actuator.
    pub log_std: Tensor,
}

/// Work a network does once per graph and weights rather than once per step.
#[derive(Debug)]
pub enum Plan {
    /// Nothing to precompute.
    None,
    /// The hypernetwork's generated weights.
    Hyper(super::hyper::Generation),
}

/// The networks a run can pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// The graph hypernetwork: an MLP whose per-node weights are generated from the nodes'
    /// attributes (shared across topologies; the default).
    Hyper,
    /// The graph transformer (shared across topologies).
    Transformer,
    /// The paper's NerveNet++ (shared across topologies).
    #[value(alias = "gnn")]
    #[serde(alias = "gnn")]
    Nervenet,
    /// The graph transformer without attention between nodes (ESS-BodyShare).
    Bodyshare,
    /// A 3-layer MLP on the flat observation (ESS-Sims, RGS).
    Mlp,
}

impl NetKind {
    /// The network's configuration for a graph.
    pub fn config(self, g: &GraphTensors) -> NetConfig {
        match self {
            NetKind::Hyper => NetConfig::Hyper(HyperConfig::default()),
            NetKind::Transformer => NetConfig::Transformer(TransformerConfig::default()),
            NetKind::Nervenet => NetConfig::Gnn(GnnConfig::default()),
            NetKind::Bodyshare => {
                NetConfig::Transformer(TransformerConfig { attention: false, ..TransformerConfig::default() })
            }
            NetKind::Mlp => NetConfig::Mlp(MlpConfig::for_graph(g)),
        }
    }
}
