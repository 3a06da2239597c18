//! RMSprop as PyTorch's `torch.optim.RMSprop` (no momentum, not centred, no weight decay:
//! what Stable-Baselines3's A2C uses), and the optimiser a learner holds: Adam or RMSprop.

use super::{Adam, Real};
use serde::{Deserialize, Serialize};

/// RMSprop state for one flat parameter vector.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RmsProp<T> {
    lr: T,
    alpha: T,
    eps: T,
    square_avg: Vec<T>,
    t: i32,
}

impl<T: Real> RmsProp<T> {
    /// RMSprop for `n` parameters: learning rate `lr`, smoothing `alpha`, `eps` added to
    /// the root of the running mean square.
    pub fn new(n: usize, lr: f64, alpha: f64, eps: f64) -> Self {
        let c = |x: f64| T::from(x).unwrap_or_else(T::zero);
        RmsProp {
            lr: c(lr),
            alpha: c(alpha),
            eps: c(eps),
            square_avg: vec![T::zero(); n],
            t: 0,
        }
    }

    /// Sets the learning rate of the following steps.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = T::from(lr).unwrap_or_else(T::zero);
    }

    /// Steps taken so far.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// One update, as `torch.optim.RMSprop.step`: v ← α·v + (1 − α)·g², p ← p − lr·g/(√v + ε).
    pub fn step(&mut self, params: &mut [T], grad: &[T]) {
        self.t += 1;
        let keep = T::one() - self.alpha;
        for ((p, g), v) in params.iter_mut().zip(grad).zip(&mut self.square_avg) {
            *v = *v * self.alpha + keep * *g * *g;
            *p = *p - self.lr * (*g / (v.sqrt() + self.eps));
        }
    }
}

/// Which optimiser a learner uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    /// Adam (β 0.9/0.999).
    #[default]
    Adam,
    /// RMSprop (Stable-Baselines3's A2C: α 0.99, ε 1e-5).
    Rmsprop,
}

/// A learner's optimiser: Adam or RMSprop.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum Optimizer<T> {
    /// Adam.
    Adam(Adam<T>),
    /// RMSprop.
    RmsProp(RmsProp<T>),
}

impl<T: Real> Optimizer<T> {
    /// One update of `params` with gradient `grad`.
    pub fn step(&mut self, params: &mut [T], grad: &[T]) {
        match self {
            Optimizer::Adam(a) => a.step(params, grad),
            Optimizer::RmsProp(r) => r.step(params, grad),
        }
    }

    /// Sets the learning rate of the following steps.
    pub fn set_lr(&mut self, lr: f64) {
        match self {
            Optimizer::Adam(a) => a.set_lr(lr),
            Optimizer::RmsProp(r) => r.set_lr(lr),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two steps by hand: v₁ = (1 − α)g², p₁ = p₀ − lr·g/(√v₁ + ε), then again with v₂.
    #[test]
    fn two_steps_follow_the_formula() {
        let (lr, alpha, eps) = (0.01, 0.9, 1e-5);
        let mut r = RmsProp::<f64>::new(1, lr, alpha, eps);
        let mut p = [1.0];
        r.step(&mut p, &[0.5]);
        let keep = 1.0 - alpha;
        let v1 = keep * 0.5 * 0.5;
        let p1 = 1.0 - lr * (0.5 / (f64::sqrt(v1) + eps));
        assert_eq!(p[0], p1);
        r.step(&mut p, &[-2.0]);
        let v2 = v1 * alpha + keep * -2.0 * -2.0;
        assert_eq!(p[0], p1 - lr * (-2.0 / (f64::sqrt(v2) + eps)));
        assert_eq!(r.steps(), 2);
    }
}
