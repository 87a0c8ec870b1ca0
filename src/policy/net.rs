//! The policy a trainer holds: the NerveNet++ graph network (NGE, ESS-BodyShare) or the MLP
//! baseline (ESS-Sims, RGS), behind one `step`.

use super::gnn::{Aggregation, GnnConfig, GraphTensors, NerveNet, Step};
use super::mlp::{MlpConfig, MlpNet};
use serde::{Deserialize, Serialize};
use tch::{Tensor, nn};

/// Which network, with its sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum NetConfig {
    /// The graph network (shapes independent of the graph).
    Gnn(GnnConfig),
    /// The flat MLP (shapes fixed by one graph).
    Mlp(MlpConfig),
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig::Gnn(GnnConfig::default())
    }
}

/// A network built from a [`NetConfig`].
#[derive(Debug)]
pub enum Net {
    /// NerveNet++.
    Gnn(NerveNet),
    /// The MLP baseline.
    Mlp(MlpNet),
}

impl Net {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: NetConfig) -> Net {
        match config {
            NetConfig::Gnn(c) => Net::Gnn(NerveNet::new(p, c)),
            NetConfig::Mlp(c) => Net::Mlp(MlpNet::new(p, c)),
        }
    }

    /// Its configuration.
    pub fn config(&self) -> NetConfig {
        match self {
            Net::Gnn(n) => NetConfig::Gnn(n.config.clone()),
            Net::Mlp(n) => NetConfig::Mlp(n.config.clone()),
        }
    }

    /// How its graph tensors aggregate messages.
    pub fn aggregation(&self) -> Aggregation {
        match self {
            Net::Gnn(n) => n.config.aggregation,
            Net::Mlp(_) => Aggregation::Mean,
        }
    }

    /// Whether it can run a graph (a GNN runs any; an MLP only its own shape).
    pub fn fits(&self, g: &GraphTensors) -> bool {
        match self {
            Net::Gnn(_) => true,
            Net::Mlp(n) => n.fits(g),
        }
    }

    /// A zero recurrent state for `batch` copies of a graph.
    pub fn zero_state(&self, g: &GraphTensors, batch: i64) -> Tensor {
        match self {
            Net::Gnn(n) => n.zero_state(g, batch),
            Net::Mlp(n) => n.zero_state(batch),
        }
    }

    /// One step for a batch.
    pub fn step(&self, g: &GraphTensors, obs: &[Tensor], hidden: &Tensor) -> Step {
        match self {
            Net::Gnn(n) => n.step(g, obs, hidden),
            Net::Mlp(n) => n.step(obs, hidden),
        }
    }
}

/// The networks a run can pick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// NerveNet++ (shared across topologies).
    Gnn,
    /// NerveNet++ without message passing (ESS-BodyShare).
    Bodyshare,
    /// A 3-layer MLP on the flat observation (ESS-Sims, RGS).
    Mlp,
}

impl NetKind {
    /// The network's configuration for a graph.
    pub fn config(self, g: &GraphTensors) -> NetConfig {
        match self {
            NetKind::Gnn => NetConfig::default(),
            NetKind::Bodyshare => NetConfig::Gnn(GnnConfig { message_passing: false, ..GnnConfig::default() }),
            NetKind::Mlp => NetConfig::Mlp(MlpConfig::for_graph(g)),
        }
    }
}
