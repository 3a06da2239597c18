//! Adam optimiser with PyTorch's update formula (no AMSGrad, no weight decay).

use super::Real;

/// Adam state for one flat parameter vector.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Adam<T> {
    lr: T,
    beta1: T,
    beta2: T,
    eps: T,
    m: Vec<T>,
    v: Vec<T>,
    t: i32,
    /// Bias corrections 1 − βᵗ of the last step.
    bc: (T, T),
}

impl<T: Real> Adam<T> {
    /// Adam for `n` parameters with learning rate `lr`, betas (0.9, 0.999), ε = 1e-8.
    pub fn new(n: usize, lr: f64) -> Self {
        let c = |x: f64| T::from(x).unwrap_or_else(T::zero);
        Adam {
            lr: c(lr),
            beta1: c(0.9),
            beta2: c(0.999),
            eps: c(1e-8),
            m: vec![T::zero(); n],
            v: vec![T::zero(); n],
            t: 0,
            bc: (T::zero(), T::zero()),
        }
    }

    /// Adam with ε = `eps` instead of 1e-8 (Stable-Baselines3's on-policy learners use 1e-5).
    pub fn with_eps(n: usize, lr: f64, eps: f64) -> Self {
        let mut a = Self::new(n, lr);
        a.eps = T::from(eps).unwrap_or_else(T::zero);
        a
    }

    /// Sets the learning rate of the following steps (a schedule).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = T::from(lr).unwrap_or_else(T::zero);
    }

    /// The learning rate of the next step.
    pub fn lr(&self) -> f64 {
        self.lr.to_f64().unwrap_or(f64::NAN)
    }

    /// Steps taken so far.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// One update of `params` with gradient `grad`, as `torch.optim.Adam.step`.
    pub fn step(&mut self, params: &mut [T], grad: &[T]) {
        self.t += 1;
        let one = T::one();
        // βᵗ only falls, so once 1 − βᵗ rounds to exactly 1 it stays 1: skip the `powi`
        // (β₁ = 0.9 after ~170 steps; same values as computing it every step).
        if self.bc.0 != one {
            self.bc.0 = one - self.beta1.powi(self.t);
        }
        if self.bc.1 != one {
            self.bc.1 = one - self.beta2.powi(self.t);
        }
        let (bc1, bc2) = self.bc;
        let step_size = self.lr / bc1;
        let bc2_sqrt = bc2.sqrt();
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let n = params.len();
        let (m, v, g) = (&mut self.m[..n], &mut self.v[..n], &grad[..n]);
        let tiny = T::min_positive_value();
        // Indexed over equal-length slices so the loop vectorises (sqrt and div included).
        // Moments below the smallest normal float are flushed to zero: the parameters of
        // dead ReLU units get zero gradients for ever, their moments decay into subnormals,
        // and subnormal arithmetic made this loop 37 % of a CartPole step (measured with
        // perf). A moment that small moves a parameter by less than 1e-30.
        for j in 0..n {
            let mj = m[j] + (g[j] - m[j]) * (one - b1);
            let vj = v[j] * b2 + (one - b2) * g[j] * g[j];
            m[j] = if mj.abs() < tiny { T::zero() } else { mj };
            v[j] = if vj < tiny { T::zero() } else { vj };
            let denom = v[j].sqrt() / bc2_sqrt + eps;
            params[j] = params[j] - step_size * (m[j] / denom);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_bias_corrections_equal_powi_every_step() {
        // Past the step where 1 − β₂ᵗ rounds to 1 (≈ 17 300 for β₂ = 0.999 in f32).
        let mut adam = Adam::<f32>::new(3, 1e-3);
        let mut p = vec![0.5f32, -0.25, 1.0];
        let (mut m, mut v, mut q) = (vec![0f32; 3], vec![0f32; 3], p.clone());
        let (b1, b2, eps, lr) = (0.9f32, 0.999f32, 1e-8f32, 1e-3f32);
        for t in 1..=20_000i32 {
            let g: Vec<f32> = (0..3)
                .map(|j| ((t * 7 + j * 13) % 17) as f32 / 17.0 - 0.4)
                .collect();
            adam.step(&mut p, &g);
            let (bc1, bc2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
            for j in 0..3 {
                let mj = m[j] + (g[j] - m[j]) * (1.0 - b1);
                let vj = v[j] * b2 + (1.0 - b2) * g[j] * g[j];
                m[j] = if mj.abs() < f32::MIN_POSITIVE {
                    0.0
                } else {
                    mj
                };
                v[j] = if vj < f32::MIN_POSITIVE { 0.0 } else { vj };
                q[j] -= (lr / bc1) * (m[j] / (v[j].sqrt() / bc2.sqrt() + eps));
            }
            assert_eq!(p, q, "step {t}");
        }
    }
}
