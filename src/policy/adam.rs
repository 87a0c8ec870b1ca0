//! Adam with a global grad-norm clip whose state (first and second moments, step count) can be
//! saved and loaded, so that a resumed training run, and a child inheriting its parent's policy,
//! continue exactly where the optimizer was. (tch's built-in optimizer keeps its state in C++ and
//! cannot be saved.)

use std::path::Path;
use tch::{Kind, Tensor, nn};

/// The optimizer over every variable of a VarStore. Its moments live in two flat tensors over
/// all parameters, so one step is a handful of operations on all of them at once (plus one
/// subtraction per parameter) rather than twenty per parameter: at the policy's sizes the cost of
/// a step is the number of libtorch operations, not their arithmetic (docs/BENCHMARKS.md).
pub struct Adam {
    /// Learning rate.
    pub lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    step: i64,
    /// (name, parameter, offset into the moments), sorted by name.
    params: Vec<(String, Tensor, i64)>,
    /// First moments of every parameter, flat, in `params` order.
    m: Tensor,
    /// Second moments, the same way.
    v: Tensor,
}

impl Adam {
    /// Adam (β 0.9, 0.999, ε 1e-8) over the variables of `vs`, moments at zero.
    pub fn new(vs: &nn::VarStore, lr: f64) -> Adam {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let mut offset = 0;
        let params = vars
            .into_iter()
            .map(|(n, p)| {
                let at = offset;
                offset += p.numel() as i64;
                (n, p, at)
            })
            .collect();
        let zeros = || Tensor::zeros([offset], (Kind::Float, tch::Device::Cpu));
        Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, step: 0, params, m: zeros(), v: zeros() }
    }

    /// One parameter's slice of a flat tensor, in the parameter's shape.
    fn slice(flat: &Tensor, p: &Tensor, at: i64) -> Tensor {
        flat.narrow(0, at, p.numel() as i64).view(p.size().as_slice())
    }

    /// Zeroes the gradients, back-propagates `loss`, clips the global gradient norm to `max` and
    /// takes one step. A parameter the loss does not reach (no gradient) is left alone, its
    /// moments too, as libtorch's Adam does.
    pub fn backward_step_clip_norm(&mut self, loss: &Tensor, max: f64) {
        for (_, p, _) in &self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        loss.backward();
        tch::no_grad(|| {
            if self.params.is_empty() {
                return;
            }
            let grads: Vec<Option<Tensor>> =
                self.params.iter().map(|(_, p, _)| Some(p.grad()).filter(Tensor::defined)).collect();
            let flat: Vec<Tensor> = grads
                .iter()
                .zip(&self.params)
                .map(|(g, (_, p, _))| match g {
                    Some(g) => g.view([-1]),
                    None => Tensor::zeros([p.numel() as i64], (Kind::Float, p.device())),
                })
                .collect();
            // The moments of parameters without a gradient, put back after the flat update.
            let kept: Vec<(usize, Tensor, Tensor)> = (0..grads.len())
                .filter(|&i| grads[i].is_none())
                .map(|i| {
                    let (_, p, at) = &self.params[i];
                    (i, Adam::slice(&self.m, p, *at).copy(), Adam::slice(&self.v, p, *at).copy())
                })
                .collect();
            let mut g = Tensor::cat(&flat, 0);
            let total = g.square().sum(Kind::Float).sqrt().double_value(&[]);
            let coef = if total.is_finite() { (max / (total + 1e-6)).min(1.0) } else { 0.0 };
            self.step += 1;
            let c1 = 1.0 - self.beta1.powi(self.step as i32);
            let c2 = 1.0 - self.beta2.powi(self.step as i32);
            let _ = g.g_mul_scalar_(coef);
            let _ = self.m.lerp_(&g, 1.0 - self.beta1);
            let _ = self.v.g_mul_scalar_(self.beta2);
            let _ = self.v.addcmul_(&(&g * (1.0 - self.beta2)), &g);
            let mut denom = &self.v / c2;
            let _ = denom.sqrt_();
            let _ = denom.g_add_scalar_(self.eps);
            let update = (&self.m * (self.lr / c1)) / denom;
            for (i, m, v) in kept {
                let (_, p, at) = &self.params[i];
                Adam::slice(&self.m, p, *at).copy_(&m);
                Adam::slice(&self.v, p, *at).copy_(&v);
            }
            for ((_, p, at), g) in self.params.iter().zip(&grads) {
                if g.is_some() {
                    let mut p = p.shallow_clone();
                    let _ = p.g_sub_(&Adam::slice(&update, &p, *at));
                }
            }
        });
    }

    /// Sets the moments to the mean of `all`'s (optimizers over the same variables; one of
    /// another size is an error) and the step count to their largest.
    pub fn average(&mut self, all: &[&Adam]) -> Result<(), String> {
        if all.iter().any(|a| a.m.size() != self.m.size()) {
            return Err("optimizer states of different networks".into());
        }
        let n = all.len().max(1) as f64;
        let mean =
            |pick: fn(&Adam) -> &Tensor| all.iter().fold(Tensor::zeros_like(pick(self)), |acc, a| acc + pick(a)) / n;
        let (m, v) = (mean(|a| &a.m), mean(|a| &a.v));
        tch::no_grad(|| {
            self.m.copy_(&m);
            self.v.copy_(&v);
        });
        self.step = all.iter().map(|a| a.step).max().unwrap_or(self.step);
        Ok(())
    }

    /// Writes the moments and the step count as safetensors.
    pub fn save(&self, path: &Path) -> Result<(), tch::TchError> {
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for (n, p, at) in &self.params {
            named.push((format!("m.{n}"), Adam::slice(&self.m, p, *at).contiguous()));
            named.push((format!("v.{n}"), Adam::slice(&self.v, p, *at).contiguous()));
        }
        named.push(("step".into(), Tensor::from_slice(&[self.step])));
        Tensor::write_safetensors(&named, path)
    }

    /// Reads moments written by [`Adam::save`]; variables missing from the file (or of another
    /// shape) keep zero moments.
    pub fn load(&mut self, path: &Path) -> Result<(), tch::TchError> {
        let saved: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(path)?.into_iter().collect();
        if let Some(s) = saved.get("step") {
            self.step = s.int64_value(&[0]);
        }
        tch::no_grad(|| {
            for (n, p, at) in &self.params {
                for (prefix, flat) in [("m", &self.m), ("v", &self.v)] {
                    let mut t = Adam::slice(flat, p, *at);
                    if let Some(x) = saved.get(&format!("{prefix}.{n}")).filter(|x| x.size() == t.size()) {
                        t.copy_(x);
                    }
                }
            }
        });
        Ok(())
    }
}
