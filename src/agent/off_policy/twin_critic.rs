//! Twin Q critics (TD3, SAC): two networks of one shape over `[s | a]`, their target
//! copies, one Adam over both (as Stable-Baselines3's single critic optimiser), and what
//! both learners ask of them: the clipped double-Q target min(Q₁′, Q₂′), a regression step
//! toward a target, and dQ/da for the actor.
//!
//! Invariant: parameters are held `[Q₁ | Q₂]` in one flat vector (the targets likewise), so
//! one Adam step and one Polyak move cover both, in PyTorch's parameter order.

use crate::nn::TensorSlot;
use crate::nn::{Activations, Adam, Mlp, Real, polyak_update};

/// Which online critic the actor's loss reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    /// Q₁ only (TD3).
    First,
    /// min(Q₁, Q₂) per sample (SAC); the gradient flows to the smaller one.
    Min,
}

/// Two critics, their targets and their optimiser.
#[derive(Debug, Clone)]
pub struct TwinCritic<T> {
    /// The shape of each critic: `[obs + act, hidden…, 1]`.
    pub net: Mlp,
    /// `[Q₁ | Q₂]` parameters.
    pub params: Vec<T>,
    /// `[Q₁′ | Q₂′]` target parameters.
    pub target: Vec<T>,
    opt: Adam<T>,
    ws: TwinWork<T>,
}

#[derive(Debug, Clone, Default)]
struct TwinWork<T> {
    acts: [Activations<T>; 2],
    dq: Vec<T>,
    grad: Vec<T>,
    dx: [Vec<T>; 2],
    q: Vec<T>,
    /// Per sample: the gradient flows to Q₂.
    second: Vec<bool>,
}

impl<T: Real> TwinCritic<T> {
    /// Critics of shape `net` with parameters `params` (`[Q₁ | Q₂]`; targets start equal),
    /// optimised by Adam at `lr`.
    pub fn new(net: Mlp, params: Vec<T>, lr: f64) -> Self {
        debug_assert_eq!(params.len(), 2 * net.n_params());
        TwinCritic {
            opt: Adam::new(params.len(), lr),
            target: params.clone(),
            params,
            net,
            ws: TwinWork::default(),
        }
    }

    /// Parameters of one critic.
    pub fn half(&self) -> usize {
        self.net.n_params()
    }

    /// The optimiser's state.
    pub fn optimiser(&self) -> &Adam<T> {
        &self.opt
    }

    /// Replaces parameters, targets and optimiser (a checkpoint the caller has checked
    /// for size).
    pub fn restore(&mut self, params: Vec<T>, target: Vec<T>, opt: Adam<T>) {
        (self.params, self.target, self.opt) = (params, target, opt);
    }

    /// The state_dict slots of both critics: `{prefix}qf0.*` then `{prefix}qf1.*`.
    pub fn state_dict(&self, prefix: &str) -> Vec<TensorSlot> {
        let mut slots = self.net.state_dict(&format!("{prefix}qf0."));
        for mut s in self.net.state_dict(&format!("{prefix}qf1.")) {
            s.offset += self.half();
            slots.push(s);
        }
        slots
    }

    /// min(Q₁′(x), Q₂′(x)) per sample for `x` = `[s′ | a′]` (`[in][stride]`), first `n` lanes.
    pub fn target_min(&mut self, x: &[T], n: usize, stride: usize) -> &[T] {
        let h = self.half();
        let ws = &mut self.ws;
        let [a0, a1] = &mut ws.acts;
        let q1 = self.net.forward(&self.target[..h], x, stride, a0);
        let q2 = self.net.forward(&self.target[h..], x, stride, a1);
        ws.q.clear();
        ws.q.extend(q1[..n].iter().zip(&q2[..n]).map(|(a, b)| a.min(*b)));
        &ws.q
    }

    /// One Adam step on `scale · Σᵢ mean((Qᵢ(x) − y)²)` over the first `n` lanes; returns
    /// that loss before the step.
    pub fn regress(&mut self, x: &[T], y: &[T], n: usize, stride: usize, scale: T) -> T {
        let h = self.half();
        let inv_n = T::one() / T::from(n).unwrap_or_else(T::one);
        let ws = &mut self.ws;
        ws.grad.clear();
        ws.grad.resize(2 * h, T::zero());
        let mut loss = T::zero();
        for k in 0..2 {
            let p = &self.params[k * h..(k + 1) * h];
            let q = self.net.forward(p, x, stride, &mut ws.acts[k]);
            ws.dq.clear();
            ws.dq.resize(stride, T::zero());
            let mut sq = T::zero();
            for ((dq, q), y) in ws.dq.iter_mut().zip(&q[..n]).zip(&y[..n]) {
                let e = *q - *y;
                sq = sq + e * e;
                *dq = scale * (e + e) * inv_n;
            }
            loss = loss + sq * inv_n;
            self.net.backward(
                p,
                x,
                &mut ws.acts[k],
                &ws.dq,
                &mut ws.grad[k * h..(k + 1) * h],
            );
        }
        self.opt.step(&mut self.params, &ws.grad);
        loss * scale
    }

    /// The picked online Q of each sample of `x` (`[s | a]`, first `n` lanes) and
    /// d(`dq` · Σ Q_picked)/dx (`[in][stride]`, zero in padding lanes).
    pub fn input_grad(
        &mut self,
        x: &[T],
        n: usize,
        stride: usize,
        pick: Pick,
        dq: T,
    ) -> (&[T], &[T]) {
        let h = self.half();
        let ws = &mut self.ws;
        let used = if pick == Pick::First { 1 } else { 2 };
        for k in 0..used {
            self.net
                .forward(&self.params[k * h..(k + 1) * h], x, stride, &mut ws.acts[k]);
        }
        // Which critic each sample's gradient flows to (0 or 1).
        let q1 = ws.acts[0].output();
        ws.q.clear();
        ws.second.clear();
        ws.second.resize(n, false);
        if used == 2 {
            let q2 = ws.acts[1].output();
            for ((s, a), b) in ws.second.iter_mut().zip(q1).zip(q2) {
                // torch.min picks the first of equal values.
                *s = b < a;
                ws.q.push(if *s { *b } else { *a });
            }
        } else {
            ws.q.extend_from_slice(&q1[..n]);
        }
        for k in 0..used {
            ws.dq.clear();
            ws.dq.resize(stride, T::zero());
            for (d, second) in ws.dq.iter_mut().zip(&ws.second) {
                if *second == (k == 1) {
                    *d = dq;
                }
            }
            let [d0, d1] = &mut ws.dx;
            let dx = if k == 0 { d0 } else { d1 };
            self.net.input_grad(
                &self.params[k * h..(k + 1) * h],
                x,
                &mut ws.acts[k],
                &ws.dq,
                dx,
            );
        }
        if used == 2 {
            let [d0, d1] = &mut ws.dx;
            for (a, b) in d0.iter_mut().zip(d1.iter()) {
                *a = *a + *b;
            }
        }
        (&ws.q, &ws.dx[0])
    }

    /// θ′ ← (1 − τ)θ′ + τθ for both critics.
    pub fn polyak(&mut self, tau: T) {
        polyak_update(&mut self.target, &self.params, tau);
    }
}
