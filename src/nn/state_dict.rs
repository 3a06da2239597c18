//! Where each PyTorch state_dict tensor of a network lies in its flat parameter vector, so
//! that a saved MLP loads into `torch.nn.Sequential(Linear, ReLU, …)` and a CNN into
//! `Sequential(Conv2d, ReLU, …, Flatten, Linear, ReLU, Linear)`.
//!
//! Invariant: the slots of a network tile its parameter vector exactly, in order (the flat
//! layouts already hold each layer's weight `[out, in(, k, k)]` then its bias).

use super::{Cnn, Mlp};

/// One named tensor of a network: its state_dict name, shape and place in the flat vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSlot {
    /// State_dict name, e.g. `2.weight`.
    pub name: String,
    /// Shape as PyTorch holds it.
    pub shape: Vec<usize>,
    /// First index in the flat parameter vector.
    pub offset: usize,
}

impl TensorSlot {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// True for a tensor of no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The slot's index range in the flat vector.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.offset..self.offset + self.len()
    }
}

fn push(out: &mut Vec<TensorSlot>, prefix: &str, module: usize, weight: (Vec<usize>, usize)) {
    let (shape, offset) = weight;
    let bias = (vec![shape[0]], offset + shape.iter().product::<usize>());
    out.push(TensorSlot {
        name: format!("{prefix}{module}.weight"),
        shape,
        offset,
    });
    out.push(TensorSlot {
        name: format!("{prefix}{module}.bias"),
        shape: bias.0,
        offset: bias.1,
    });
}

impl Mlp {
    /// The state_dict of `Sequential(Linear, ReLU, Linear, …)`, names after `prefix`
    /// (`"0.weight"`, `"0.bias"`, `"2.weight"`, … with an empty prefix).
    pub fn state_dict(&self, prefix: &str) -> Vec<TensorSlot> {
        let mut out = Vec::new();
        for l in 0..self.n_layers() {
            let (w, _, i, o) = self.layer(l);
            push(&mut out, prefix, 2 * l, (vec![o, i], w));
        }
        out
    }
}

impl Cnn {
    /// The state_dict of `Sequential(Conv2d, ReLU, …, Flatten, Linear, ReLU, …, Linear)`,
    /// names after `prefix`.
    pub fn state_dict(&self, prefix: &str) -> Vec<TensorSlot> {
        let mut out = Vec::new();
        let mut module = 0;
        for (cin, cout, k, w) in self.conv_weights() {
            push(&mut out, prefix, module, (vec![cout, cin, k, k], w));
            module += 2;
        }
        module += 1; // Flatten
        for (nin, nout, w) in self.dense_weights() {
            push(&mut out, prefix, module, (vec![nout, nin], w));
            module += 2;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::ConvSpec;

    fn tiles(slots: &[TensorSlot], n: usize) {
        let mut at = 0;
        for s in slots {
            assert_eq!(s.offset, at, "{} starts where the last ended", s.name);
            at += s.len();
        }
        assert_eq!(at, n, "the slots cover every parameter");
    }

    #[test]
    fn mlp_slots_are_torch_sequential_names() {
        let m = Mlp::new(&[4, 16, 8, 2]).unwrap();
        let s = m.state_dict("");
        let names: Vec<&str> = s.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "0.weight", "0.bias", "2.weight", "2.bias", "4.weight", "4.bias"
            ]
        );
        assert_eq!(s[0].shape, [16, 4]);
        assert_eq!(s[4].shape, [2, 8]);
        tiles(&s, m.n_params());
    }

    #[test]
    fn cnn_slots_skip_the_flatten() {
        let c = ConvSpec::new;
        let net = Cnn::new((4, 36, 36), &[c(8, 8, 4), c(16, 4, 2)], &[32], 3).unwrap();
        let s = net.state_dict("q.");
        let names: Vec<&str> = s.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "q.0.weight",
                "q.0.bias",
                "q.2.weight",
                "q.2.bias",
                "q.5.weight",
                "q.5.bias",
                "q.7.weight",
                "q.7.bias"
            ]
        );
        assert_eq!(s[0].shape, [8, 4, 8, 8]);
        assert_eq!(s[2].shape, [16, 8, 4, 4]);
        // 36 → (36−8)/4+1 = 8 → (8−4)/2+1 = 3: 16·3·3 inputs to the first dense layer.
        assert_eq!(s[4].shape, [32, 144]);
        tiles(&s, net.n_params());
    }
}
