//! Measures the two ways to build the PPO networks, on the policy's own sizes:
//! candle (tensor + autograd crate) against a hand-written MLP with its own
//! backprop. The crate docs record the result and the choice made from it.
//!
//! Workload per iteration: forward + backward of a mean-squared loss through a
//! tanh MLP 13→64→64→5 at batch 64, plus one Adam step (the inner loop of a PPO
//! update), and a forward pass at batch 16 (one vectorised rollout step).
//!
//! Run: `cargo run --release -p hhma-train --example backend_bench`

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use std::time::Instant;

const SIZES: [usize; 4] = [13, 64, 64, 5];
const BATCH: usize = 64;
const ROLLOUT_BATCH: usize = 16;

fn median_us(mut f: impl FnMut(), iters: usize) -> f64 {
    for _ in 0..iters / 10 {
        f();
    }
    let mut t: Vec<f64> = (0..iters)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[iters / 2]
}

fn data(n: usize, dim: usize, salt: u32) -> Vec<f32> {
    (0..n * dim)
        .map(|i| {
            ((i as u32).wrapping_mul(2654435761).wrapping_add(salt) % 1000) as f32 / 500.0 - 1.0
        })
        .collect()
}

/// The hand-written contender: row-major [out][in] weights, tanh hidden layers,
/// linear output, explicit backprop and Adam.
struct Hand {
    w: Vec<Vec<f32>>,
    b: Vec<Vec<f32>>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    t: i32,
}

impl Hand {
    fn new() -> Self {
        let w: Vec<Vec<f32>> = (0..3)
            .map(|l| {
                data(SIZES[l + 1], SIZES[l], l as u32)
                    .iter()
                    .map(|x| x * 0.2)
                    .collect()
            })
            .collect();
        let b: Vec<Vec<f32>> = (0..3).map(|l| vec![0.0; SIZES[l + 1]]).collect();
        let n: usize = (0..3).map(|l| SIZES[l] * SIZES[l + 1] + SIZES[l + 1]).sum();
        Hand {
            m: vec![vec![0.0; n]],
            v: vec![vec![0.0; n]],
            w,
            b,
            t: 0,
        }
    }

    fn forward(&self, x: &[f32], n: usize) -> Vec<Vec<f32>> {
        let mut acts = vec![x.to_vec()];
        for l in 0..3 {
            let (i, o) = (SIZES[l], SIZES[l + 1]);
            let inp = &acts[l];
            let mut out = vec![0.0f32; n * o];
            for s in 0..n {
                let xs = &inp[s * i..(s + 1) * i];
                for j in 0..o {
                    let wj = &self.w[l][j * i..(j + 1) * i];
                    let z = self.b[l][j] + wj.iter().zip(xs).map(|(a, b)| a * b).sum::<f32>();
                    out[s * o + j] = if l < 2 { z.tanh() } else { z };
                }
            }
            acts.push(out);
        }
        acts
    }

    fn train_step(&mut self, x: &[f32], y: &[f32], n: usize) {
        let acts = self.forward(x, n);
        let mut delta: Vec<f32> = acts[3]
            .iter()
            .zip(y)
            .map(|(a, t)| 2.0 * (a - t) / (n * 5) as f32)
            .collect();
        let mut grads = Vec::new();
        for l in (0..3).rev() {
            let (i, o) = (SIZES[l], SIZES[l + 1]);
            let mut gw = vec![0.0f32; o * i];
            let mut gb = vec![0.0f32; o];
            let mut din = vec![0.0f32; n * i];
            for s in 0..n {
                let xs = &acts[l][s * i..(s + 1) * i];
                for j in 0..o {
                    let d = delta[s * o + j];
                    gb[j] += d;
                    for k in 0..i {
                        gw[j * i + k] += d * xs[k];
                        din[s * i + k] += d * self.w[l][j * i + k];
                    }
                }
            }
            if l > 0 {
                for (d, a) in din.iter_mut().zip(&acts[l]) {
                    *d *= 1.0 - a * a;
                }
            }
            grads.push((gw, gb));
            delta = din;
        }
        grads.reverse();
        self.t += 1;
        let (b1, b2, lr, eps) = (0.9f32, 0.999f32, 3e-4f32, 1e-8f32);
        let (c1, c2) = (1.0 - b1.powi(self.t), 1.0 - b2.powi(self.t));
        let mut off = 0;
        for (l, (gw, gb)) in grads.iter().enumerate() {
            let params = self.w[l].iter_mut().chain(self.b[l].iter_mut());
            for (p, g) in params.zip(gw.iter().chain(gb)) {
                let m = &mut self.m[0][off];
                let v = &mut self.v[0][off];
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
                off += 1;
            }
        }
    }
}

fn main() -> candle_core::Result<()> {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let layers: Vec<candle_nn::Linear> = (0..3)
        .map(|l| candle_nn::linear(SIZES[l], SIZES[l + 1], vb.pp(format!("l{l}"))))
        .collect::<Result<_, _>>()?;
    let net = |x: &Tensor| -> candle_core::Result<Tensor> {
        let h = layers[0].forward(x)?.tanh()?;
        let h = layers[1].forward(&h)?.tanh()?;
        layers[2].forward(&h)
    };
    let mut opt = candle_nn::AdamW::new(
        varmap.all_vars(),
        candle_nn::ParamsAdamW {
            lr: 3e-4,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let x = data(BATCH, 13, 7);
    let y = data(BATCH, 5, 9);
    let xt = Tensor::from_vec(x.clone(), (BATCH, 13), &dev)?;
    let yt = Tensor::from_vec(y.clone(), (BATCH, 5), &dev)?;
    let xr = data(ROLLOUT_BATCH, 13, 3);
    let xrt = Tensor::from_vec(xr.clone(), (ROLLOUT_BATCH, 13), &dev)?;

    let iters = 2000;
    let candle_train = median_us(
        || {
            let loss = (net(&xt).unwrap() - &yt)
                .unwrap()
                .sqr()
                .unwrap()
                .mean_all()
                .unwrap();
            opt.backward_step(&loss).unwrap();
        },
        iters,
    );
    let candle_fwd = median_us(|| drop(net(&xrt).unwrap().to_vec2::<f32>().unwrap()), iters);

    let mut hand = Hand::new();
    let hand_train = median_us(|| hand.train_step(&x, &y, BATCH), iters);
    let hand_fwd = median_us(|| drop(hand.forward(&xr, ROLLOUT_BATCH)), iters);

    println!("workload                         candle µs  hand µs  hand speed-up");
    println!(
        "train step b{BATCH} (fwd+bwd+Adam)    {candle_train:9.1}  {hand_train:7.1}  {:6.2}x",
        candle_train / hand_train
    );
    println!(
        "forward b{ROLLOUT_BATCH} (rollout)           {candle_fwd:9.1}  {hand_fwd:7.1}  {:6.2}x",
        candle_fwd / hand_fwd
    );
    Ok(())
}
