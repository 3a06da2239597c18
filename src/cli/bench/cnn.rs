//! The CNN figures: a Double-DQN update of the small and Nature CNNs, alternated with
//! the PyTorch peer.

use super::peers::{alternate, bench_peer_cnn};
use maces::stats::quantile;
use std::hint::black_box;
use std::time::Instant;

/// Milliseconds of one Double-DQN update of a CNN on (4, 84, 84) inputs at `batch`, one
/// thread: (median over `reps`). `nature` picks the Nature network, else the small one;
/// `bf16` runs its products in bfloat16 (`agent.precision = "bf16"`).
pub fn bench_cnn_update(nature: bool, bf16: bool, batch: usize, reps: usize) -> f64 {
    use maces::agent::{BatchView, QLearner};
    use maces::nn::{Cnn, Precision, padded};
    let net = if nature {
        Cnn::nature((4, 84, 84), 4)
    } else {
        Cnn::small((4, 84, 84), 4)
    };
    let net = match net {
        Ok(n) => n.with_precision(if bf16 {
            Precision::Bf16
        } else {
            Precision::F32
        }),
        Err(e) => unreachable!("fixed bench network shapes are valid: {e}"),
    };
    let mut rng = maces::rng::Rng::new(3);
    let online: Vec<f32> = net.init(&mut rng);
    let mut learner = QLearner::new(net.clone(), online.clone(), online, 2e-4, 0.97, true, None);
    let d = net.input_dim();
    let s: Vec<f32> = (0..batch * d)
        .map(|_| (rng.below(256) as f32) / 255.0)
        .collect();
    let s2: Vec<f32> = (0..batch * d)
        .map(|_| (rng.below(256) as f32) / 255.0)
        .collect();
    let a: Vec<usize> = (0..batch).map(|_| rng.below(4) as usize).collect();
    let r = vec![-0.01f32; batch];
    let term = vec![0.0f32; batch];
    let view = BatchView {
        n: batch,
        stride: padded(batch),
        s: &s,
        a: &a,
        r: &r,
        terminal: &term,
        s2: &s2,
        w: None,
    };
    let mut ms = Vec::new();
    learner.update(&view); // warm-up: workspace allocation
    for _ in 0..reps {
        let t = Instant::now();
        black_box(learner.update(&view));
        learner.soft_update(0.005);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    quantile(&ms, 0.5)
}

/// maces vs PyTorch CPU on one CNN update, measured in `rounds` alternating rounds so that
/// both see the same machine load (maces's figure per round the median of `reps` updates):
/// the medians of (maces ms, peer ms) and each round's ratio. With `bf16` maces runs
/// `agent.precision = "bf16"` and PyTorch its bf16 autocast.
pub fn compare_cnn_update(
    nature: bool,
    bf16: bool,
    rounds: usize,
    reps: usize,
) -> (f64, Result<f64, String>, Vec<f64>) {
    alternate(
        rounds,
        || bench_cnn_update(nature, bf16, 128, reps),
        || bench_peer_cnn(nature, bf16),
    )
}
