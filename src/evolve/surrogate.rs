//! GM-UC (the paper's section 3.3, appendix F): a surrogate GNN over the node attributes only
//! (no observations), four propagation steps with a GRU, a mean readout beside the log of the node
//! count (a mean alone cannot tell a big robot from a small one) and a linear output with no
//! squashing, fitted by L2 to the standardized fitness of every species evaluated so far.
//! Ranking the candidates uses one dropout mask sampled per generation (Thompson sampling over the
//! network's uncertainty); `greedy` ranks without dropout.

use crate::policy::gnn::{GraphTensors, GruCell, KINDS, attr_features};
use crate::policy::{floats, ints};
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
    vs: nn::VarStore,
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
        Surrogate {
            message: lin(&p / "message", HIDDEN, HIDDEN),
            gru: GruCell::new(&p / "gru", HIDDEN, HIDDEN),
            readout: lin(&p / "readout", HIDDEN + 1, HIDDEN),
            output: lin(&p / "output", HIDDEN, 1),
            opt: nn::Adam::default().build(&vs, 1e-3).expect("Adam over a CPU VarStore"),
            encode,
            mean: 0.0,
            std: 1.0,
            vs,
        }
    }

    /// The readout features of each graph of a batch, `[G, HIDDEN]`.
    fn features(&self, b: &GraphBatch) -> Tensor {
        let parts: Vec<Tensor> = (0..KINDS.len())
            .filter(|&k| b.attrs[k].size()[0] > 0)
            .map(|k| self.encode[k].forward(&b.attrs[k]).tanh())
            .collect();
        let mut h = Tensor::cat(&parts, 0);
        for _ in 0..STEPS {
            let m = if b.src.size()[0] > 0 {
                let msg = self.message.forward(&h).tanh().index_select(0, &b.src);
                h.zeros_like().index_add(0, &b.dst, &msg) * &b.scale
            } else {
                h.zeros_like()
            };
            h = self.gru.step(&m, &h);
        }
        let sums = Tensor::zeros([b.graphs, HIDDEN], (Kind::Float, Device::Cpu)).index_add(0, &b.graph_of, &h);
        let pooled = Tensor::cat(&[sums / &b.sizes, b.sizes.log()], 1);
        self.readout.forward(&pooled).tanh()
    }

    /// Standardized predictions `[G]`; `mask` is one dropout mask for all graphs, `fresh` draws
    /// one per graph (training), neither: no dropout.
    fn predict_std(&self, b: &GraphBatch, mask: Option<&Tensor>, fresh: bool) -> Tensor {
        let f = self.features(b);
        let f = match (mask, fresh) {
            (Some(m), _) => f * m,
            (None, true) => {
                let keep = Tensor::rand([b.graphs, HIDDEN], (Kind::Float, Device::Cpu)).ge(DROPOUT);
                f * keep.to_kind(Kind::Float) / (1.0 - DROPOUT)
            }
            (None, false) => f,
        };
        self.output.forward(&f).squeeze_dim(-1)
    }

    /// Writes the network's weights atomically as safetensors (not its optimizer's moments: a fit
    /// starts a fresh Adam).
    pub fn save(&self, path: &std::path::Path) -> Result<(), crate::policy::checkpoint::CheckpointError> {
        crate::policy::checkpoint::save_weights(&self.vs, path)
    }

    /// Reads weights written by [`Surrogate::save`].
    pub fn load(&mut self, path: &std::path::Path) -> Result<(), tch::TchError> {
        self.vs.load(path)
    }

    /// A dropout mask (kept units scaled by 1 / (1 − p)).
    pub fn sample_mask() -> Tensor {
        Tensor::rand([HIDDEN], (Kind::Float, Device::Cpu)).ge(DROPOUT).to_kind(Kind::Float) / (1.0 - DROPOUT)
    }

    /// Fits `data` (graph, fitness) by L2 on standardized targets with dropout: `steps` full-batch
    /// Adam steps. Returns the final training loss.
    pub fn fit(&mut self, data: &[(&GraphTensors, f64)], steps: usize) -> f64 {
        if data.is_empty() {
            return f64::NAN;
        }
        let ys: Vec<f64> = data.iter().map(|d| d.1).collect();
        self.mean = ys.iter().sum::<f64>() / ys.len() as f64;
        let var = ys.iter().map(|y| (y - self.mean).powi(2)).sum::<f64>() / ys.len() as f64;
        self.std = var.sqrt().max(1e-6);
        let target: Vec<f32> = ys.iter().map(|y| ((y - self.mean) / self.std) as f32).collect();
        let mut batches = Minibatches::new(data, &target);
        let mut last = f64::NAN;
        for _ in 0..steps {
            let (batch, target) = batches.next();
            let loss = (self.predict_std(batch, None, true) - target).square().mean(Kind::Float);
            self.opt.backward_step(&loss);
            last = loss.double_value(&[]);
        }
        last
    }

    /// Predicted fitness of each graph, all with the same dropout mask (`None`: no dropout).
    pub fn predict(&self, graphs: &[GraphTensors], mask: Option<&Tensor>) -> Vec<f64> {
        if graphs.is_empty() {
            return Vec::new();
        }
        let batch = GraphBatch::new(&graphs.iter().collect::<Vec<_>>());
        let out = tch::no_grad(|| self.predict_std(&batch, mask, false));
        floats(&out).iter().map(|&y| y as f64 * self.std + self.mean).collect()
    }
}

/// Graphs in one step of the fit. Beyond this many evaluations each step takes a random minibatch,
/// so that a generation's fit costs the same however long the run's history grows (a full batch
/// made the driver's time grow with every generation: 12 s per generation after 14 of a 5M run).
pub const FIT_BATCH: usize = 64;

/// The fit's batches: the whole data set when it is small, else shuffled minibatches of
/// [`FIT_BATCH`] graphs (reshuffled, with libtorch's seeded RNG, once all were used).
struct Minibatches<'a> {
    data: &'a [(&'a GraphTensors, f64)],
    target: &'a [f32],
    ready: Vec<(GraphBatch, Tensor)>,
    next: usize,
}

impl<'a> Minibatches<'a> {
    fn new(data: &'a [(&'a GraphTensors, f64)], target: &'a [f32]) -> Minibatches<'a> {
        let mut m = Minibatches { data, target, ready: Vec::new(), next: 0 };
        m.shuffle();
        m
    }

    fn shuffle(&mut self) {
        let n = self.data.len();
        let order: Vec<i64> = if n <= FIT_BATCH {
            (0..n as i64).collect()
        } else {
            ints(&Tensor::randperm(n as i64, (Kind::Int64, Device::Cpu)))
        };
        self.ready = order
            .chunks(FIT_BATCH)
            .map(|idx| {
                let gs: Vec<&GraphTensors> = idx.iter().map(|&i| self.data[i as usize].0).collect();
                let ys: Vec<f32> = idx.iter().map(|&i| self.target[i as usize]).collect();
                (GraphBatch::new(&gs), Tensor::from_slice(&ys))
            })
            .collect();
        self.next = 0;
    }

    fn next(&mut self) -> (&GraphBatch, &Tensor) {
        if self.next == self.ready.len() {
            // One full batch is built once; minibatches are drawn anew each pass over the data.
            if self.data.len() > FIT_BATCH {
                self.shuffle();
            } else {
                self.next = 0;
            }
        }
        self.next += 1;
        let (b, t) = &self.ready[self.next - 1];
        (b, t)
    }
}

/// Many graphs as one disjoint graph: nodes kind-major across graphs, edges renumbered.
struct GraphBatch {
    graphs: i64,
    attrs: Vec<Tensor>,
    src: Tensor,
    dst: Tensor,
    scale: Tensor,
    graph_of: Tensor,
    sizes: Tensor,
}

impl GraphBatch {
    fn new(gs: &[&GraphTensors]) -> GraphBatch {
        let totals: Vec<i64> = (0..KINDS.len()).map(|k| gs.iter().map(|g| g.counts[k]).sum()).collect();
        let mut kind_start = vec![0i64; KINDS.len()];
        for k in 1..KINDS.len() {
            kind_start[k] = kind_start[k - 1] + totals[k - 1];
        }
        let n: i64 = totals.iter().sum();
        let (mut src, mut dst, mut scale, mut graph_of) =
            (Vec::new(), Vec::new(), vec![1f32; n as usize], vec![0i64; n as usize]);
        let mut seen = vec![0i64; KINDS.len()];
        for (gi, g) in gs.iter().enumerate() {
            let mut map = Vec::with_capacity(g.nodes() as usize);
            for k in 0..KINDS.len() {
                map.extend((0..g.counts[k]).map(|r| kind_start[k] + seen[k] + r));
                seen[k] += g.counts[k];
            }
            let local_scale = floats(&g.scale.flatten(0, -1));
            for (i, &m) in map.iter().enumerate() {
                scale[m as usize] = local_scale.get(i).copied().unwrap_or(1.0);
                graph_of[m as usize] = gi as i64;
            }
            let s = ints(&g.src);
            let d = ints(&g.dst);
            src.extend(s.iter().map(|&i| map[i as usize]));
            dst.extend(d.iter().map(|&i| map[i as usize]));
        }
        let sizes: Vec<f32> = gs.iter().map(|g| g.nodes().max(1) as f32).collect();
        GraphBatch {
            graphs: gs.len() as i64,
            attrs: (0..KINDS.len())
                .map(|k| Tensor::cat(&gs.iter().map(|g| g.attrs[k].shallow_clone()).collect::<Vec<_>>(), 0))
                .collect(),
            src: Tensor::from_slice(&src),
            dst: Tensor::from_slice(&dst),
            scale: Tensor::from_slice(&scale).view([n, 1]),
            graph_of: Tensor::from_slice(&graph_of),
            sizes: Tensor::from_slice(&sizes).view([gs.len() as i64, 1]),
        }
    }
}

impl Default for Surrogate {
    fn default() -> Self {
        Surrogate::new()
    }
}
