//! The CNN against finite differences, the f64 path and its own paths.
use super::*;

#[test]
fn nature_shapes() {
    let n = Cnn::nature((4, 84, 84), 4).unwrap();
    let c = &n.convs;
    assert_eq!((c[0].hout, c[1].hout, c[2].hout), (20, 9, 7));
    assert_eq!(n.dense[0].nin, 3136);
    assert!(Cnn::new((1, 4, 4), &[ConvSpec::new(1, 5, 1)], &[], 2).is_err());
    // Mnih et al. 2015's layers: 20·20·32 outputs of 4·8·8 inputs, 9·9·64 of 32·4·4,
    // 7·7·64 of 64·3·3, then 3136 → 512 → 4.
    assert_eq!(
        n.layer_macs(),
        vec![
            20 * 20 * 32 * 256,
            9 * 9 * 64 * 512,
            7 * 7 * 64 * 576,
            3136 * 512,
            512 * 4
        ]
    );
}

#[test]
fn gradient_matches_finite_differences() {
    let c = ConvSpec::new;
    // 3×3/2: kernel padded to 4 and an input row of zeros added; 2×2/1: positions
    // rounded up to 16. 4×4/2 on 11×11: the last input row and column are never read.
    finite_difference_check(Cnn::new((2, 9, 9), &[c(3, 3, 2), c(4, 2, 1)], &[5], 3).unwrap());
    finite_difference_check(Cnn::new((3, 11, 11), &[c(2, 4, 2), c(3, 3, 1)], &[], 2).unwrap());
}

#[test]
#[cfg_attr(
    not(all(target_arch = "x86_64", target_feature = "avx512f")),
    ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
)]
fn the_vector_scatter_equals_the_element_pairs_bit_for_bit() {
    let cpu = Avx512::detect().expect("built for AVX-512F, so this CPU has it");
    // Every layer of both nets (stride-2, stride-1 and flatten targets), outputs with
    // zeros of both signs, NaN and values either side of −bias; the untouched places of
    // the next input must stay as they were.
    let nets = [Cnn::nature((4, 84, 84), 4), Cnn::small((4, 36, 36), 4)];
    for net in nets.into_iter().map(Result::unwrap) {
        for (l, c) in net.convs.iter().enumerate() {
            let y: Vec<f32> = (0..c.cout * c.p)
                .map(|i| match i % 11 {
                    0 => -0.0,
                    1 => 0.0,
                    2 => f32::NAN,
                    k => (k as f32 - 6.0) * 0.37,
                })
                .collect();
            let bias: Vec<f32> = (0..c.cout)
                .map(|k| {
                    if k % 3 == 0 {
                        -0.0
                    } else {
                        k as f32 * 0.1 - 1.0
                    }
                })
                .collect();
            let len = net.next_len(l);
            let mut want = vec![7.5f32; len];
            c.fwd_pairs
                .scatter(&y, &mut want, |ch, v| (v + bias[ch]).max(0.0));
            let mut got = vec![7.5f32; len];
            let spans = (&c.fwd_spans.at[..], c.fwd_spans.step);
            scatter_bias_relu(cpu, &y, &mut got, spans, &bias);
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.to_bits(), w.to_bits(), "layer {l}, element {i}");
            }
        }
    }
}

#[test]
fn paired_no_grad_forward_equals_two_separate_passes() {
    let net = Cnn::small((4, 36, 36), 4).unwrap();
    let mut rng = Rng::new(5);
    let (pa, pb): (Vec<f32>, Vec<f32>) = (net.init(&mut rng), net.init(&mut rng));
    let x: Vec<f32> = (0..3 * net.input_dim())
        .map(|_| rng.below(256) as f32 / 255.0)
        .collect();
    let mut ws = CnnWork::default();
    let qa = net.forward(&pa, &x, 3, 8, &mut ws).to_vec();
    let qb = net.forward(&pb, &x, 3, 8, &mut ws).to_vec();
    let (mut wa, mut wb) = (CnnWork::default(), CnnWork::default());
    let (ra, rb) = net.forward_no_grad_pair((&pa, &pb), &x, 3, 8, (&mut wa, &mut wb));
    assert_eq!((ra, rb), (&qa[..], &qb[..]));
    assert_ne!(qa, qb);
}

/// One f32 forward and backward on the AVX-512 kernels and on gemm: outputs and
/// gradients agree to f32 rounding (the sums run in different orders).
fn kernels_agree_with_gemm(net: &Cnn) {
    assert!(
        Avx512::detect().is_some(),
        "built for AVX-512F, so this CPU has it"
    );
    let mut rng = Rng::new(11);
    let p: Vec<f32> = net.init(&mut rng);
    let (batch, stride) = (5, 8);
    let x: Vec<f32> = (0..batch * net.input_dim())
        .map(|_| rng.uniform_range(0.0, 1.0) as f32)
        .collect();
    let dy: Vec<f32> = (0..net.output_dim() * stride)
        .map(|i| {
            if i % stride < batch {
                rng.uniform_range(-1.0, 1.0) as f32
            } else {
                0.0
            }
        })
        .collect();
    let pass = |gemm_only: bool| {
        let mut ws = CnnWork {
            gemm_only,
            ..CnnWork::default()
        };
        let q = net.forward(&p, &x, batch, stride, &mut ws).to_vec();
        assert_eq!(ws.cpu.is_some(), !gemm_only);
        let mut g = vec![0.0f32; net.n_params()];
        net.backward(&p, &x, &mut ws, &dy, stride, &mut g);
        (q, g)
    };
    let ((qk, gk), (qg, gg)) = (pass(false), pass(true));
    for (what, a, b) in [("output", &qk, &qg), ("gradient", &gk, &gg)] {
        let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        for (i, (u, v)) in a.iter().zip(b.iter()).enumerate() {
            assert!(
                (u - v).abs() <= 1e-5 * scale,
                "{what}[{i}]: kernel {u}, gemm {v} (scale {scale})"
            );
        }
    }
}

#[test]
#[cfg_attr(
    not(all(target_arch = "x86_64", target_feature = "avx512f")),
    ignore = "needs a build for a CPU with AVX-512F (target-cpu=native on one)"
)]
fn avx512_kernels_agree_with_gemm_on_every_layer_shape() {
    let c = ConvSpec::new;
    // Channel counts off the 8-row blocks, positions off the 16-lane vectors, strides
    // 1, 2 and 4, kernels padded to the stride, and the shipped small net.
    kernels_agree_with_gemm(&Cnn::new((2, 9, 9), &[c(3, 3, 2), c(4, 2, 1)], &[5], 3).unwrap());
    kernels_agree_with_gemm(&Cnn::new((3, 23, 23), &[c(11, 5, 2), c(9, 3, 1)], &[], 2).unwrap());
    kernels_agree_with_gemm(&Cnn::small((4, 36, 36), 4).unwrap());
}

fn finite_difference_check(net: Cnn) {
    let mut rng = Rng::new(3);
    let p: Vec<f64> = net.init(&mut rng);
    let batch = 3;
    let stride = 8;
    let x: Vec<f64> = (0..batch * net.input_dim())
        .map(|_| rng.uniform_range(0.0, 1.0))
        .collect();
    let na = net.output_dim();
    let a = [0usize, 2 % na, 1];
    let y = [0.3, -0.2, 0.5];
    let loss = |p: &[f64]| {
        let mut ws = CnnWork::default();
        let q = net.forward(p, &x, batch, stride, &mut ws);
        (0..batch)
            .map(|n| (q[a[n] * stride + n] - y[n]).powi(2))
            .sum::<f64>()
            / batch as f64
    };
    let mut ws = CnnWork::default();
    let q = net.forward(&p, &x, batch, stride, &mut ws).to_vec();
    let mut dy = vec![0.0; na * stride];
    for n in 0..batch {
        dy[a[n] * stride + n] = 2.0 * (q[a[n] * stride + n] - y[n]) / batch as f64;
    }
    let mut g = vec![0.0; net.n_params()];
    net.backward(&p, &x, &mut ws, &dy, stride, &mut g);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for k in 0..net.n_params() {
        let mut pp = p.clone();
        pp[k] += h;
        let lp = loss(&pp);
        pp[k] -= 2.0 * h;
        let lm = loss(&pp);
        let fd = (lp - lm) / (2.0 * h);
        worst = worst.max((fd - g[k]).abs() / (1e-7 + fd.abs().max(g[k].abs())));
    }
    assert!(worst < 1e-4, "worst relative gradient error {worst}");
}
