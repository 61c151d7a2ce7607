//! Adam with its moments in the open, so checkpoints can save them and `resume` continues
//! exactly. tch's `nn::Optimizer` wraps libtorch's C++ Adam, whose state tch does not expose;
//! this is the same update as `torch.optim.Adam` (no weight decay, no amsgrad), and a test
//! checks it against tch's Adam step for step.

use tch::{Kind, Tensor};

/// Parameters and Adam moments at one moment ([`Adam::snapshot`]).
#[derive(Debug)]
pub struct AdamSnapshot {
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    step: i64,
}

/// Adam over a fixed, named list of parameters.
#[derive(Debug)]
pub struct Adam {
    names: Vec<String>,
    params: Vec<Tensor>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken (for bias correction).
    pub step: i64,
    /// Learning rate (set per iteration when annealing).
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Adam {
    /// Adam over `params` (name, tensor), sorted by name for a stable state layout.
    pub fn new(mut params: Vec<(String, Tensor)>, lr: f64, eps: f64) -> Self {
        params.sort_by(|a, b| a.0.cmp(&b.0));
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let (names, params) = params.into_iter().unzip();
        Adam {
            names,
            params,
            m,
            v,
            step: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
        }
    }

    /// Sets every parameter's gradient to zero.
    pub fn zero_grad(&mut self) {
        for p in &self.params {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.detach_().zero_();
            }
        }
    }

    /// Global L2 norm of all gradients, then scales them down to `max_norm` when above it
    /// (`torch.nn.utils.clip_grad_norm_`). Returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let grads: Vec<Tensor> = self.params.iter().map(|p| p.grad()).filter(|g| g.defined()).collect();
        if grads.is_empty() {
            return 0.0;
        }
        let total = tch::no_grad(|| {
            let sq: Vec<Tensor> = grads.iter().map(|g| g.square().sum(Kind::Float)).collect();
            Tensor::stack(&sq, 0).sum(Kind::Float).sqrt().double_value(&[])
        });
        let coef = max_norm / (total + 1e-6);
        if coef < 1.0 {
            tch::no_grad(|| {
                for g in &grads {
                    let mut g = g.shallow_clone();
                    g *= coef;
                }
            });
        }
        total
    }

    /// One Adam update from the current gradients.
    pub fn step(&mut self) {
        self.step += 1;
        let bc1 = 1.0 - self.beta1.powi(self.step as i32);
        let bc2 = 1.0 - self.beta2.powi(self.step as i32);
        tch::no_grad(|| {
            for ((p, m), v) in self.params.iter().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                *m *= self.beta1;
                *m += &g * (1.0 - self.beta1);
                *v *= self.beta2;
                *v += g.square() * (1.0 - self.beta2);
                let denom = v.sqrt() / bc2.sqrt() + self.eps;
                let mut p = p.shallow_clone();
                p -= (&*m / denom) * (self.lr / bc1);
            }
        });
    }

    /// A copy of the parameters and moments, so a failed update can be undone.
    pub fn snapshot(&self) -> AdamSnapshot {
        tch::no_grad(|| AdamSnapshot {
            params: self.params.iter().map(|p| p.detach().copy()).collect(),
            m: self.m.iter().map(|t| t.copy()).collect(),
            v: self.v.iter().map(|t| t.copy()).collect(),
            step: self.step,
        })
    }

    /// Puts parameters and moments back as they were at [`Adam::snapshot`].
    pub fn restore(&mut self, s: &AdamSnapshot) {
        tch::no_grad(|| {
            for (p, q) in self.params.iter().zip(&s.params) {
                p.shallow_clone().copy_(q);
            }
            for (m, q) in self.m.iter_mut().zip(&s.m) {
                m.copy_(q);
            }
            for (v, q) in self.v.iter_mut().zip(&s.v) {
                v.copy_(q);
            }
        });
        self.step = s.step;
    }

    /// The first parameter (by name) holding a NaN or infinity, if any.
    pub fn first_non_finite_parameter(&self) -> Option<&str> {
        tch::no_grad(|| {
            self.names
                .iter()
                .zip(&self.params)
                .find(|(_, p)| !bool::try_from(p.isfinite().all()).unwrap_or(false))
                .map(|(n, _)| n.as_str())
        })
    }

    /// Writes NaN into the first element of the first defined gradient (fault injection:
    /// the `nan_gradient` point of [`crate::fault`]).
    pub fn poison_first_gradient(&mut self) {
        tch::no_grad(|| {
            if let Some(g) = self.params.iter().map(|p| p.grad()).find(|g| g.defined()) {
                let _ = g.view(-1).get(0).fill_(f64::NAN);
            }
        });
    }

    /// `(name, first moment, second moment)` of every parameter, for checkpoints.
    pub fn moments(&self) -> impl Iterator<Item = (&str, &Tensor, &Tensor)> {
        self.names
            .iter()
            .map(|s| s.as_str())
            .zip(self.m.iter())
            .zip(self.v.iter())
            .map(|((n, m), v)| (n, m, v))
    }

    /// Restores moment `name` (from [`Adam::moments`]); false when the name or shape is unknown.
    pub fn set_moment(&mut self, name: &str, first: bool, value: &Tensor) -> bool {
        let Some(k) = self.names.iter().position(|n| n == name) else {
            return false;
        };
        let dst = if first { &mut self.m[k] } else { &mut self.v[k] };
        if dst.size() != value.size() {
            return false;
        }
        tch::no_grad(|| dst.copy_(value));
        true
    }

    /// Parameter names, sorted.
    pub fn names(&self) -> &[String] {
        &self.names
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, Module, OptimizerConfig};

    #[test]
    fn matches_libtorch_adam() {
        tch::manual_seed(0);
        let vs1 = nn::VarStore::new(tch::Device::Cpu);
        let l1 = nn::linear(vs1.root() / "l", 3, 2, Default::default());
        let mut vs2 = nn::VarStore::new(tch::Device::Cpu);
        let l2 = nn::linear(vs2.root() / "l", 3, 2, Default::default());
        vs2.copy(&vs1).unwrap();
        let mut ours = Adam::new(vs1.variables().into_iter().collect(), 0.01, 1e-5);
        let mut theirs = nn::Adam {
            eps: 1e-5,
            ..Default::default()
        }
        .build(&vs2, 0.01)
        .unwrap();
        let x = Tensor::randn([5, 3], (Kind::Float, tch::Device::Cpu));
        for _ in 0..5 {
            ours.zero_grad();
            l1.forward(&x).square().sum(Kind::Float).backward();
            ours.step();
            theirs.zero_grad();
            l2.forward(&x).square().sum(Kind::Float).backward();
            theirs.step();
        }
        let a = vs1.variables()["l.weight"].shallow_clone();
        let b = vs2.variables()["l.weight"].shallow_clone();
        assert!((a - b).abs().max().double_value(&[]) < 1e-6);
    }

    #[test]
    fn clip_grad_norm_scales_to_max() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let w = vs.root().var("w", &[2], nn::Init::Const(0.0));
        let mut opt = Adam::new(vs.variables().into_iter().collect(), 0.1, 1e-5);
        // grad of 3w0 + 4w1 is (3, 4): norm 5.
        (&w * Tensor::from_slice(&[3.0f32, 4.0])).sum(Kind::Float).backward();
        let n = opt.clip_grad_norm(0.5);
        assert!((n - 5.0).abs() < 1e-5);
        let g = Vec::<f32>::try_from(w.grad()).unwrap();
        assert!((g[0] - 0.3).abs() < 1e-5 && (g[1] - 0.4).abs() < 1e-5, "{g:?}");
    }
}
