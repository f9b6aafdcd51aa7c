//! The `adapter_update` harness: bytes → a stream of f64 (NaN, ±inf, huge,
//! tiny and plausible values) → adapter parameters through
//! [`AdapterParams::check`] → a calibration fit from pairs → a program of
//! online updates, commands, resets and limit changes.
//!
//! Shared, by `#[path]`, between the fuzz target
//! (`fuzz/fuzz_targets/adapter_update.rs`) and the stable regression test
//! (`space-core/tests/fuzz_regressions.rs`), so both check the same things:
//!
//! - nothing panics;
//! - when the parameters were accepted: a successful fit has a finite `W`
//!   and `b`; after every operation the adapter's `W` and `b` are finite;
//!   every command is finite and within the adapter's current limits
//!   (norms computed without underflow or overflow, up to rounding).
//!
//! # Input format
//!
//! Every number is a tag byte and its payload (see [`Input::f64`]); missing
//! bytes read as zero, so every input is a complete program.
//!
//! 1. Update rule: a byte (`% 4`: frozen, LMS, NLMS, RLS), then its numbers
//!    (μ; μ, ε; λ, P0, max trace).
//! 2. `ridge`, `lin_max`, `ang_max`, `max_obs_norm`.
//! 3. Calibration: a byte `k`; `k % 2 == 0`: `k / 2 % 64` raw pairs of six
//!    deltas and six commands; else `k / 2 % 64` pairs generated from a
//!    scale, a gain and a bias (three numbers) and a pseudo-random sequence.
//! 4. Operations, until the input ends (at most [`MAX_OPS`]): a byte
//!    (`% 6`): observe (6 + 6 numbers), command (6), observe the last
//!    command's outcome under a gain and a disturbance (2), reset,
//!    `set_limits` (2), `set_limits_clamped` (2).

use space_core::{ActionAdapter, AdapterParams, CommandLimits, Mat6, UpdateRule, Vec6};

/// Most operations run per input.
const MAX_OPS: usize = 512;

/// Values a tag can pick directly: the edges of f64 and typical settings.
const SPECIAL: [f64; 24] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    5e-324,
    f64::MAX,
    f64::MIN,
    f64::EPSILON,
    1.0,
    -1.0,
    2.0,
    1e-300,
    1e300,
    1e154,
    1e-154,
    1e100,
    0.2,
    0.5,
    0.99,
    1e-6,
    1e6,
    0.075,
];

/// The input, read front to back; zero bytes past its end.
struct Input<'a> {
    data: &'a [u8],
}

impl<'a> Input<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    fn byte(&mut self) -> u8 {
        match self.data.split_first() {
            Some((&b, rest)) => {
                self.data = rest;
                b
            }
            None => 0,
        }
    }

    fn bytes<const K: usize>(&mut self) -> [u8; K] {
        std::array::from_fn(|_| self.byte())
    }

    /// One number: a tag byte, then by `tag % 8`: 0, 1 raw little-endian bits
    /// (8 bytes); 2 a [`SPECIAL`] value (1 byte); 3 `i16 / 1000`; 4
    /// `u16 / 65536`; 5 `i16 · 1e-5` (millimetre-scale deltas); 6
    /// `±10^(i8 / 4)` (log-uniform magnitudes; 2 bytes); 7 `1 − u16 · 1e-6`
    /// (forgetting factors near 1).
    fn f64(&mut self) -> f64 {
        let tag = self.byte();
        match tag % 8 {
            0 | 1 => f64::from_le_bytes(self.bytes::<8>()),
            2 => SPECIAL[usize::from(self.byte()) % SPECIAL.len()],
            3 => f64::from(i16::from_le_bytes(self.bytes::<2>())) / 1000.0,
            4 => f64::from(u16::from_le_bytes(self.bytes::<2>())) / 65536.0,
            5 => f64::from(i16::from_le_bytes(self.bytes::<2>())) * 1e-5,
            6 => {
                let [s, e] = self.bytes::<2>();
                let m = 10f64.powf(f64::from(e as i8) / 4.0);
                if s & 1 == 1 {
                    -m
                } else {
                    m
                }
            }
            _ => 1.0 - f64::from(u16::from_le_bytes(self.bytes::<2>())) * 1e-6,
        }
    }

    fn vec6(&mut self) -> Vec6 {
        Vec6::from_fn(|_, _| self.f64())
    }
}

/// Runs one input; returns whether the parameters were accepted.
pub(crate) fn run(data: &[u8]) -> bool {
    let mut input = Input::new(data);
    let update = match input.byte() % 4 {
        0 => UpdateRule::Frozen,
        1 => UpdateRule::Lms { mu: input.f64() },
        2 => UpdateRule::Nlms {
            mu: input.f64(),
            eps: input.f64(),
        },
        _ => UpdateRule::Rls {
            forgetting: input.f64(),
            initial_covariance: input.f64(),
            max_covariance_trace: input.f64(),
        },
    };
    let params = AdapterParams {
        update,
        ridge: input.f64(),
        limits: CommandLimits {
            lin_max: input.f64(),
            ang_max: input.f64(),
        },
        max_obs_norm: input.f64(),
    };
    let Ok(params) = params.check() else {
        return false;
    };

    let k = input.byte();
    let n = usize::from(k / 2) % 64;
    let mut pairs = Vec::with_capacity(n);
    if k.is_multiple_of(2) {
        for _ in 0..n {
            pairs.push((input.vec6(), input.vec6()));
        }
    } else {
        let (scale, gain, bias) = (input.f64(), input.f64(), input.f64());
        let mut state = u64::from(k) | 1;
        let mut unit = || {
            // xorshift64: a deterministic, well-spread excitation.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..n {
            let d = Vec6::from_fn(|_, _| unit() * scale);
            pairs.push((d, d * gain + Vec6::repeat(bias)));
        }
    }
    let mut adapter = match ActionAdapter::calibrate(pairs.iter().map(|(d, u)| (d, u)), params) {
        Ok((adapter, fit)) => {
            assert!(finite(fit.w.as_slice()), "fit W not finite: {}", fit.w);
            assert!(finite(fit.b.as_slice()), "fit b not finite: {}", fit.b);
            adapter
        }
        Err(_) => ActionAdapter::identity(params),
    };
    check_state(&adapter);

    let mut last = Vec6::zeros();
    for _ in 0..MAX_OPS {
        if input.is_empty() {
            break;
        }
        match input.byte() % 6 {
            0 => {
                let (d, u) = (input.vec6(), input.vec6());
                adapter.observe(&d, &u);
            }
            1 => {
                let target = input.vec6();
                last = adapter.command(&target);
                check_command(&adapter, &last);
            }
            2 => {
                let (gain, disturbance) = (input.f64(), input.f64());
                let d = last * gain + Vec6::repeat(disturbance);
                adapter.observe(&d, &last);
            }
            3 => adapter.reset(),
            4 => {
                let limits = CommandLimits {
                    lin_max: input.f64(),
                    ang_max: input.f64(),
                };
                let before = *adapter.params();
                if adapter.set_limits(limits).is_err() {
                    assert_eq!(*adapter.params(), before, "refused limits were applied");
                }
            }
            _ => adapter.set_limits_clamped(CommandLimits {
                lin_max: input.f64(),
                ang_max: input.f64(),
            }),
        }
        check_state(&adapter);
    }
    true
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn check_state(adapter: &ActionAdapter) {
    let w: &Mat6 = adapter.w();
    assert!(finite(w.as_slice()), "W not finite: {w}");
    assert!(
        finite(adapter.b().as_slice()),
        "b not finite: {}",
        adapter.b()
    );
    let l = adapter.params().limits;
    assert!(l.validate().is_ok(), "invalid limits in the adapter: {l:?}");
}

/// The Euclidean norm of three values, without underflow or overflow.
fn norm3(v: &[f64]) -> f64 {
    let m = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * v.iter().map(|x| (x / m) * (x / m)).sum::<f64>().sqrt()
}

fn check_command(adapter: &ActionAdapter, u: &Vec6) {
    assert!(finite(u.as_slice()), "command not finite: {u}");
    let l = adapter.params().limits;
    let (lin, ang) = (norm3(&u.as_slice()[..3]), norm3(&u.as_slice()[3..]));
    let slack = 1.0 + 1e-12;
    assert!(
        lin <= l.lin_max * slack,
        "linear norm {lin:e} > {:e}: {u}",
        l.lin_max
    );
    assert!(
        ang <= l.ang_max * slack,
        "angular norm {ang:e} > {:e}: {u}",
        l.ang_max
    );
}
