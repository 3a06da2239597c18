//! SEAC's side of actor-critic and A2C (Christianos, Schäfer and Albrecht, NeurIPS 2020):
//! each agent learns from its own rollout and, importance-weighted, from every peer's, as
//! the authors' `seac/a2c.py` does:
//!
//! L_i = L_A2C(own) + λ Σ_k mean(−w log π_i(a|s) (R_k − V_i(s))) + λ·vf Σ_k mean(w (R_k − V_i(s))²),
//! w = π_i(a|s) / (π_k(a|s) + 10⁻⁷), detached; R_k are the peer's own returns (from its V),
//! and the entropy bonus is on the agent's own steps only.

use super::update::{Head, PgActions, PgBatch, PgCoefs, pg_gradient};
use super::{PgAgent, PgAlgorithm};
use crate::agent::on_policy::{Rollout, RolloutSharer, SharedRollout};
use crate::nn::clip_grad_norm;

impl PgAgent {
    /// log π(a|s) of every step of `r` under the current policy.
    fn rollout_log_probs(&mut self, r: &SharedRollout) -> Vec<f32> {
        self.log_probs(&r.obs, r.stride, r.n, &r.discrete, &r.continuous)
    }

    /// The gradient of one rollout's loss (`weights`: per-step weights) added to `acc`;
    /// returns its loss.
    fn add_gradient(
        &mut self,
        r: &SharedRollout,
        weights: Option<&[f32]>,
        coefs: &PgCoefs,
        acc: &mut [f32],
    ) -> f32 {
        let b = PgBatch {
            obs: &r.obs,
            stride: r.stride,
            n: r.n,
            actions: match self.nets.head {
                Head::Categorical(_) => PgActions::Discrete(&r.discrete),
                Head::Gaussian(_) => PgActions::Continuous(&r.continuous),
            },
            returns: &r.returns,
            sample_weights: weights,
        };
        let l = pg_gradient(
            &self.nets,
            &self.params,
            &b,
            coefs,
            &mut self.ws,
            &mut self.grad,
        );
        acc.iter_mut().zip(&self.grad).for_each(|(a, g)| *a += *g);
        l.total(coefs)
    }
}

impl RolloutSharer for PgAgent {
    fn hold_updates(&mut self) -> bool {
        let fits = matches!(
            self.cfg.algorithm,
            PgAlgorithm::ActorCritic | PgAlgorithm::A2c
        );
        self.hold = fits;
        fits
    }

    fn rollout_ready(&self) -> bool {
        self.rolls[0].len() >= self.cfg.n_steps
    }

    fn shared_rollout(&mut self) -> SharedRollout {
        let (sel, returns) = self.a2c_targets();
        let (obs, stride, discrete, continuous) = self.gather(&sel);
        let mut r = SharedRollout {
            obs,
            stride,
            n: sel.len(),
            discrete,
            continuous,
            returns,
            log_probs: Vec::new(),
        };
        r.log_probs = self.rollout_log_probs(&r);
        r
    }

    fn learn_with_peers(&mut self, own: &SharedRollout, peers: &[&SharedRollout], coef: f64) {
        let coefs = self.coefs();
        let mut acc = vec![0.0f32; self.nets.n_params()];
        let mut loss = self.add_gradient(own, None, &coefs, &mut acc);
        let peer_coefs = PgCoefs {
            ent_coef: 0.0,
            ..coefs
        };
        for p in peers {
            let mine = self.rollout_log_probs(p);
            let w: Vec<f32> = mine
                .iter()
                .zip(&p.log_probs)
                .map(|(m, b)| coef as f32 * (m.exp() / (b.exp() + 1e-7)))
                .collect();
            loss += self.add_gradient(p, Some(&w), &peer_coefs, &mut acc);
        }
        self.grad = acc;
        if let Some(m) = self.cfg.max_grad_norm {
            clip_grad_norm(&mut self.grad, m as f32);
        }
        self.opt.step(&mut self.params, &self.grad);
        self.updates += 1;
        self.last_loss = loss;
        self.rolls.iter_mut().for_each(Rollout::clear);
    }
}
