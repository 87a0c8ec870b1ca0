//! The number format of the policy's matrix products: fp32, or bf16 on CPUs that multiply bf16
//! in hardware (AMX-BF16, AVX-512 BF16), where libtorch's oneDNN kernels run bf16 matrix products
//! several times faster than fp32. Parameters, optimizer state, gradients' accumulation and every
//! element-wise operation stay fp32: only the operands of the generated MLP's products are cast,
//! and autograd casts their gradients back (fp32 master weights).

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// The number format of the matrix products.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// fp32 throughout (the default: measured faster at the search's sizes, docs/BENCHMARKS.md).
    #[default]
    Fp32,
    /// bf16 operands, fp32 results.
    Bf16,
}

impl Precision {
    /// bf16 where the CPU multiplies bf16 in hardware, else fp32.
    pub fn auto() -> Precision {
        if cpu_has_bf16() { Precision::Bf16 } else { Precision::Fp32 }
    }

    /// `a @ b` in this format (an fp32 result either way).
    pub fn matmul(self, a: &Tensor, b: &Tensor) -> Tensor {
        match self {
            Precision::Fp32 => a.matmul(b),
            Precision::Bf16 => a.to_kind(Kind::BFloat16).matmul(&b.to_kind(Kind::BFloat16)).to_kind(Kind::Float),
        }
    }

    /// `x Wᵀ + b` of a linear layer in this format (fp32: the layer's own fused forward).
    pub fn linear(self, x: &Tensor, layer: &tch::nn::Linear) -> Tensor {
        match self {
            Precision::Fp32 => tch::nn::Module::forward(layer, x),
            Precision::Bf16 => {
                let y = self.matmul(x, &layer.ws.transpose(0, 1));
                match &layer.bs {
                    Some(b) => y + b,
                    None => y,
                }
            }
        }
    }
}

/// Whether this CPU has AMX-BF16 or AVX-512 BF16 (read from /proc/cpuinfo's flags).
pub fn cpu_has_bf16() -> bool {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let flags = info.lines().find(|l| l.starts_with("flags")).unwrap_or("");
    flags.split_whitespace().any(|f| f == "amx_bf16" || f == "avx512_bf16")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_products_are_close_to_fp32_and_keep_fp32_results() {
        tch::manual_seed(0);
        let a = Tensor::randn([64, 200], (Kind::Float, tch::Device::Cpu));
        let b = Tensor::randn([200, 64], (Kind::Float, tch::Device::Cpu));
        let exact = Precision::Fp32.matmul(&a, &b);
        let low = Precision::Bf16.matmul(&a, &b);
        assert_eq!(low.kind(), Kind::Float);
        let rel = f64::try_from((&low - &exact).norm() / exact.norm()).unwrap();
        assert!(rel > 0.0 && rel < 1e-2, "bf16 differs from fp32 by {rel} (relative)");
    }
}
