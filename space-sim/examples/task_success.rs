//! The scripted experts' success rates and completion times per task and
//! source: the scripted experts are held to ≥ 95 % on the recording robot, and the time
//! limits are ≈ 1.5 × the FR3 median (docs/conventions.md, "Time limits and success").
//!
//! `cargo run --release -p space-sim --example task_success -- [N] [sources] [tasks] [eval]`
//! with `sources` a comma list of `fr3`, `ur5`, `hand`, `fr3-unit2`, `fr3-30hz`,
//! `fr3-530g`, `fr3-fleet`
//! (default `fr3,ur5`), `tasks` a comma list of task names (default all),
//! and `eval` to use the evaluation layouts instead of random ones.

use space_sim::robots::ArmSpec;
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::record::{rollout_expert, Fleet};
use space_sim::tasks::{Embodiment, Task, TaskConfig, TaskEnv, TaskKind};
use space_sim::HardwareUnit;

struct Row {
    ok: usize,
    n: usize,
    times: Vec<f64>,
    steps: Vec<usize>,
    wall: f64,
    sim: f64,
}

fn run<E: Embodiment>(
    env: &mut TaskEnv<E>,
    seeds: std::ops::Range<u64>,
    eval: bool,
    row: &mut Row,
) {
    let kind = env.task().kind();
    let mut expert = Expert::new(kind, ExpertParams::default());
    let t0 = std::time::Instant::now();
    for s in seeds {
        if eval {
            env.reset_eval(s as usize, 1000 + s).unwrap();
        } else {
            env.reset_random(s).unwrap();
        }
        let ep = rollout_expert(env, &mut expert, s).unwrap();
        row.n += 1;
        row.sim += env.elapsed_s();
        row.steps.push(ep.len());
        if env.success() {
            row.ok += 1;
            row.times.push(env.completion_time_s().unwrap_or(f64::NAN));
        } else {
            println!(
                "    {kind} seed {s} failed: phases {:?}",
                expert.phase_log()
            );
        }
    }
    row.wall += t0.elapsed().as_secs_f64();
}

/// Wilson 95 % interval.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    let (k, n, z) = (k as f64, n as f64, 1.96);
    let p = k / n;
    let c = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let h = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / (1.0 + z * z / n);
    (c - h, c + h)
}

fn median<T: Copy + PartialOrd>(v: &mut [T]) -> Option<T> {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    v.get(v.len() / 2).copied()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let sources: Vec<String> = args
        .get(2)
        .map_or("fr3,ur5", String::as_str)
        .split(',')
        .map(str::to_string)
        .collect();
    let tasks: Vec<TaskKind> = match args.get(3).filter(|s| s.as_str() != "all") {
        Some(t) => t.split(',').map(|s| TaskKind::parse(s).unwrap()).collect(),
        None => TaskKind::ALL.to_vec(),
    };
    let eval = args.get(4).is_some_and(|s| s == "eval");
    println!(
        "{:<16} {:<10} {:>8} {:>15} {:>9} {:>7} {:>8} {:>9}",
        "task", "source", "success", "95% CI", "median s", "limit", "steps", "demos/s"
    );
    for kind in tasks {
        for src in &sources {
            let mut row = Row {
                ok: 0,
                n: 0,
                times: Vec::new(),
                steps: Vec::new(),
                wall: 0.0,
                sim: 0.0,
            };
            let task = Task::of(kind);
            match src.as_str() {
                "ur5" => run(
                    &mut TaskEnv::ur5(task, &ArmSpec::default()).unwrap(),
                    0..n,
                    eval,
                    &mut row,
                ),
                "hand" => run(
                    &mut TaskEnv::hand(task, Default::default()).unwrap(),
                    0..n,
                    eval,
                    &mut row,
                ),
                "fr3-530g" => {
                    let t = Task::new(TaskConfig {
                        object_mass: Some(0.53),
                        ..TaskConfig::new(kind)
                    })
                    .unwrap();
                    run(
                        &mut TaskEnv::fr3(t, &ArmSpec::default()).unwrap(),
                        0..n,
                        eval,
                        &mut row,
                    )
                }
                "fr3-unit2" => run(
                    &mut TaskEnv::fr3(
                        task,
                        &ArmSpec::default().with_unit(HardwareUnit::fr3_unit_2()),
                    )
                    .unwrap(),
                    0..n,
                    eval,
                    &mut row,
                ),
                "fr3-30hz" => run(
                    &mut TaskEnv::fr3(task, &ArmSpec::default().with_rate_hz(30.0)).unwrap(),
                    0..n,
                    eval,
                    &mut row,
                ),
                "fr3-fleet" => {
                    let units = Fleet::default().units(&HardwareUnit::fr3_unit_1());
                    for (i, u) in units.iter().enumerate().take(n as usize) {
                        let spec = ArmSpec {
                            unit: Some(u.clone()),
                            ..Default::default()
                        };
                        let mut env = TaskEnv::fr3(Task::of(kind), &spec).unwrap();
                        run(&mut env, i as u64..i as u64 + 1, eval, &mut row);
                    }
                }
                _ => run(
                    &mut TaskEnv::fr3(task, &ArmSpec::default()).unwrap(),
                    0..n,
                    eval,
                    &mut row,
                ),
            }
            let (lo, hi) = wilson(row.ok, row.n);
            println!(
                "{:<16} {:<10} {:>4}/{:<3} [{:>5.1}, {:>5.1}]% {:>9.2} {:>7.1} {:>8} {:>9.2}",
                kind.name(),
                src,
                row.ok,
                row.n,
                lo * 100.0,
                hi * 100.0,
                median(&mut row.times).unwrap_or(f64::NAN),
                kind.time_limit_s(),
                median(&mut row.steps).unwrap_or(0),
                row.n as f64 / row.wall
            );
            let _ = row.sim;
        }
    }
}
