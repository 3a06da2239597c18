//! The CNN against finite differences, the f64 path and its own paths.
use super::*;
use crate::nn::bf16;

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

/// A feature-major output gradient `[out][stride]`, U(−1, 1) in the `batch` used lanes.
fn output_gradient(net: &Cnn, rng: &mut Rng, (batch, stride): (usize, usize)) -> Vec<f32> {
    (0..net.output_dim() * stride)
        .map(|i| {
            if i % stride < batch {
                rng.uniform_range(-1.0, 1.0) as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// One f32 forward and backward pass of `net`, on the AVX-512 kernels where the CPU has
/// them (else, and with `gemm_only`, on gemm): the output and the gradient.
fn forward_backward(
    net: &Cnn,
    p: &[f32],
    x: &[f32],
    dy: &[f32],
    (batch, stride): (usize, usize),
    gemm_only: bool,
) -> (Vec<f32>, Vec<f32>) {
    let mut ws = CnnWork {
        gemm_only,
        ..CnnWork::default()
    };
    let q = net.forward(p, x, batch, stride, &mut ws).to_vec();
    assert_eq!(
        ws.cpu.is_some(),
        !gemm_only && Avx512::detect().is_some(),
        "the pass took the path asked for"
    );
    let mut g = vec![0.0f32; net.n_params()];
    net.backward(p, x, &mut ws, dy, stride, &mut g);
    (q, g)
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
    let dy = output_gradient(net, &mut rng, (batch, stride));
    let pass = |gemm_only| forward_backward(net, &p, &x, &dy, (batch, stride), gemm_only);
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

/// The software reference of a bf16 pass (see `bf16`): a direct NCHW loop over one sample
/// at a time, every operand of a product rounded to bf16, every sum in f32 in loop order.
/// Returns the feature-major output `[out][stride]` and the gradient of `Σ dy · output`.
fn bf16_reference(
    net: &Cnn,
    p: &[f32],
    x: &[f32],
    (batch, stride): (usize, usize),
    dy: &[f32],
) -> (Vec<f32>, Vec<f32>) {
    let r = bf16::round;
    let na = net.output_dim();
    let mut q = vec![0.0f32; na * stride];
    let mut grad = vec![0.0f32; net.n_params()];
    let d = net.input_dim();
    for n in 0..batch {
        // Forward: each layer's (rounded) input and shape, then the output.
        let mut acts: Vec<(Vec<f32>, (usize, usize, usize))> = Vec::new();
        let mut a: Vec<f32> = x[n * d..(n + 1) * d].iter().map(|&v| r(v)).collect();
        let (mut ch, mut h, mut w) = net.input;
        for c in &net.convs {
            let (ho, wo) = (c.hout, c.wout);
            let mut out = vec![0.0f32; c.cout * ho * wo];
            for co in 0..c.cout {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut s = 0.0f32;
                        for ci in 0..ch {
                            for ky in 0..c.k {
                                for kx in 0..c.k {
                                    let wi = c.w + ((co * ch + ci) * c.k + ky) * c.k + kx;
                                    let xi = (ci * h + oy * c.s + ky) * w + ox * c.s + kx;
                                    s = r(p[wi]).mul_add(a[xi], s);
                                }
                            }
                        }
                        out[(co * ho + oy) * wo + ox] = r((s + r(p[c.b + co])).max(0.0));
                    }
                }
            }
            acts.push((std::mem::replace(&mut a, out), (ch, h, w)));
            (ch, h, w) = (c.cout, ho, wo);
        }
        let nd = net.dense.len();
        for (j, dl) in net.dense.iter().enumerate() {
            let mut out = vec![0.0f32; dl.nout];
            for (o, y) in out.iter_mut().enumerate() {
                let mut s = 0.0f32;
                for (i, v) in a.iter().enumerate() {
                    s = r(p[dl.w + o * dl.nin + i]).mul_add(*v, s);
                }
                *y = s + r(p[dl.b + o]);
                if j + 1 < nd {
                    *y = r(y.max(0.0));
                }
            }
            acts.push((std::mem::replace(&mut a, out), (dl.nin, 1, 1)));
        }
        for (k, v) in a.iter().enumerate() {
            q[k * stride + n] = *v;
        }
        // Backward: the output gradient rounded at each layer, then masked by ReLU'.
        let mut g: Vec<f32> = (0..na).map(|k| dy[k * stride + n]).collect();
        for (j, dl) in net.dense.iter().enumerate().rev() {
            let input = &acts[net.convs.len() + j].0;
            let gr: Vec<f32> = g.iter().map(|&v| r(v)).collect();
            let mut gin = vec![0.0f32; dl.nin];
            for (o, go) in gr.iter().enumerate() {
                for (i, v) in input.iter().enumerate() {
                    grad[dl.w + o * dl.nin + i] = go.mul_add(*v, grad[dl.w + o * dl.nin + i]);
                    gin[i] = go.mul_add(r(p[dl.w + o * dl.nin + i]), gin[i]);
                }
                grad[dl.b + o] += go;
            }
            for (gi, v) in gin.iter_mut().zip(input) {
                if *v <= 0.0 {
                    *gi = 0.0;
                }
            }
            g = gin;
        }
        for (l, c) in net.convs.iter().enumerate().rev() {
            let (input, (ch, h, w)) = &acts[l];
            let (ch, h, w) = (*ch, *h, *w);
            let gr: Vec<f32> = g.iter().map(|&v| r(v)).collect();
            let mut gin = vec![0.0f32; ch * h * w];
            for co in 0..c.cout {
                for oy in 0..c.hout {
                    for ox in 0..c.wout {
                        let go = gr[(co * c.hout + oy) * c.wout + ox];
                        grad[c.b + co] += go;
                        for ci in 0..ch {
                            for ky in 0..c.k {
                                for kx in 0..c.k {
                                    let wi = c.w + ((co * ch + ci) * c.k + ky) * c.k + kx;
                                    let xi = (ci * h + oy * c.s + ky) * w + ox * c.s + kx;
                                    grad[wi] = go.mul_add(input[xi], grad[wi]);
                                    gin[xi] = go.mul_add(r(p[wi]), gin[xi]);
                                }
                            }
                        }
                    }
                }
            }
            for (gi, v) in gin.iter_mut().zip(input) {
                if *v <= 0.0 {
                    *gi = 0.0;
                }
            }
            g = gin;
        }
    }
    (q, grad)
}

/// ‖a − b‖ / ‖b‖.
fn relative_distance(a: &[f32], b: &[f32]) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (u, v) in a.iter().zip(b) {
        num += f64::from(u - v).powi(2);
        den += f64::from(*v).powi(2);
    }
    (num / den.max(f64::MIN_POSITIVE)).sqrt()
}

#[test]
fn bf16_passes_match_the_software_reference_on_every_path() {
    let c = ConvSpec::new;
    // The shipped small net on its own shape, odd shapes off the 8-row blocks and the
    // 16-lane vectors, and a net wide enough (64 channels) for the channel-wide tiles.
    let nets = [
        Cnn::small((4, 36, 36), 4).unwrap(),
        Cnn::new((3, 23, 23), &[c(11, 5, 2), c(9, 3, 1)], &[7], 3).unwrap(),
        Cnn::new((2, 12, 12), &[c(64, 4, 2), c(64, 3, 1)], &[], 2).unwrap(),
    ];
    for (k, net) in nets.into_iter().enumerate() {
        let mut rng = Rng::new(21 + k as u64);
        let p: Vec<f32> = net.init(&mut rng);
        let (batch, stride) = (3, 8);
        let x: Vec<f32> = (0..batch * net.input_dim())
            .map(|_| rng.below(256) as f32 / 255.0)
            .collect();
        let dy = output_gradient(&net, &mut rng, (batch, stride));
        let (q_ref, g_ref) = bf16_reference(&net, &p, &x, (batch, stride), &dy);
        let pass =
            |net: &Cnn, gemm_only| forward_backward(net, &p, &x, &dy, (batch, stride), gemm_only);
        let bf = net.clone().with_precision(Precision::Bf16);
        // Both the AVX-512 kernels (where the CPU has them) and the gemm path.
        for gemm_only in [false, true] {
            let (q, g) = pass(&bf, gemm_only);
            let (dq, dg) = (relative_distance(&q, &q_ref), relative_distance(&g, &g_ref));
            assert!(
                dq < 1e-6 && dg < 1e-6,
                "net {k}, gemm_only {gemm_only}: bf16 output {dq:e}, gradient {dg:e} from the reference"
            );
        }
        // And f32 is measurably not bf16: the reference tells them apart.
        let (q, g) = pass(&net, false);
        let (dq, dg) = (relative_distance(&q, &q_ref), relative_distance(&g, &g_ref));
        assert!(
            dq > 1e-4 && dg > 1e-3,
            "net {k}: the f32 pass is as close to the bf16 reference as bf16 ({dq:e}, {dg:e})"
        );
        eprintln!("net {k}: f32 from the bf16 reference: output {dq:e}, gradient {dg:e}");
    }
}

#[test]
fn bf16_is_reproducible_and_its_paired_pass_equals_two_passes() {
    let net = Cnn::small((4, 36, 36), 4)
        .unwrap()
        .with_precision(Precision::Bf16);
    let mut rng = Rng::new(9);
    let (pa, pb): (Vec<f32>, Vec<f32>) = (net.init(&mut rng), net.init(&mut rng));
    let x: Vec<f32> = (0..3 * net.input_dim())
        .map(|_| rng.below(256) as f32 / 255.0)
        .collect();
    let mut ws = CnnWork::default();
    let qa = net.forward(&pa, &x, 3, 8, &mut ws).to_vec();
    let qb = net.forward(&pb, &x, 3, 8, &mut ws).to_vec();
    assert_eq!(net.forward(&pa, &x, 3, 8, &mut ws), &qa[..]);
    let (mut wa, mut wb) = (CnnWork::default(), CnnWork::default());
    let (ra, rb) = net.forward_no_grad_pair((&pa, &pb), &x, 3, 8, (&mut wa, &mut wb));
    assert_eq!((ra, rb), (&qa[..], &qb[..]));
}
