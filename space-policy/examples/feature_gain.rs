//! How strongly a trained policy's first action follows one of its input
//! features: the finite-difference gain ∂(action channel) / ∂(feature) at
//! every recorded step of a dataset, optionally only where the TCP is
//! below a height. For the last-delta features (`tcp.delta.lin.x`, …)
//! against the same motion channel, the gain times the fraction of a
//! command the arm achieves per tick is the loop gain of a "copycat"
//! policy that repeats the motion it just saw: above 1, a small drift
//! feeds itself.
//!
//! ```text
//! cargo run --release -p space-policy --example feature_gain -- \
//!     MODEL_DIR EPISODES.mcap FEATURE CHANNEL [MAX_TCP_Z_M]
//! ```
//!
//! `CHANNEL` is the action's motion channel, 0–5 (x, y, z, roll, pitch,
//! yaw in the base frame). Prints the quartiles of the gain over the steps,
//! and the same for the regression slope of the recorded label on the
//! feature (what a policy that only copied would learn).

use anyhow::{bail, Context, Result};
use space_core::dataset::read_episodes;
use space_core::{Action, Policy};
use space_policy::MlpPolicy;

fn quartiles(mut v: Vec<f64>) -> [f64; 3] {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    [q(0.25), q(0.5), q(0.75)]
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        bail!("usage: feature_gain MODEL_DIR EPISODES.mcap FEATURE CHANNEL [MAX_TCP_Z_M]");
    }
    let mut policy = MlpPolicy::load(&args[0]).with_context(|| format!("loading {}", args[0]))?;
    let episodes = read_episodes(&args[1]).with_context(|| format!("reading {}", args[1]))?;
    let channel: usize = args[3].parse().context("CHANNEL: 0 to 5")?;
    if channel > 5 {
        bail!("CHANNEL: 0 to 5");
    }
    let max_z: f64 = args.get(4).map_or(Ok(f64::INFINITY), |s| s.parse())?;
    let spec = policy.feature_spec().clone();
    let names = spec.names();
    let f = names
        .iter()
        .position(|n| n == &args[2] || n.ends_with(&format!("/{}", args[2])))
        .with_context(|| format!("no feature {} (features: {})", args[2], names.join(", ")))?;
    let eps = 5e-4_f32;
    let mut chunk = vec![Action::default(); Policy::<Vec<f32>>::horizon(&policy)];
    let (mut gains, mut xs, mut ys) = (Vec::new(), Vec::new(), Vec::new());
    for e in &episodes {
        for s in &e.steps {
            if s.tcp_to_base.position.z > max_z {
                continue;
            }
            let mut x = spec.observation(s)?.features;
            policy.act(&x, &mut chunk)?;
            let base = chunk[0].motion[channel];
            x[f] += eps;
            policy.act(&x, &mut chunk)?;
            gains.push((chunk[0].motion[channel] - base) / f64::from(eps));
            x[f] -= eps;
            if let Some(c) = &s.command {
                xs.push(f64::from(x[f]));
                ys.push(c[channel]);
            }
        }
    }
    if gains.is_empty() {
        bail!("no step below {max_z} m");
    }
    let q = quartiles(gains.clone());
    println!(
        "{} steps; d(action[{channel}]) / d({}): quartiles {:.2} {:.2} {:.2}",
        gains.len(),
        names[f],
        q[0],
        q[1],
        q[2]
    );
    if xs.len() > 2 {
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let sxy: f64 = xs.iter().zip(&ys).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sxx: f64 = xs.iter().map(|a| (a - mx) * (a - mx)).sum();
        println!(
            "recorded command[{channel}] on {}: regression slope {:.2}",
            names[f],
            sxy / sxx
        );
    }
    Ok(())
}
