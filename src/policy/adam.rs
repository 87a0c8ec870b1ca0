//! Adam with a global grad-norm clip whose state (first and second moments, step count) can be
//! saved and loaded, so that a resumed training run, and a child inheriting its parent's policy,
//! continue exactly where the optimizer was. (tch's built-in optimizer keeps its state in C++ and
//! cannot be saved.)

use std::path::Path;
use tch::{Kind, Tensor, nn};

/// The optimizer over every variable of a VarStore.
pub struct Adam {
    /// Learning rate.
    pub lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    step: i64,
    /// (name, parameter, first moment, second moment), sorted by name.
    state: Vec<(String, Tensor, Tensor, Tensor)>,
}

impl Adam {
    /// Adam (β 0.9, 0.999, ε 1e-8) over the variables of `vs`, moments at zero.
    pub fn new(vs: &nn::VarStore, lr: f64) -> Adam {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let state = vars
            .into_iter()
            .map(|(n, p)| {
                let (m, v) = (p.zeros_like().detach(), p.zeros_like().detach());
                (n, p, m, v)
            })
            .collect();
        Adam { lr, beta1: 0.9, beta2: 0.999, eps: 1e-8, step: 0, state }
    }

    /// Zeroes the gradients, back-propagates `loss`, clips the global gradient norm to `max` and
    /// takes one step.
    pub fn backward_step_clip_norm(&mut self, loss: &Tensor, max: f64) {
        for (_, p, _, _) in &self.state {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
        loss.backward();
        tch::no_grad(|| {
            let grads: Vec<Option<Tensor>> =
                self.state.iter().map(|(_, p, _, _)| Some(p.grad()).filter(Tensor::defined)).collect();
            let norms: Vec<Tensor> = grads.iter().flatten().map(|g| g.square().sum(Kind::Float)).collect();
            if norms.is_empty() {
                return;
            }
            let total = Tensor::stack(&norms, 0).sum(Kind::Float).sqrt().double_value(&[]);
            let coef = if total.is_finite() { (max / (total + 1e-6)).min(1.0) } else { 0.0 };
            self.step += 1;
            let c1 = 1.0 - self.beta1.powi(self.step as i32);
            let c2 = 1.0 - self.beta2.powi(self.step as i32);
            for ((_, p, m, v), g) in self.state.iter_mut().zip(grads) {
                let Some(g) = g else { continue };
                let g = g * coef;
                m.copy_(&(&*m * self.beta1 + &g * (1.0 - self.beta1)));
                v.copy_(&(&*v * self.beta2 + g.square() * (1.0 - self.beta2)));
                let update = (&*m / c1) / ((&*v / c2).sqrt() + self.eps) * self.lr;
                let mut p = p.shallow_clone();
                p.copy_(&(&p - update));
            }
        });
    }

    /// Writes the moments and the step count as safetensors.
    pub fn save(&self, path: &Path) -> Result<(), tch::TchError> {
        let mut named: Vec<(String, Tensor)> = Vec::new();
        for (n, _, m, v) in &self.state {
            named.push((format!("m.{n}"), m.shallow_clone()));
            named.push((format!("v.{n}"), v.shallow_clone()));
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
            for (n, _, m, v) in &mut self.state {
                for (prefix, t) in [("m", &mut *m), ("v", &mut *v)] {
                    if let Some(x) = saved.get(&format!("{prefix}.{n}")).filter(|x| x.size() == t.size()) {
                        t.copy_(x);
                    }
                }
            }
        });
        Ok(())
    }
}
