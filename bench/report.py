#!/usr/bin/env python3
"""Writes BENCHMARKS.md from the logs and result files of bench/anchors.sh.

    python bench/report.py --work DIR --root REPO --out BENCHMARKS.md

DIR is anchors.sh's work folder: results/ (anchor JSON, machine.txt, the
criterion start marks), logs/ (the Rust benches' output) and criterion/
(criterion's estimates, copied out of the shared target dir right after each
run). A criterion estimate older than its run's start mark is refused, so a
stale result from an earlier run can never reach the table.
"""

import argparse
import glob
import json
import os
import re
import statistics
import sys
from importlib import metadata

PHYS_CMD = "cargo bench -p space-sim --bench physics_step -- nomatch_xyz"
MUJOCO_CMD = "python bench/mujoco_fr3.py"
TRAIN_CMD = "cargo bench -p space-policy --bench train_throughput"
TORCH_CMD = "python bench/torch_mlp.py"
INFER_CMD = "cargo bench -p space-policy --bench inference"
TORCH_INFER_CMD = "python bench/torch_infer.py"
MCAP_RUST_CMD = (
    "cargo run --release -p space-core --example read_throughput -- --write DIR --repeats 10 FILE"
)
MCAP_PY_CMD = "python bench/mcap_read.py --repeats 5 FILE"
MCAP_CRIT_CMD = "cargo bench -p space-core --bench mcap_read -- mcap_read/steps"
ADAPTER_CMD = "cargo bench -p space-core --bench core_math -- adapter"
NUMPY_CMD = "python bench/numpy_lms.py"
REPRO_CMD = "cargo run --release -p space-cli -- reproduce --quick --out DIR"
REPRO_NOTE = "(timed: the built `target/release/space reproduce --quick --out DIR`)"


def die(msg):
    sys.exit(f"report.py: {msg}")


def load_json(path):
    with open(path) as f:
        return json.load(f)


def criterion_median_ns(work, group_path, mark):
    """Median point estimate (ns per iteration) of one criterion benchmark."""
    path = os.path.join(work, "criterion", group_path, "new", "estimates.json")
    if not os.path.exists(path):
        die(f"missing criterion result {path}")
    mark_path = os.path.join(work, "results", f"mark-{mark}")
    if os.path.getmtime(path) < os.path.getmtime(mark_path):
        die(f"{path} is older than this run (stale criterion result)")
    return load_json(path)["median"]["point_estimate"]


def machine(work):
    out = {}
    with open(os.path.join(work, "results", "machine.txt")) as f:
        for line in f:
            k, _, v = line.rstrip("\n").partition("=")
            out[k] = v
    return out


def lock_versions(root, names):
    text = open(os.path.join(root, "Cargo.lock")).read()
    out = {}
    for n in names:
        m = re.search(r'name = "%s"\nversion = "([^"]+)"' % re.escape(n), text)
        out[n] = m.group(1) if m else "?"
    return out


def pkg(name):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def fmt_rate(x):
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def physics(work):
    ours, mj, ours_min = [], [], []
    extra = None
    for log in sorted(glob.glob(os.path.join(work, "logs", "physics_ours_*.log"))):
        text = open(log).read()
        m = re.search(
            r"physics_step\s+step/1x4: ([\d.]+) ms CPU per simulated second"
            r" \(median of \d+; min ([\d.]+)\).*?;"
            r" ([\d.]+) heap allocs \(([\d]+) B\) per step; (\d+) contact points; box z ([\d.\-]+)",
            text,
        )
        if not m:
            die(f"no `step/1x4` line in {log}")
        ours.append(float(m.group(1)))
        ours_min.append(float(m.group(2)))
        extra = {
            "allocs": m.group(3),
            "alloc_bytes": m.group(4),
            "contacts": m.group(5),
            "box_z": m.group(6),
            "min": ours_min,
        }
    for path in sorted(glob.glob(os.path.join(work, "results", "mujoco_*.json"))):
        mj.append(load_json(path))
    if not ours or not mj:
        die("physics results missing")
    return ours, mj, extra


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    work, root = args.work, args.root
    mach = machine(work)
    res = os.path.join(work, "results")

    rows = []  # (quantity, ours, anchor, ratio, command)
    notes = []

    # 1. physics
    ours, mj, extra = physics(work)
    ours_ms = statistics.median(ours)
    mj_ms = statistics.median(r["ms_per_sim_second_wall_median"] for r in mj)
    mj_py = statistics.median(r["ms_per_sim_second_python_loop_median"] for r in mj)
    r = ours_ms / mj_ms
    rows.append(
        (
            "Physics, FR3 + table + 5 cm box, 1 kHz: ms per simulated second (lower is better)",
            f"{ours_ms:.2f} ms (rapier {lock_versions(root, ['rapier3d-f64'])['rapier3d-f64']})",
            f"{mj_ms:.2f} ms (MuJoCo {mj[0]['mujoco_version']})",
            f"{r:.2f} (" + (f"MuJoCo {r:.1f}× faster" if r > 1 else f"ours {1 / r:.1f}× faster") + ")",
            f"`{PHYS_CMD}` (line `step/1x4`) vs `{MUJOCO_CMD}`",
        )
    )
    m0 = mj[0]
    notes.append(
        "**Physics.** Ours: `RapierPlant::step` (space-sim/benches/physics_step.rs, default "
        "config `1x4`: one solver substep, 4 Gauss–Seidel iterations), FR3 with "
        "`HardwareUnit::fr3_unit_1` joint friction (Coulomb 0.2 N m, viscous 0.02 N m s/rad), "
        "Menagerie armature, the default table (1.4 × 1.2 × 0.05 m, top at z = 0) and one free "
        "5 cm, 0.1 kg box resting on it 0.5 m in front of the base, arm held at home "
        "q = [0, −π/4, 0, −3π/4, 0, π/2, π/4] by the constant nominal gravity torque; 200 "
        "settling steps, then 1000 steps timed (wall clock, one thread), median of 5. "
        f"At the end: {extra['contacts']} contact points, box z {extra['box_z']} m, "
        f"{extra['allocs']} heap allocations ({extra['alloc_bytes']} B) per step. "
        "MuJoCo: `bench/mujoco_fr3.py` compiles the same `space-sim/robots/fr3.urdf` with "
        "MuJoCo's URDF importer (it reads the file's capsules as they are; no meshes to strip), "
        "then edits it with `MjSpec`: the two finger slide joints and the `<mimic>` equality "
        "are deleted (our fingers are collision shapes on link 7, not DoFs), so the finger "
        "bodies fuse into link 7; the same friction (`frictionloss` 0.2, `damping` 0.02) and "
        "armature (0.195 / 0.074 kg m²) on the 7 arm joints; the same table box and free box "
        "(friction 1); contype/conaffinity bits reproducing our collision groups (no arm "
        "self-contacts, link 1 off the table, everything against the box); no floor; 1 ms "
        f"timestep and MuJoCo's defaults ({m0['solver']}, {m0['cone']}, {m0['integrator']}); "
        "constant `qfrc_applied` = `qfrc_bias` at the home pose (gravity compensation). "
        f"Model: nv = {m0['nv']} (7 arm + 6 box), {m0['ngeom']} geoms, {m0['ncon']} contacts "
        f"at rest, box z {m0['box_z']:.4f} m. Timed call `mj_step(m, d, nstep=1000)` (the "
        "loop in C), median of 5 per run; 1000 separate Python `mj_step` calls cost "
        f"{mj_py:.2f} ms. Three alternating runs (ours, MuJoCo, ours, …); the table gives the "
        "median of the three per-run medians: ours "
        + ", ".join(f"{x:.2f}" for x in ours)
        + " ms; MuJoCo "
        + ", ".join(f"{x['ms_per_sim_second_wall_median']:.2f}" for x in mj)
        + " ms (MuJoCo's thread CPU time: "
        + ", ".join(f"{x['ms_per_sim_second_cpu_median']:.2f}" for x in mj)
        + " ms)"
        + (
            ". Diagnostics (thread CPU time, same model): contacts disabled "
            + ", ".join(f"{x['diag_cpu_ms_contacts_disabled']:.2f}" for x in mj)
            + " ms; all constraints (contacts, joint friction, limits) disabled "
            + ", ".join(f"{x['diag_cpu_ms_constraints_disabled']:.2f}" for x in mj)
            + " ms"
            if "diag_cpu_ms_contacts_disabled" in mj[0]
            else ""
        )
        + ". Fastest single simulated second over all runs (least disturbed by other "
        f"work): ours {min(extra['min']):.2f} ms, MuJoCo "
        f"{min(x['ms_per_sim_second_wall_min'] for x in mj):.2f} ms, ratio "
        f"{min(extra['min']) / min(x['ms_per_sim_second_wall_min'] for x in mj):.2f}. "
        + (
            f"Issue 3 quoted ≈ 5.7 ms for MuJoCo on this class of machine; on this scene, "
            f"with its box contacts, MuJoCo measures {mj_ms:.1f} ms here (the contact-free "
            f"diagnostic above is the closer match to that figure)."
            if abs(mj_ms - 5.7) > 0.25 * 5.7
            else "Issue 3 quoted ≈ 5.7 ms for MuJoCo on this class of machine; this run agrees."
        )
    )

    # 2. training: three alternating rounds (criterion, then PyTorch), as for physics
    rounds = sorted(
        int(m.group(1))
        for m in (re.search(r"torch_(\d+)\.json$", p) for p in glob.glob(os.path.join(res, "torch_*.json")))
        if m
    )
    if not rounds:
        die("training results missing (results/torch_N.json)")
    torch_runs = [load_json(os.path.join(res, f"torch_{r}.json")) for r in rounds]
    torch_res = torch_runs[0]
    cells = [(b, t) for b in (64, 256) for t in (1, 2)]
    ours_runs = {c: [] for c in cells}
    torch_cells = {c: [] for c in cells}
    for r, tr in zip(rounds, torch_runs):
        tc = {(c["batch"], c["threads"]): c for c in tr["cases"]}
        for batch, threads in cells:
            ns = criterion_median_ns(
                work, f"train-{r}/train_step/batch{batch}/threads{threads}", f"train_{r}"
            )
            ours_runs[(batch, threads)].append(batch / (ns * 1e-9))
            torch_cells[(batch, threads)].append(tc[(batch, threads)]["samples_per_s_median"])
    tcases = {c: {"samples_per_s_median": statistics.median(torch_cells[c])} for c in cells}
    for batch, threads in cells:
        ours_sps = statistics.median(ours_runs[(batch, threads)])
        pt = tcases[(batch, threads)]["samples_per_s_median"]
        rows.append(
            (
                f"BC training step, MLP 32→3×256→112, Adam, batch {batch}, "
                f"{threads} thread{'s' if threads > 1 else ''}: samples/s (higher is better)",
                f"{fmt_rate(ours_sps)} ({batch / ours_sps * 1e3:.2f} ms/step)",
                f"{fmt_rate(pt)} (PyTorch {torch_res['torch_version']})",
                f"{ours_sps / pt:.2f} ("
                + ("ours faster" if ours_sps > pt else "PyTorch faster")
                + ")",
                f"`{TRAIN_CMD}` (`train_step/batch{batch}/threads{threads}`, criterion "
                f"median) vs `{TORCH_CMD}`",
            )
        )
    per_round = "; ".join(
        f"batch {b}, {t} thread{'s' if t > 1 else ''}: ours "
        + ", ".join(fmt_rate(x) for x in ours_runs[(b, t)])
        + " vs PyTorch "
        + ", ".join(fmt_rate(x) for x in torch_cells[(b, t)])
        + " (ratios "
        + ", ".join(f"{o / q:.2f}" for o, q in zip(ours_runs[(b, t)], torch_cells[(b, t)]))
        + ")"
        for b, t in cells
    )
    contention = [
        f"batch {b}: {t2:.0f} samples/s on 2 threads vs {t1:.0f} on 1"
        for b in (64, 256)
        for (t1, t2) in [(tcases[(b, 1)]["samples_per_s_median"], tcases[(b, 2)]["samples_per_s_median"])]
        if t2 < 0.8 * t1
    ]
    notes.append(
        "**Training.** Ours: `Trainer::train_step` (space-policy/benches/train_throughput.rs): "
        "batch draw from 100 toy episodes × 50 steps, forward, masked-MSE backward, Adam, "
        "f32; criterion's median time per step, samples/s = batch / time. PyTorch: the same "
        "layers (`nn.Linear` ×4, ReLU), `torch.optim.Adam(lr=1e-3)`, masked MSE (sum of "
        "squared errors over valid chunk entries / their count), a random batch gathered "
        "from 5000 pre-built samples each step, `torch.set_num_threads(1|2)`, 30 warm-up "
        "steps, median of three 3 s windows; CPU only (PyPI's wheel, no GPU on this machine). "
        f"PyTorch's BLAS: {next((l.strip() for l in torch_res['torch_config_parallel'] if 'Math Kernel' in l or 'BLAS' in l), 'see torch.__config__')}. "
        f"{len(rounds)} alternating rounds (ours, PyTorch, ours, …), because this machine's "
        "speed drifts by tens of per cent over minutes; the table gives the median of the "
        f"per-round figures. Per round: {per_round}."
        + (
            " **PyTorch's 2-thread figures collapsed in this run** ("
            + "; ".join(contention)
            + "): its OpenMP workers spin-wait for each other, and with the 2 cores "
            "shared with other work one of them is often descheduled. The 2-thread ratios "
            "then say more about the machine's load than about either library; the "
            "1-thread rows are the fair comparison."
            if contention
            else ""
        )
    )

    # 2b. inference
    inf_ns = criterion_median_ns(work, "inference/act_3x256_in32_chunk16x7", "inference")
    layer_ns = criterion_median_ns(work, "inference/gemv_256x256_l2_resident", "inference")
    layer_gib_s = 256 * 256 * 4 / layer_ns * 1e9 / 2**30
    ti = load_json(os.path.join(res, "torch_infer.json"))
    rows.append(
        (
            "Policy inference, one observation → one 16 × 7 chunk, MLP 32→3×256→112, "
            "batch 1, 1 thread: µs per call (lower is better)",
            f"{inf_ns / 1e3:.2f} µs",
            f"{ti['no_grad_us_median']:.1f} µs (PyTorch {ti['torch_version']}, `no_grad`)",
            f"{inf_ns / 1e3 / ti['no_grad_us_median']:.3f} "
            f"(ours {ti['no_grad_us_median'] * 1e3 / inf_ns:.1f}× faster)",
            f"`{INFER_CMD}` (`inference/act_3x256_in32_chunk16x7`, criterion median) "
            f"vs `{TORCH_INFER_CMD}`",
        )
    )
    notes.append(
        "**Inference.** Ours: `Policy::act` (space-policy/benches/inference.rs): standardise "
        "the 32 features, the MLP's forward pass (one GEMV per layer, no allocation; "
        "with AVX-512 through weights packed in tiles of sixteen rows, `PackedMlp`, the "
        "same bits), "
        "de-standardise the 112 outputs into 16 `Action`s; criterion median. PyTorch: the "
        "same network and the same standardisation around it, batch 1, "
        "`torch.set_num_threads(1)`, under `torch.no_grad()`, median of three 2 s windows "
        f"after 2000 warm-up calls; under `torch.inference_mode()` it takes "
        f"{ti['inference_mode_us_median']:.1f} µs. The 672 KiB of f32 weights are read once "
        "per call, so the figure is set by the cache level they stream from: one 256 → 256 "
        f"layer whose 256 KiB stay in L2 (`inference/gemv_256x256_l2_resident`) took "
        f"{layer_ns / 1e3:.2f} µs in this run ({layer_gib_s:.0f} GiB/s), at which rate the "
        f"policy's weights alone take {672 * 1024 / (layer_gib_s * 2**30) * 1e6:.2f} µs."
    )

    # 3. MCAP
    rust = {}
    with open(os.path.join(res, "mcap_rust.jsonl")) as f:
        for line in f:
            if line.strip():
                d = json.loads(line)
                rust[os.path.basename(d["file"]) + "|" + str(d["bytes"])] = d
    py = load_json(os.path.join(res, "mcap_python.json"))
    crit_mcap = {}
    for comp in ("None", "Lz4", "Zstd"):
        ns = criterion_median_ns(work, f"mcap_read_steps/{comp}", "mcap")
        crit_mcap[comp] = 30000 / (ns * 1e-9)
    for p in py["files"]:
        key = os.path.basename(p["file"]) + "|" + str(p["bytes"])
        if key not in rust:
            die(f"no Rust timing for {p['file']}")
        rd = rust[key]
        if rd["steps"] != p["steps"] or rd["episodes"] != p["episodes"]:
            die(f"Rust and Python disagree on {p['file']}: {rd} vs {p}")
        name = os.path.basename(p["file"])
        if name.startswith("synthetic-"):
            comp = name[len("synthetic-") : -len(".mcap")]
            what = (
                f"synthetic 100 × 300 steps, {comp} chunks, {p['bytes'] / 1e6:.1f} MB"
            )
        else:
            what = (
                f"datasets-sample/fr3-pnp-box ({p['episodes']} episodes, {p['steps']} steps, "
                f"zstd, {p['bytes'] / 1e6:.1f} MB)"
            )
        rows.append(
            (
                f"MCAP read into typed episodes, {what}: steps/s (higher is better)",
                f"{fmt_rate(rd['steps_per_s'])}",
                f"{fmt_rate(p['struct_steps_per_s'])} (Python mcap {py['versions']['mcap']} + struct)",
                f"{rd['steps_per_s'] / p['struct_steps_per_s']:.0f} (ours faster)"
                if rd["steps_per_s"] > p["struct_steps_per_s"]
                else f"{rd['steps_per_s'] / p['struct_steps_per_s']:.2f} (Python faster)",
                f"`{MCAP_RUST_CMD}` vs `{MCAP_PY_CMD}`",
            )
        )
    extra_py = []
    for p in py["files"]:
        s = (
            f"{os.path.basename(p['file'])}: raw iteration {fmt_rate(p['raw_messages_per_s'])} "
            f"messages/s ({p['messages']} messages)"
        )
        if "ros2_steps_per_s" in p:
            s += f", mcap_ros2 generic decode {fmt_rate(p['ros2_steps_per_s'])} steps/s"
        extra_py.append(s)
    notes.append(
        "**MCAP read.** Both sides read the same files: `space-core/examples/read_throughput.rs` "
        "writes the synthetic dataset of space-core/benches/mcap_read.rs (100 episodes × 300 "
        "steps, 7 joints, 20 task observations, a command per step; one file per chunk "
        "compression) and times `read_episodes` (typed `Episode`s; CRCs checked; the "
        "`/tcp_pose` channel skipped) on those and on the shipped sample dataset, median of 10. "
        "Python: `mcap` `make_reader(validate_crcs=True)`, `iter_messages(log_time_order=False)`, "
        "each `/step` CDR message decoded with `struct.unpack_from` into a per-step tuple, "
        "`/episode` JSON with `json.loads`, `/tcp_pose` passed over undecoded; median of 5. "
        "Slower Python variants on the same files: "
        + "; ".join(extra_py)
        + ". Criterion's own `mcap_read/steps` in this run (same synthetic data, files it "
        "writes itself): "
        + ", ".join(f"{c} {fmt_rate(v)} steps/s" for c, v in crit_mcap.items())
        + f" (`{MCAP_CRIT_CMD}`)."
    )

    # 4. adapter: three rounds, the round of the median ratio to the bare math reported
    adapter_rounds = sorted(
        int(d.split("-")[1])
        for d in os.listdir(os.path.join(work, "criterion"))
        if re.fullmatch(r"adapter-\d+", d)
    )
    if not adapter_rounds:
        die("no adapter rounds in this run's criterion results")
    per_adapter = []
    for r in adapter_rounds:
        def ns(case, r=r):
            return criterion_median_ns(work, f"adapter-{r}/adapter/{case}", f"adapter_{r}")
        per_adapter.append(
            {
                "round": r,
                "lms": ns("command_plus_observe_lms"),
                "bare": ns("bare_lms_math_baseline"),
                "nlms": ns("command_plus_observe_nlms"),
                "rls": ns("command_plus_observe_rls"),
            }
        )
    for a in per_adapter:
        a["ratio"] = a["lms"] / a["bare"]
    mid = sorted(per_adapter, key=lambda a: a["ratio"])[len(per_adapter) // 2]
    lms_ns, bare_ns, nlms_ns, rls_ns = mid["lms"], mid["bare"], mid["nlms"], mid["rls"]
    adapter_per_round = "; ".join(
        f"round {a['round']}: {a['lms']:.1f} / {a['bare']:.1f} ns = {a['ratio']:.2f}×"
        for a in per_adapter
    )
    npl = load_json(os.path.join(res, "numpy_lms.json"))
    rows.append(
        (
            "Action adapter, one 6×6 LMS command + observe: ns per update (lower is better)",
            f"{lms_ns:.1f} ns (bare LMS math {bare_ns:.1f} ns: {lms_ns / bare_ns:.2f}×)",
            f"{npl['ns_per_update_median']:.0f} ns (numpy {npl['numpy_version']}, bare math)",
            f"{lms_ns / npl['ns_per_update_median']:.4f} "
            f"(ours {npl['ns_per_update_median'] / lms_ns:.0f}× faster)",
            f"`{ADAPTER_CMD}` (`command_plus_observe/lms`) vs `{NUMPY_CMD}`",
        )
    )
    notes.append(
        "**Adapter.** Ours: `ActionAdapter::command` + `observe` with `UpdateRule::Lms` "
        "(clipping, checks and bookkeeping included), criterion median; the bare arithmetic "
        "(two 6×6 mat-vecs and a rank-1 update, `adapter/bare_lms_math_baseline`) in "
        f"parentheses; NLMS {nlms_ns:.1f} ns, RLS {rls_ns:.1f} ns in the same round. "
        f"{len(per_adapter)} rounds of the criterion group, the round with the median ratio "
        f"to the bare arithmetic shown ({adapter_per_round}). numpy: "
        "the bare arithmetic only (`W @ t + b`, `W @ o + b - u`, `W -= mu * outer(e, o)`, "
        "`b -= mu * e`), one update per Python iteration as a control loop runs it, float64, "
        "median of 5 runs of 50 000 updates: a scale reference, not a like-for-like "
        "implementation."
    )

    # 5. reproduce
    rp = os.path.join(res, "reproduce.json")
    if os.path.exists(rp):
        wall = load_json(rp)["wall_s"]
        ours_repro = f"{wall:.0f} s ({wall / 60:.1f} min)"
    else:
        ours_repro = "not measured in this run (`--skip-reproduce`)"
    rows.append(
        (
            "`space reproduce --quick`: wall time, all experiments, default threads",
            ours_repro,
            "—",
            "—",
            f"`{REPRO_CMD}` {REPRO_NOTE}",
        )
    )

    cr = lock_versions(root, ["rapier3d-f64", "mcap", "nalgebra", "criterion"])
    load0 = open(os.path.join(res, "load-start.txt")).read().strip()
    load1 = open(os.path.join(res, "load-end.txt")).read().strip()
    lines = []
    lines.append("# Benchmarks: space-rs against same-run anchors")
    lines.append("")
    lines.append(
        "Generated by `bash bench/anchors.sh` (see bench/); every anchor was measured in the "
        "same run, on the same machine, right after (or alternating with) our figure. "
        "Ratios are ours / anchor of the quantity in that row. Not part of CI."
    )
    lines.append("")
    lines.append(f"- Date: {mach['date']}")
    detail = f" ({mach['cpu_detail']})" if mach.get("cpu_detail") else ""
    lines.append(f"- Machine: {mach['cpu']}{detail}, {mach['cpus']} CPUs, {mach['mem']} memory")
    lines.append(f"- Load: start `{load0}`; end `{load1}`")
    lines.append(f"- Rust: {mach['rustc']}; tree {mach['git']}")
    lines.append(
        "- Crates: " + ", ".join(f"{k} {v}" for k, v in cr.items())
    )
    lines.append(
        f"- Python: {mach['python']}; "
        + ", ".join(
            f"{n} {pkg(n)}"
            for n in ("mujoco", "torch", "numpy", "mcap", "mcap-ros2-support", "zstandard", "lz4")
        )
    )
    load_file = os.path.join(res, "load.txt")
    if os.path.exists(load_file):
        secs = []
        for line in open(load_file):
            parts = line.rstrip("\n").split("\t")
            if len(parts) == 3:
                secs.append(f"{parts[0]} {parts[1].split()[0]} (waited {parts[2]} s)")
        if secs:
            lines.append("- 1-minute load average at each section's start: " + ", ".join(secs))
    lines.append("")
    lines.append("| quantity | ours | anchor | ours / anchor | command |")
    lines.append("|---|---|---|---|---|")
    for q, o, a, rt, c in rows:
        lines.append(f"| {q} | {o} | {a} | {rt} | {c} |")
    lines.append("")
    lines.append("## What each row measures")
    lines.append("")
    for n in notes:
        lines.append(n)
        lines.append("")
    lines.append(
        "**reproduce --quick.** Wall time of the whole quick preset of `space reproduce` "
        "(every experiment of the paper in simulation, all cores), the release binary "
        "already built; no anchor."
    )
    lines.append("")
    lines.append(
        "The machine is shared (2 cores, other work running): figures can move by 10–20 % "
        "between runs; compare within one run of the script, not across runs."
    )
    profile = os.path.join(args.work, "results", "profile-physics.md")
    if os.path.exists(profile):
        lines.append("")
        lines.append("## Profile: one physics step")
        lines.append("")
        lines.append(
            "Where the CPU time of one rapier step goes (the `step/1x4` case of the physics row: "
            "FR3 + table + box, 1 kHz, constant torque), sampled with `perf` by "
            "`bash bench/profile-physics.sh 8` in the same run; shares of the bench "
            "process's samples, grouped by symbol."
        )
        lines.append("")
        with open(profile) as f:
            lines.extend(l.rstrip("\n") for l in f if l.startswith("|"))
    lines.extend(reproduce_profiles(args.work, root))
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")


def reproduce_profiles(work, root):
    """The stage tables of this run's `reproduce --quick` (if it ran) and of
    the committed full run (if its results.json has stage times)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "profile_reproduce", os.path.join(os.path.dirname(__file__), "profile-reproduce.py")
    )
    prof = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(prof)
    out = []
    for path, title, note in [
        (
            os.path.join(work, "reproduce", "results.json"),
            "## Profile: this run's `reproduce --quick`",
            "timed in this run",
        ),
        (
            os.path.join(root, "results", "reproduce-full", "results.json"),
            "## Profile: the committed `reproduce --full`",
            "not timed in this run: read from `results/reproduce-full/results.json`",
        ),
    ]:
        if not os.path.exists(path):
            continue
        results = load_json(path)
        try:
            table = prof.profile_lines(results)
        except ValueError:
            continue
        out += [
            "",
            title,
            "",
            f"Where the wall time went ({note}; `python3 bench/profile-reproduce.py "
            f"results.json`): {prof.describe(results)}. Recording, training and rollouts "
            "(each evaluation with its adapter calibration) are timed by `space reproduce` "
            "itself; the trainings of an experiment run at once, as do its evaluations; "
            "other is each experiment's own measurements (replays, tracking runs, "
            "trajectory calibrations) and its report.",
            "",
        ]
        out += table
    return out


if __name__ == "__main__":
    main()
