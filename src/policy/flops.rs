//! Floating-point operations of the networks, counted from their layer shapes: the matrix
//! products of one sample's forward pass (2 FLOPs per multiply-add), times 3 for forward and
//! backward (the backward computes the gradient of both operands). Element-wise operations are
//! not counted; per-graph work (the hypernetwork's generated weights) is shared by a minibatch.
//! And the machine's matrix-product rate in fp32 and bf16, measured by libtorch, as the roof.

use super::gnn::{GraphTensors, KINDS, SLOTS, attr_features};
use super::net::NetConfig;
use crate::sim::obs;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// Forward and backward FLOPs per sample of a network on a graph, in minibatches of `minibatch`.
pub fn per_sample(net: &NetConfig, g: &GraphTensors, minibatch: usize) -> f64 {
    3.0 * 2.0 * forward_macs(net, g, minibatch.max(1) as f64)
}

/// Multiply-adds of one sample's forward pass.
fn forward_macs(net: &NetConfig, g: &GraphTensors, mb: f64) -> f64 {
    let n = |k: usize| g.counts[k] as f64;
    let f = |k: usize| obs::features(KINDS[k]) as f64;
    let a = |k: usize| attr_features(KINDS[k]) as f64;
    let nodes = g.nodes() as f64;
    let acts = g.act_nodes.size()[0] as f64;
    let nu = g.actuators() as f64;
    match net {
        NetConfig::Hyper(c) => {
            let (h, d) = (c.hidden as f64, c.context_width as f64);
            // Per node, a generated row per feature and a bias row (summed once per graph).
            let inputs: f64 = (0..4).map(|k| n(k) * f(k)).sum();
            let rows: f64 = (0..4).map(|k| n(k) * (f(k) + 1.0)).sum();
            let per_sample = 2.0 * (inputs * h + h * h) + h * nu + h;
            let contexts = 2.0 * (0..4).map(|k| n(k) * a(k) * d).sum::<f64>();
            let generators = 2.0 * rows * d * h + acts * d * SLOTS as f64 * (h + 2.0);
            per_sample + (contexts + generators) / mb
        }
        NetConfig::Transformer(c) => {
            let (d, ff) = (c.width as f64, c.ff as f64);
            let embed: f64 = (0..4).map(|k| n(k) * (f(k) + a(k)) * d).sum();
            let layer = nodes * (4.0 * d * d + 2.0 * d * ff + 2.0 * nodes * d);
            let trunks = (c.layers + c.value_layers) as f64;
            let trunk_count = 1.0 + (c.value_layers > 0) as u8 as f64;
            trunk_count * embed + trunks * layer + acts * d * SLOTS as f64 + d * d + d
        }
        NetConfig::Gnn(c) => {
            let (h, x) = (c.hidden as f64, (c.obs_embed + c.attr_embed) as f64);
            let phi: f64 = (0..4).map(|k| n(k) * f(k) * c.obs_embed as f64).sum();
            let step = nodes * ((x + h) * 3.0 * h + h * 3.0 * h + 3.0 * h * h * c.message_passing as u8 as f64);
            let trunks = 1.0 + c.separate_value as u8 as f64;
            trunks * (phi + c.propagation.max(1) as f64 * step) + acts * (h * h + h * SLOTS as f64) + h * h + h
        }
        NetConfig::Mlp(c) => {
            let (i, h) = (c.inputs as f64, c.hidden as f64);
            2.0 * (i * h + h * h) + h * c.actuators as f64 + h
        }
    }
}

/// GFLOP/s of `[m, k] × [k, n]` matrix products of `kind` (Float or BFloat16), over about
/// `seconds` (one libtorch thread as set by the caller).
pub fn matmul_gflops(m: i64, k: i64, n: i64, kind: Kind, seconds: f64) -> f64 {
    let a = Tensor::randn([m, k], (Kind::Float, Device::Cpu)).to_kind(kind);
    let b = Tensor::randn([k, n], (Kind::Float, Device::Cpu)).to_kind(kind);
    let _ = a.matmul(&b);
    let start = Instant::now();
    let mut calls = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        let _ = a.matmul(&b);
        calls += 1;
    }
    2.0 * (m * k * n) as f64 * calls as f64 / start.elapsed().as_secs_f64() / 1e9
}
