//! GM-UC (the paper's section 3.3, appendix F): a surrogate GNN over the node attributes only
//! (no observations), four propagation steps with a GRU, a mean readout and a linear output with
//! no squashing, fitted by L2 to the standardized fitness of every species evaluated so far.
//! Ranking the candidates uses one dropout mask sampled per generation (Thompson sampling over the
//! network's uncertainty); `greedy` ranks without dropout.

use crate::policy::gnn::{GraphTensors, GruCell, KINDS, attr_features};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

/// Hidden width.
const HIDDEN: i64 = 64;
/// Propagation steps.
const STEPS: usize = 4;
/// Dropout probability of the readout units.
const DROPOUT: f64 = 0.5;

/// The surrogate network and its target statistics.
pub struct Surrogate {
    _vs: nn::VarStore,
    encode: Vec<nn::Linear>,
    message: nn::Linear,
    gru: GruCell,
    readout: nn::Linear,
    output: nn::Linear,
    opt: nn::Optimizer,
    mean: f64,
    std: f64,
}

impl Surrogate {
    /// A fresh surrogate (seed libtorch first for a reproducible one).
    pub fn new() -> Surrogate {
        let vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root();
        let lin = |q: nn::Path, i, o| nn::linear(q, i, o, Default::default());
        let encode = KINDS
            .iter()
            .map(|&k| lin(&p / "encode" / format!("{k:?}").to_lowercase(), attr_features(k), HIDDEN))
            .collect();
        let s = Surrogate {
            message: lin(&p / "message", HIDDEN, HIDDEN),
            gru: GruCell::new(&p / "gru", HIDDEN, HIDDEN),
            readout: lin(&p / "readout", HIDDEN, HIDDEN),
            output: lin(&p / "output", HIDDEN, 1),
            opt: nn::Adam::default().build(&vs, 1e-3).expect("Adam over a CPU VarStore"),
            encode,
            mean: 0.0,
            std: 1.0,
            _vs: vs,
        };
        s
    }

    /// The readout features of a graph, `[HIDDEN]`.
    fn features(&self, g: &GraphTensors) -> Tensor {
        let parts: Vec<Tensor> =
            (0..KINDS.len()).filter(|&k| g.counts[k] > 0).map(|k| self.encode[k].forward(&g.attrs[k]).tanh()).collect();
        let mut h = Tensor::cat(&parts, 0);
        for _ in 0..STEPS {
            let m = if g.src.size()[0] > 0 {
                let msg = self.message.forward(&h).tanh().index_select(0, &g.src);
                h.zeros_like().index_add(0, &g.dst, &msg) * &g.scale
            } else {
                h.zeros_like()
            };
            h = self.gru.step(&m, &h);
        }
        self.readout.forward(&h.mean_dim(0, false, Kind::Float)).tanh()
    }

    /// The standardized prediction with a dropout mask (`None`: no dropout).
    fn predict_std(&self, g: &GraphTensors, mask: Option<&Tensor>) -> Tensor {
        let f = self.features(g);
        let f = match mask {
            Some(m) => f * m,
            None => f,
        };
        self.output.forward(&f).squeeze()
    }

    /// A dropout mask (kept units scaled by 1 / (1 − p)).
    pub fn sample_mask() -> Tensor {
        Tensor::rand([HIDDEN], (Kind::Float, Device::Cpu)).ge(DROPOUT).to_kind(Kind::Float) / (1.0 - DROPOUT)
    }

    /// Fits `data` (graph, fitness) by L2 on standardized targets, with dropout, for `steps`
    /// minibatches of up to 16 graphs. Returns the final training loss.
    pub fn fit(&mut self, data: &[(&GraphTensors, f64)], steps: usize) -> f64 {
        if data.is_empty() {
            return f64::NAN;
        }
        let ys: Vec<f64> = data.iter().map(|d| d.1).collect();
        self.mean = ys.iter().sum::<f64>() / ys.len() as f64;
        let var = ys.iter().map(|y| (y - self.mean).powi(2)).sum::<f64>() / ys.len() as f64;
        self.std = var.sqrt().max(1e-6);
        let mut last = f64::NAN;
        for _ in 0..steps {
            let pick = Tensor::randint(data.len() as i64, [16.min(data.len() as i64)], (Kind::Int64, Device::Cpu));
            let idx: Vec<i64> = Vec::try_from(&pick).unwrap_or_default();
            let losses: Vec<Tensor> = idx
                .iter()
                .map(|&i| {
                    let (g, y) = &data[i as usize];
                    let target = (y - self.mean) / self.std;
                    (self.predict_std(g, Some(&Self::sample_mask())) - target).square()
                })
                .collect();
            let loss = Tensor::stack(&losses, 0).mean(Kind::Float);
            self.opt.backward_step(&loss);
            last = loss.double_value(&[]);
        }
        last
    }

    /// Predicted fitness of each graph, all with the same dropout mask (`None`: no dropout).
    pub fn predict(&self, graphs: &[GraphTensors], mask: Option<&Tensor>) -> Vec<f64> {
        tch::no_grad(|| {
            graphs.iter().map(|g| self.predict_std(g, mask).double_value(&[]) * self.std + self.mean).collect()
        })
    }
}

impl Default for Surrogate {
    fn default() -> Self {
        Surrogate::new()
    }
}
