//! The Double-DQN learning update on an MLP Q-network: targets, loss, backward, Adam.

use crate::nn::{Adam, Mlp, QNet, Real, argmax_strided, clip_grad_norm, mse, soft_update};

/// A mini-batch as the learner reads it: states feature-major `[dim][stride]`.
#[derive(Debug, Clone, Copy)]
pub struct BatchView<'a, T> {
    /// Number of samples.
    pub n: usize,
    /// Padded lane count (multiple of `nn::LANES`).
    pub stride: usize,
    /// States.
    pub s: &'a [T],
    /// Actions.
    pub a: &'a [usize],
    /// Rewards.
    pub r: &'a [T],
    /// 1 where s′ is terminal (no bootstrap), else 0.
    pub terminal: &'a [T],
    /// Next states.
    pub s2: &'a [T],
    /// Importance weights (prioritized replay), or `None` for plain MSE.
    pub w: Option<&'a [T]>,
}

/// Online and target Q-networks with their optimiser and reusable workspaces.
#[derive(Debug, Clone)]
pub struct QLearner<T: Real, N: QNet<T> = Mlp> {
    /// Network shape.
    pub net: N,
    /// Online parameters θ.
    pub online: Vec<T>,
    /// Target parameters θ⁻.
    pub target: Vec<T>,
    /// Optimiser of θ.
    pub adam: Adam<T>,
    /// Discount γ.
    pub gamma: T,
    /// Double DQN (online net picks a*, target evaluates) or plain DQN (max of target).
    pub double: bool,
    /// Gradient-norm clip, if any.
    pub grad_clip: Option<T>,
    acts_s: N::Work,
    acts_s2: N::Work,
    acts_t: N::Work,
    dq: Vec<T>,
    dtaken: Vec<T>,
    /// Gradient of the last update.
    pub grad: Vec<T>,
    /// TD targets y of the last update.
    pub y: Vec<T>,
    /// Q(s, a) of the last update, before the step.
    pub q_taken: Vec<T>,
    /// TD errors Q(s, a) − y of the last update.
    pub td: Vec<T>,
    /// Greedy next actions a* of the last update.
    pub a_star: Vec<usize>,
    one: N::Work,
}

impl<T: Real, N: QNet<T>> QLearner<T, N> {
    /// A learner with the given online and target parameters.
    pub fn new(
        net: N,
        online: Vec<T>,
        target: Vec<T>,
        lr: f64,
        gamma: f64,
        double: bool,
        grad_clip: Option<f64>,
    ) -> Self {
        let n = net.n_params();
        let c = |x: f64| T::from(x).unwrap_or_else(T::zero);
        QLearner {
            adam: Adam::new(n, lr),
            net,
            online,
            target,
            gamma: c(gamma),
            double,
            grad_clip: grad_clip.map(c),
            acts_s: N::Work::default(),
            acts_s2: N::Work::default(),
            acts_t: N::Work::default(),
            dq: Vec::new(),
            dtaken: Vec::new(),
            grad: vec![T::zero(); n],
            y: Vec::new(),
            q_taken: Vec::new(),
            td: Vec::new(),
            a_star: Vec::new(),
            one: N::Work::default(),
        }
    }

    /// Greedy action for one observation (first index on ties).
    pub fn greedy(&mut self, obs: &[T]) -> usize {
        self.greedy_value(obs).0
    }
    /// The greedy action for `obs` and its Q-value.
    pub fn greedy_value(&mut self, obs: &[T]) -> (usize, T) {
        self.net.greedy(&self.online, obs, &mut self.one)
    }

    /// Q(obs, ·) of the online network.
    pub fn q_values(&mut self, obs: &[T]) -> Vec<T> {
        self.net.q_values(&self.online, obs, &mut self.one)
    }

    /// One gradient step on `b`; returns the loss before the step.
    pub fn update(&mut self, b: &BatchView<T>) -> T {
        let (n, stride) = (b.n, b.stride);
        let na = self.net.output_dim();
        // Double DQN: the online net picks a* on s2 and the target net values it; plain DQN:
        // the target net does both.
        let (qt, q_pick) = if self.double {
            self.net.forward_no_grad_pair(
                (&self.target, &self.online),
                b.s2,
                n,
                stride,
                (&mut self.acts_t, &mut self.acts_s2),
            )
        } else {
            let qt = self
                .net
                .forward_no_grad(&self.target, b.s2, n, stride, &mut self.acts_t);
            (qt, qt)
        };
        self.a_star.clear();
        for k in 0..n {
            self.a_star.push(argmax_strided(q_pick, k, stride, na));
        }
        self.y.clear();
        for k in 0..n {
            let next = qt[self.a_star[k] * stride + k];
            self.y
                .push(b.r[k] + self.gamma * (T::one() - b.terminal[k]) * next);
        }
        let q = self
            .net
            .forward(&self.online, b.s, n, stride, &mut self.acts_s);
        self.q_taken.clear();
        self.td.clear();
        for k in 0..n {
            let v = q[b.a[k] * stride + k];
            self.q_taken.push(v);
            self.td.push(v - self.y[k]);
        }
        self.dtaken.resize(n, T::zero());
        let loss = mse(&self.q_taken, &self.y, b.w, n, &mut self.dtaken);
        self.dq.clear();
        self.dq.resize(na * stride, T::zero());
        for (k, (&a, &d)) in b.a[..n].iter().zip(&self.dtaken).enumerate() {
            self.dq[a * stride + k] = d;
        }
        self.net.backward(
            &self.online,
            b.s,
            &mut self.acts_s,
            &self.dq,
            stride,
            &mut self.grad,
        );
        if let Some(c) = self.grad_clip {
            clip_grad_norm(&mut self.grad, c);
        }
        self.adam.step(&mut self.online, &self.grad);
        loss
    }

    /// Soft target update θ⁻ ← θ⁻ + τ(θ − θ⁻).
    pub fn soft_update(&mut self, tau: T) {
        soft_update(&mut self.target, &self.online, tau);
    }

    /// Hard target update θ⁻ ← θ.
    pub(crate) fn sync_target(&mut self) {
        self.target.copy_from_slice(&self.online);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activations, padded};
    use crate::rng::Rng;

    /// Targets computed by hand from separate forward passes.
    fn targets(double: bool) -> (Vec<f64>, Vec<f64>) {
        let net = Mlp::new(&[3, 6, 2]).unwrap();
        let mut rng = Rng::new(4);
        let online: Vec<f64> = net.init(&mut rng);
        let target: Vec<f64> = net.init(&mut rng);
        let n = 5;
        let stride = padded(n);
        let mut s = vec![0.0; 3 * stride];
        let mut s2 = vec![0.0; 3 * stride];
        for v in s.iter_mut().chain(s2.iter_mut()) {
            *v = rng.uniform_range(-1.0, 1.0);
        }
        let a = vec![0, 1, 1, 0, 1];
        let r = vec![1.0, 0.5, -1.0, 0.0, 2.0];
        let term = vec![0.0, 1.0, 0.0, 0.0, 1.0];
        let mut l = QLearner::new(
            net.clone(),
            online.clone(),
            target.clone(),
            1e-3,
            0.9,
            double,
            None,
        );
        let view = BatchView {
            n,
            stride,
            s: &s,
            a: &a,
            r: &r,
            terminal: &term,
            s2: &s2,
            w: None,
        };
        l.update(&view);
        let mut acts = Activations::default();
        let qo = net.forward(&online, &s2, stride, &mut acts).to_vec();
        let qt = net.forward(&target, &s2, stride, &mut acts).to_vec();
        let want: Vec<f64> = (0..n)
            .map(|k| {
                let pick = |q: &[f64]| if q[stride + k] > q[k] { 1 } else { 0 };
                let next = if double {
                    qt[pick(&qo) * stride + k]
                } else {
                    qt[k].max(qt[stride + k])
                };
                r[k] + 0.9 * (1.0 - term[k]) * next
            })
            .collect();
        (l.y.clone(), want)
    }

    #[test]
    fn double_and_plain_dqn_targets() {
        let (got, want) = targets(true);
        assert_eq!(got, want);
        let (got, want) = targets(false);
        assert_eq!(got, want);
        // Terminal transitions do not bootstrap.
        assert_eq!(got[1], 0.5);
        assert_eq!(got[4], 2.0);
    }
}
