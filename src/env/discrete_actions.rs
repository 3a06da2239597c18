//! Discretized actions: a continuous (`Box`) action space seen as `Discrete(kᵈ)`, so tabular
//! learners and DQN can act in continuous-action environments.
//!
//! Invariant: index i names the action whose dimension j takes the value number
//! (i / k^(d−1−j)) mod k of k evenly spaced values from low[j] to high[j] (row-major, the
//! last dimension fastest); both ends are always reachable.

use super::{Action, Env, Space, Step};

/// Errors wrapping an environment's actions.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DiscretizeActionsError {
    /// The action space is not a box with finite bounds.
    #[error("discretizing actions needs a Box action space with finite bounds, not {0:?}")]
    NotABox(Space),
    /// Too few or too many values.
    #[error("{k} values per dimension over {dims} dimensions: need k ≥ 2 and at most 1e6 actions")]
    Size {
        /// Values per dimension.
        k: usize,
        /// Action dimensions.
        dims: usize,
    },
}

/// Wraps `inner` so that its `Box` actions are chosen among `k` values per dimension.
#[derive(Debug, Clone)]
pub struct DiscreteActions<E> {
    inner: E,
    k: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    n: usize,
    buf: Vec<f32>,
}

impl<E: Env> DiscreteActions<E> {
    /// `k` evenly spaced values per action dimension, ends included.
    pub fn new(inner: E, k: usize) -> Result<Self, DiscretizeActionsError> {
        let space = inner.action_space();
        let Space::Box { low, high, .. } = &space else {
            return Err(DiscretizeActionsError::NotABox(space));
        };
        if low.iter().chain(high.iter()).any(|x| !x.is_finite()) || low.is_empty() {
            return Err(DiscretizeActionsError::NotABox(space.clone()));
        }
        let dims = low.len();
        let n = (k as u64)
            .checked_pow(dims as u32)
            .filter(|n| k >= 2 && *n <= 1_000_000);
        let Some(n) = n else {
            return Err(DiscretizeActionsError::Size { k, dims });
        };
        Ok(DiscreteActions {
            k,
            low: low.clone(),
            high: high.clone(),
            n: n as usize,
            buf: vec![0.0; dims],
            inner,
        })
    }
    /// The continuous action that index `i` stands for.
    pub fn values(&self, i: usize) -> Vec<f32> {
        let mut out = vec![0.0; self.low.len()];
        self.decode(i, &mut out);
        out
    }
    fn decode(&self, i: usize, out: &mut [f32]) {
        let mut rest = i.min(self.n - 1);
        for j in (0..self.low.len()).rev() {
            let v = rest % self.k;
            rest /= self.k;
            let t = v as f32 / (self.k - 1) as f32;
            out[j] = if v + 1 == self.k {
                self.high[j]
            } else {
                self.low[j] + t * (self.high[j] - self.low[j])
            };
        }
    }
    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }
}

impl<E: Env> Env for DiscreteActions<E> {
    fn picture(&self) -> Option<crate::image::Image> {
        self.inner.picture()
    }
    crate::state::wrapper_state!("DiscreteActions"; buf);

    fn observation_space(&self) -> Space {
        self.inner.observation_space()
    }
    fn action_space(&self) -> Space {
        Space::Discrete(self.n)
    }
    fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: Action<'_>) -> Step<'_> {
        let mut buf = std::mem::take(&mut self.buf);
        self.decode(action.index(), &mut buf);
        self.buf = buf;
        self.inner.step(Action::Continuous(&self.buf))
    }
    fn obs(&self) -> &[f32] {
        self.inner.obs()
    }
    fn info(&self) -> super::EnvInfo {
        self.inner.info()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Observes the last action it was given.
    struct Echo {
        last: Vec<f32>,
    }

    impl Env for Echo {
        fn observation_space(&self) -> Space {
            Space::vector(vec![-2.0, 0.0], vec![2.0, 1.0])
        }
        fn action_space(&self) -> Space {
            Space::vector(vec![-2.0, 0.0], vec![2.0, 1.0])
        }
        fn reset(&mut self, _seed: Option<u64>) -> &[f32] {
            &self.last
        }
        fn step(&mut self, action: Action<'_>) -> Step<'_> {
            let Action::Continuous(v) = action else {
                panic!("the wrapper sends continuous actions")
            };
            self.last = v.to_vec();
            Step {
                obs: &self.last,
                reward: 0.0,
                terminated: false,
                truncated: false,
            }
        }
        fn obs(&self) -> &[f32] {
            &self.last
        }
    }

    #[test]
    fn indices_map_to_evenly_spaced_values_with_both_ends() {
        let mut e = DiscreteActions::new(
            Echo {
                last: vec![0.0, 0.0],
            },
            3,
        )
        .expect("box");
        assert_eq!(e.action_space(), Space::Discrete(9));
        let expect = [
            [-2.0, 0.0],
            [-2.0, 0.5],
            [-2.0, 1.0],
            [0.0, 0.0],
            [0.0, 0.5],
            [0.0, 1.0],
            [2.0, 0.0],
            [2.0, 0.5],
            [2.0, 1.0],
        ];
        for (i, want) in expect.iter().enumerate() {
            assert_eq!(e.step(Action::Discrete(i)).obs, want, "index {i}");
        }
    }

    #[test]
    fn discrete_and_unbounded_spaces_are_refused() {
        struct Disc;
        impl Env for Disc {
            fn observation_space(&self) -> Space {
                Space::Discrete(2)
            }
            fn action_space(&self) -> Space {
                Space::Discrete(2)
            }
            fn reset(&mut self, _: Option<u64>) -> &[f32] {
                &[0.0]
            }
            fn step(&mut self, _: Action<'_>) -> Step<'_> {
                Step {
                    obs: &[0.0],
                    reward: 0.0,
                    terminated: true,
                    truncated: false,
                }
            }
            fn obs(&self) -> &[f32] {
                &[0.0]
            }
        }
        assert!(matches!(
            DiscreteActions::new(Disc, 3),
            Err(DiscretizeActionsError::NotABox(_))
        ));
        assert!(matches!(
            DiscreteActions::new(Echo { last: vec![] }, 1),
            Err(DiscretizeActionsError::Size { .. })
        ));
    }
}
