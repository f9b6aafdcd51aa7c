//! Unit tests of the MLP (`super`).

use super::*;

#[test]
fn fast_tanh_is_accurate() {
    let mut worst = 0.0f32;
    for i in -20000..=20000 {
        let x = i as f32 * 1e-3;
        worst = worst.max((fast_tanh(x) - x.tanh()).abs());
    }
    assert!(worst < 1e-6, "worst {worst}");
    assert_eq!(fast_tanh(50.0), fast_tanh(8.0));
    assert!((fast_tanh(50.0) - 1.0).abs() < 1e-6);
}

fn cfg(act: Activation, ln: bool) -> MlpConfig {
    MlpConfig {
        input_dim: 5,
        hidden: vec![7, 6],
        output_dim: 4,
        activation: act,
        layer_norm: ln,
    }
}

/// Masked MSE of the network on `x` against `t` (f64 sum of squares).
fn loss(mlp: &Mlp, x: &[f32], rows: usize, t: &[f32], mask: &[f32]) -> f64 {
    loss_with(mlp, x, rows, t, mask, None)
}

/// [`loss`] with a dropout mask (the same mask on every call).
fn loss_with(
    mlp: &Mlp,
    x: &[f32],
    rows: usize,
    t: &[f32],
    mask: &[f32],
    dropout: Option<Dropout>,
) -> f64 {
    let mut ws = Workspace::default();
    let y = mlp.forward_train(x, rows, &mut ws, dropout);
    y.iter()
        .zip(t)
        .zip(mask)
        .map(|((a, b), m)| *m as f64 * ((*a - *b) as f64).powi(2))
        .sum()
}

fn grad_check(act: Activation, ln: bool, h: f32, seed: u64) {
    grad_check_with(act, ln, h, seed, None)
}

fn grad_check_with(act: Activation, ln: bool, h: f32, seed: u64, dropout: Option<Dropout>) {
    let mut mlp = Mlp::new(cfg(act, ln), seed).unwrap();
    // Non-trivial LayerNorm affine parameters.
    if ln {
        let tensors = mlp.tensors().to_vec();
        for (k, t) in tensors.iter().enumerate() {
            if t.shape.len() == 1 && t.name.starts_with("net.1.") {
                for (j, v) in mlp.params_mut()[t.range()].iter_mut().enumerate() {
                    *v += 0.3 * (((j + k) % 5) as f32 - 2.0) / 2.0;
                }
            }
        }
    }
    let rows = 3;
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let x: Vec<f32> = (0..rows * 5).map(|_| rng.random_range(-1.5..1.5)).collect();
    let t: Vec<f32> = (0..rows * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mask: Vec<f32> = (0..rows * 4)
        .map(|i| if i % 5 == 3 { 0.0 } else { 1.0 })
        .collect();
    // analytic
    let mut ws = Workspace::default();
    let y = mlp.forward_train(&x, rows, &mut ws, dropout).to_vec();
    if act == Activation::Relu {
        // no pre-activation near the kink, or the finite difference is meaningless
        for p in ws.pre.iter() {
            for v in p {
                assert!(
                    v.abs() > 20.0 * h,
                    "seed {seed}: pre-activation {v} too close to the ReLU kink"
                );
            }
        }
    }
    let dy: Vec<f32> = y
        .iter()
        .zip(&t)
        .zip(&mask)
        .map(|((a, b), m)| 2.0 * m * (a - b))
        .collect();
    let mut grad = vec![0.0; mlp.num_params()];
    mlp.backward(&x, rows, &dy, &mut ws, &mut grad);
    // numeric, every parameter
    for tensor in mlp.tensors().to_vec() {
        for i in tensor.range() {
            let orig = mlp.params()[i];
            mlp.params_mut()[i] = orig + h;
            let lp = loss_with(&mlp, &x, rows, &t, &mask, dropout);
            mlp.params_mut()[i] = orig - h;
            let lm = loss_with(&mlp, &x, rows, &t, &mask, dropout);
            mlp.params_mut()[i] = orig;
            let num = (lp - lm) / (2.0 * h as f64);
            let ana = grad[i] as f64;
            let tol = 2e-3 + 1e-2 * num.abs().max(ana.abs());
            assert!(
                (num - ana).abs() <= tol,
                "{act:?} ln={ln} {} [{}]: analytic {ana} numeric {num}",
                tensor.name,
                i - tensor.offset
            );
        }
    }
}

#[test]
fn gradient_check_linear_relu() {
    // seed chosen so that no ReLU input lies within 20 h of zero (asserted)
    let seed = (0..200)
        .find(|&s| {
            let mlp = Mlp::new(cfg(Activation::Relu, false), s).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(s + 100);
            let x: Vec<f32> = (0..15).map(|_| rng.random_range(-1.5..1.5)).collect();
            let mut ws = Workspace::default();
            mlp.forward(&x, 3, &mut ws);
            ws.pre
                .iter()
                .all(|p| p.iter().all(|v| v.abs() > 20.0 * 1e-3))
        })
        .expect("a seed without near-kink pre-activations");
    grad_check(Activation::Relu, false, 1e-3, seed);
}

#[test]
fn gradient_check_gelu() {
    grad_check(Activation::Gelu, false, 1e-2, 1);
}

#[test]
fn gradient_check_tanh() {
    grad_check(Activation::Tanh, false, 1e-2, 2);
}

#[test]
fn gradient_check_layer_norm() {
    grad_check(Activation::Tanh, true, 1e-2, 3);
    grad_check(Activation::Gelu, true, 1e-2, 4);
}

#[test]
fn gradient_check_through_dropout() {
    // p = 0.4 over 3 rows × (7 + 6) units drops some and keeps some of
    // each layer (asserted), so both branches of the mask are checked
    let drop = Dropout {
        p: 0.4,
        key: 11,
        first_row: 5,
    };
    let mlp = Mlp::new(cfg(Activation::Tanh, false), 2).unwrap();
    let mut ws = Workspace::default();
    mlp.forward_train(&[0.1; 15], 3, &mut ws, Some(drop));
    for keep in &ws.keep {
        assert!(keep.contains(&0.0) && keep.iter().any(|&k| k > 1.0));
    }
    grad_check_with(Activation::Tanh, false, 1e-2, 2, Some(drop));
    grad_check_with(Activation::Gelu, true, 3e-3, 4, Some(drop));
    grad_check_with(Activation::Gelu, false, 1e-2, 4, Some(drop));
}

#[test]
fn dropout_drops_its_share_and_keeps_the_mean() {
    let mut ws = Workspace::default();
    let c = MlpConfig {
        input_dim: 4,
        hidden: vec![256, 256],
        output_dim: 2,
        activation: Activation::Relu,
        layer_norm: false,
    };
    let mlp = Mlp::new(c, 0).unwrap();
    let rows = 64;
    let x = vec![0.5f32; rows * 4];
    for p in [0.1f32, 0.25, 0.5] {
        let drop = Dropout {
            p,
            key: 3,
            first_row: 0,
        };
        mlp.forward_train(&x, rows, &mut ws, Some(drop));
        for keep in &ws.keep {
            let keep = &keep[..rows * 256];
            let n = keep.len() as f64;
            let dropped = keep.iter().filter(|&&k| k == 0.0).count() as f64 / n;
            let mean = keep.iter().map(|&k| k as f64).sum::<f64>() / n;
            // 16 384 Bernoulli draws: 5 standard deviations
            let sd = (p as f64 * (1.0 - p as f64) / n).sqrt();
            assert!(
                (dropped - p as f64).abs() < 5.0 * sd,
                "p {p}: dropped {dropped}"
            );
            assert!(
                (mean - 1.0).abs() < 5.0 * sd / (1.0 - p as f64),
                "p {p}: mean {mean}"
            );
        }
    }
    // p = 0 is the plain forward pass, bit for bit
    let plain = mlp.forward(&x, rows, &mut ws).to_vec();
    let zero = Dropout {
        p: 0.0,
        key: 3,
        first_row: 0,
    };
    let y = mlp.forward_train(&x, rows, &mut ws, Some(zero)).to_vec();
    assert!(plain
        .iter()
        .zip(&y)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn dropout_masks_do_not_depend_on_how_a_batch_is_split() {
    let mlp = Mlp::new(cfg(Activation::Relu, false), 7).unwrap();
    let x: Vec<f32> = (0..6 * 5).map(|i| (i % 7) as f32 * 0.2 - 0.5).collect();
    let drop = |first_row| Dropout {
        p: 0.3,
        key: 99,
        first_row,
    };
    let mut ws = Workspace::default();
    let whole = mlp.forward_train(&x, 6, &mut ws, Some(drop(0))).to_vec();
    let head = mlp
        .forward_train(&x[..15], 3, &mut ws, Some(drop(0)))
        .to_vec();
    let tail = mlp
        .forward_train(&x[15..], 3, &mut ws, Some(drop(3)))
        .to_vec();
    let split: Vec<f32> = head.into_iter().chain(tail).collect();
    assert!(whole
        .iter()
        .zip(&split)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    // and another key draws another mask
    let other = Dropout {
        key: 100,
        ..drop(0)
    };
    let y = mlp.forward_train(&x, 6, &mut ws, Some(other)).to_vec();
    assert!(whole
        .iter()
        .zip(&y)
        .any(|(a, b)| a.to_bits() != b.to_bits()));
}

#[test]
fn gradient_check_linear_only() {
    let mut c = cfg(Activation::Relu, false);
    c.hidden.clear();
    let mut mlp = Mlp::new(c, 5).unwrap();
    let x: Vec<f32> = (0..10).map(|i| i as f32 * 0.1 - 0.4).collect();
    let t = vec![0.3f32; 8];
    let mask = vec![1.0f32; 8];
    let mut ws = Workspace::default();
    let y = mlp.forward(&x, 2, &mut ws).to_vec();
    let dy: Vec<f32> = y.iter().zip(&t).map(|(a, b)| 2.0 * (a - b)).collect();
    let mut grad = vec![0.0; mlp.num_params()];
    mlp.backward(&x, 2, &dy, &mut ws, &mut grad);
    for (i, g) in grad.iter().enumerate() {
        let o = mlp.params()[i];
        mlp.params_mut()[i] = o + 1e-2;
        let lp = loss(&mlp, &x, 2, &t, &mask);
        mlp.params_mut()[i] = o - 1e-2;
        let lm = loss(&mlp, &x, 2, &t, &mask);
        mlp.params_mut()[i] = o;
        let num = (lp - lm) / 2e-2;
        assert!(
            (num - *g as f64).abs() < 1e-3 + 1e-2 * num.abs(),
            "param {i}"
        );
    }
}

#[test]
fn single_forward_matches_batch_forward() {
    for (act, ln) in [
        (Activation::Relu, false),
        (Activation::Gelu, true),
        (Activation::Tanh, false),
    ] {
        let mlp = Mlp::new(
            MlpConfig {
                input_dim: 13,
                hidden: vec![33, 17],
                output_dim: 9,
                activation: act,
                layer_norm: ln,
            },
            9,
        )
        .unwrap();
        let x: Vec<f32> = (0..13 * 2)
            .map(|i| ((i * 7) % 11) as f32 * 0.1 - 0.5)
            .collect();
        let mut ws = Workspace::default();
        let y = mlp.forward(&x, 2, &mut ws).to_vec();
        let mut scratch = InferenceScratch::for_mlp(&mlp);
        let mut out = vec![0.0; 9];
        mlp.forward_one(&x[13..], &mut scratch, &mut out).unwrap();
        for (a, b) in out.iter().zip(&y[9..]) {
            assert!((a - b).abs() < 1e-5, "{act:?}: {a} vs {b}");
        }
        assert!(mlp.forward_one(&x[..12], &mut scratch, &mut out).is_err());
    }
}

#[test]
fn tensor_names_follow_torch_sequential() {
    let mlp = Mlp::new(cfg(Activation::Relu, true), 0).unwrap();
    let names: Vec<&str> = mlp.tensors().iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "net.0.weight",
            "net.0.bias",
            "net.1.weight",
            "net.1.bias",
            "net.3.weight",
            "net.3.bias",
            "net.4.weight",
            "net.4.bias",
            "net.6.weight",
            "net.6.bias"
        ]
    );
    assert_eq!(mlp.tensors()[0].shape, vec![7, 5]);
    assert_eq!(
        mlp.num_params(),
        7 * 5 + 7 + 14 + 6 * 7 + 6 + 12 + 4 * 6 + 4
    );
    assert_eq!(mlp.forward_macs(), 35 + 42 + 24);
}

/// Packed or not (a CPU without AVX-512F packs nothing), `PackedMlp` gives
/// `Mlp::forward_one`'s bits, layer norm and both activations included, and
/// the same shape errors.
#[test]
fn packed_mlp_is_forward_one_with_and_without_tiles() {
    let x = [0.3, -0.7, 0.1, 0.9, -0.2];
    for (act, ln) in [(Activation::Relu, false), (Activation::Tanh, true)] {
        let mlp = Mlp::new(cfg(act, ln), 3).unwrap();
        let mut scratch = InferenceScratch::for_mlp(&mlp);
        let mut want = [0.0; 4];
        mlp.forward_one(&x, &mut scratch, &mut want).unwrap();
        let detected = PackedMlp::new(mlp.clone());
        let unpacked = PackedMlp {
            mlp: mlp.clone(),
            layers: None,
        };
        for packed in [&detected, &unpacked] {
            let mut got = [f32::NAN; 4];
            packed.forward_one(&x, &mut scratch, &mut got).unwrap();
            assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits));
            assert!(packed.forward_one(&x[..4], &mut scratch, &mut got).is_err());
        }
    }
}
