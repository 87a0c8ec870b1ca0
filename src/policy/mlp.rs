//! The MLP baseline of the paper's section 4 (ESS-Sims, RGS): a 3-layer tanh MLP on the flat
//! observation (all node features concatenated in network order) for the Gaussian mean, a second
//! one for the value, and a log-std per actuator. Its shapes depend on the graph, so it is never
//! shared between species of different topology.

use super::gnn::{GraphTensors, Step, mlp};
use crate::sim::obs;
use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// Sizes of an MLP policy: fixed by one graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Hidden width of both layers.
    pub hidden: i64,
    /// Flat observation width.
    pub inputs: i64,
    /// Actuators.
    pub actuators: i64,
    /// Initial log standard deviation of the actions.
    #[serde(default = "init_log_std")]
    pub init_log_std: f64,
}

fn init_log_std() -> f64 {
    -0.5
}

impl MlpConfig {
    /// The sizes for a graph (hidden width 64, as the reference's).
    pub fn for_graph(g: &GraphTensors) -> MlpConfig {
        let inputs = super::gnn::KINDS.iter().zip(g.counts).map(|(&k, n)| n * obs::features(k) as i64).sum();
        MlpConfig { hidden: 64, inputs, actuators: g.actuators(), init_log_std: init_log_std() }
    }
}

/// The network.
#[derive(Debug)]
pub struct MlpNet {
    /// Sizes.
    pub config: MlpConfig,
    policy: nn::Sequential,
    value: nn::Sequential,
    log_std: Tensor,
}

impl MlpNet {
    /// Builds the network under `p`.
    pub fn new(p: &nn::Path, config: MlpConfig) -> MlpNet {
        let (i, h) = (config.inputs, config.hidden);
        MlpNet {
            policy: mlp(p / "policy", &[i, h, h, config.actuators], 0.01),
            value: mlp(p / "value", &[i, h, h, 1], 1.0),
            log_std: p.var("log_std", &[config.actuators], nn::Init::Const(config.init_log_std)),
            config,
        }
    }

    /// Whether the network fits a graph's observation and actuators.
    pub fn fits(&self, g: &GraphTensors) -> bool {
        let own = MlpConfig::for_graph(g);
        own.inputs == self.config.inputs && own.actuators == self.config.actuators
    }

    /// The policy as `(weight [in, out], bias [out])` per layer (tanh after all but the last) and
    /// the log-std per actuator; its input is the flat normalized observation.
    pub fn as_mlp(&self, vs: &nn::VarStore) -> (Vec<(Tensor, Tensor)>, Tensor) {
        let vars = vs.variables();
        let layers = (0..3)
            .filter_map(|i| {
                let w = vars.get(&format!("policy.l{i}.weight"))?;
                let b = vars.get(&format!("policy.l{i}.bias"))?;
                Some((w.transpose(0, 1).copy(), b.copy()))
            })
            .collect();
        (layers, self.log_std.copy())
    }

    /// A placeholder state `[B, 1, 1]` (the MLP has none).
    pub fn zero_state(&self, batch: i64) -> Tensor {
        Tensor::zeros([batch, 1, 1], (Kind::Float, Device::Cpu))
    }

    /// One step; `hidden` is passed through.
    pub fn step(&self, obs: &[Tensor], hidden: &Tensor) -> Step {
        let flat: Vec<Tensor> = obs.iter().map(|o| o.flatten(1, -1)).collect();
        let x = Tensor::cat(&flat, 1);
        Step {
            mean: self.policy.forward(&x),
            log_std: self.log_std.shallow_clone(),
            value: self.value.forward(&x).squeeze_dim(-1),
            hidden: hidden.shallow_clone(),
        }
    }
}
