//! The paper's experiments as data: every condition with the paper's figure
//! for it, every claim with its test and the paper's numbers it is judged
//! against (by the one rule of [`super::verdict`]). The paper's numbers live
//! here and nowhere else; the report quotes them from here. Where the paper
//! states a claim in words only, the number it is judged against is stated
//! here, with the reason beside it. A new condition is one
//! line (and, for a new experiment, a function that makes its data and
//! policies: see [`super`]).

use super::spec::PaperFigure::{
    Completion, Gap, GapOverCommands, KeptWithCompletion, Loss, Mm, MmAndSuccess, MmRange, Success,
    Words,
};
use super::spec::Trained::{Command as CMD, Delta, Fr3Only, SourceOnly, SourceOnlyCommand};
use super::spec::{
    ClaimSpec, Condition, Deploy, ExperimentSpec, Paper, PaperFigure, Show, Test, BASELINE, OTHER,
    SPACE,
};
use crate::engine::ExecutorKind::{
    Accumulate, Adapter, AdapterOffline, AdapterOnline, AdapterRls, Command, GainTuned, Raw,
};
use space_sim::tasks::TaskKind;

const NONE: PaperFigure = PaperFigure::None;
const U1: Deploy = Deploy::UNIT_1;
const U2: Deploy = Deploy::UNIT_2;
const UR5: Deploy = Deploy::UR5;
const fn roll(
    id: &'static str,
    label: &'static str,
    paper: PaperFigure,
    policy: super::spec::Trained,
    executor: crate::engine::ExecutorKind,
    deploy: Deploy,
    cache: &'static str,
) -> Condition {
    Condition::rollouts(id, label, paper, policy, executor, deploy, cache)
}
const fn measured(
    id: &'static str,
    label: &'static str,
    paper: PaperFigure,
    show: Show,
) -> Condition {
    Condition::measured(id, label, paper, show)
}

/// Every experiment, in report order.
pub static TABLE: [ExperimentSpec; 13] = [
    REPLAY,
    CALIB_TRAJ,
    COTRAIN,
    ZERO_SHOT,
    HAND,
    UNIT,
    MANY_UNITS,
    RATE,
    PAYLOAD,
    KP,
    RAW,
    ABLATION,
    ALTERNATIVES,
];

#[rustfmt::skip]
const REPLAY: ExperimentSpec = ExperimentSpec {
    id: "replay",
    title: "Replay tracking: recorded commands vs Δp + adapter",
    conditions: &[
        measured("ur5_on_fr3_commands", "UR5 → FR3: commands", MmRange(116.0, 170.0), Show::Mm).bar("UR5→FR3 commands", BASELINE),
        measured("ur5_on_fr3_adapter", "UR5 → FR3: Δp + adapter", MmRange(15.0, 20.0), Show::Mm).bar("UR5→FR3 Δp + adapter", SPACE),
        measured("unit1_on_unit1_commands", "FR3 unit 1 → unit 1: commands", Mm(6.3), Show::Mm).bar("unit 1→1 commands", OTHER),
        measured("unit1_on_unit2_commands", "FR3 unit 1 → unit 2: commands", Mm(32.6), Show::Mm).bar("unit 1→2 commands", BASELINE),
        measured("unit1_on_unit2_adapter", "FR3 unit 1 → unit 2: Δp + adapter", Words("much lower than commands"), Show::Mm).bar("unit 1→2 Δp + adapter", SPACE),
    ],
    claims: &[
        // The paper states the ratio in words ("≈ 7×"), beside ranges.
        ClaimSpec::new(
            "UR5 trajectories replay on the FR3 far better as Δp + adapter than as commands",
            "commands' / the adapter's mean error ≥ √ of the paper's ≈ {paper}× ({needed:.1}×), 95 % interval above 1",
            Test::Ratio { num: "ur5_on_fr3_commands", den: "ur5_on_fr3_adapter" },
        ).paper(Paper::Stated(7.0)),
        // Unit 2 / unit 1 from the figures (32.6 / 6.3 mm); the adapter's
        // error on unit 2 is "much lower" in words only: judged against 4×,
        // whose square root is the 2× this table asked before the one rule.
        ClaimSpec::new(
            "commands from unit 1 track worse on unit 2; Δp + adapter much better",
            "unit-2 / unit-1 command error ≥ √ of the paper's {paper:.1}× ({needed:.1}×) and unit-2 command / adapter error ≥ √{much} ({needed2}×), 95 % intervals above 1",
            Test::Worse { worse: "unit1_on_unit2_commands", than: "unit1_on_unit1_commands", adapter: "unit1_on_unit2_adapter", much: 4.0 },
        ),
    ],
    success_plot: false,
};

#[rustfmt::skip]
const CALIB_TRAJ: ExperimentSpec = ExperimentSpec {
    id: "calib-traj",
    title: "Calibration trajectories",
    conditions: &[
        measured("random", "random", Mm(6.39), Show::Mm).bar("random", SPACE),
        measured("circle", "circle", Mm(66.96), Show::Mm).bar("circle", OTHER),
        measured("square", "square", Mm(143.94), Show::Mm).bar("square", BASELINE),
    ],
    claims: &[ClaimSpec::new(
        "the random calibration motion gives the lowest replay error (random < circle < square)",
        "circle / random error ≥ √ of the paper's {paper:.1}× ({needed:.1}×) and square / random ≥ √ of its {paper2:.1}× ({needed2:.1}×), 95 % intervals above 1",
        Test::Lowest { best: "random", others: &["circle", "square"] },
    )],
    success_plot: false,
};

#[rustfmt::skip]
const COTRAIN: ExperimentSpec = ExperimentSpec {
    id: "cotrain",
    title: "UR5 + FR3 co-training",
    conditions: &[
        roll("{t}_space", "{t}: SPACE co-train", NONE, Delta, Adapter, U1, "cotrain-{t}-space").bar("{t} SPACE co-train", SPACE),
        roll("{t}_command", "{t}: command co-train", NONE, CMD, Command, U1, "cotrain-{t}-command").bar("{t} command co-train", BASELINE),
        roll("{t}_fr3_only", "{t}: FR3-only (SPACE)", NONE, Fr3Only, Adapter, U1, "fr3only-{t}-space").bar("{t} FR3-only", OTHER),
        roll("{t}_ur5_space", "{t}: in-domain control, UR5-only SPACE on the UR5", NONE, SourceOnly, Adapter, UR5, "ur5only-{t}-space").bar("{t} UR5-only SPACE on UR5", OTHER).home(),
        roll("{t}_ur5_command", "{t}: in-domain control, UR5-only commands on the UR5", NONE, SourceOnlyCommand, Command, UR5, "ur5only-{t}-command").bar("{t} UR5-only commands on UR5", OTHER).home(),
        measured("average", "average: SPACE − command", Gap(30.0), Show::Pp),
    ],
    claims: &[
        ClaimSpec::new(
            "SPACE co-training beats command co-training (+{paper} % average)",
            "gap pooled over the tasks ≥ {half} pp, 95 % interval above 0",
            Test::Gap { space: "{t}_space", base: "{t}_command" },
        ).paper(Paper::Of("average")).averaged().explained_by(&["{t}_ur5_space", "{t}_ur5_command"]),
        // "Above" in words only: judged against 0 pp (a plain ordering).
        ClaimSpec::new(
            "SPACE co-training is above FR3-only training",
            "SPACE co-train − FR3-only pooled over the tasks: 95 % interval above 0 pp",
            Test::Gap { space: "{t}_space", base: "{t}_fr3_only" },
        ).paper(Paper::Stated(0.0)).averaged().explained_by(&["{t}_ur5_space"]),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const ZERO_SHOT: ExperimentSpec = ExperimentSpec {
    id: "zero-shot",
    title: "UR5-only zero-shot (sweep)",
    conditions: &[
        roll("space", "SPACE", Success(92.0), Delta, Adapter, U1, "zeroshot-space").bar("SPACE", SPACE),
        roll("command", "commands", Success(0.0), CMD, Command, U1, "zeroshot-command").bar("commands", BASELINE),
        roll("ur5_space", "in-domain control: SPACE on the UR5", NONE, Delta, Adapter, UR5, "zeroshot-ur5-space").bar("SPACE on UR5 (control)", OTHER).home(),
        roll("ur5_command", "in-domain control: commands on the UR5", NONE, CMD, Command, UR5, "zeroshot-ur5-command").bar("commands on UR5 (control)", OTHER).home(),
    ],
    claims: &[ClaimSpec::gap("UR5-only data transfers zero-shot with SPACE, not with commands", "space", "command")
        .explained_by(&["ur5_space", "ur5_command"])],
    success_plot: true,
};

#[rustfmt::skip]
const HAND: ExperimentSpec = ExperimentSpec {
    id: "hand",
    title: "Hand-held gripper + FR3 co-training (pnp-box)",
    conditions: &[
        roll("space", "SPACE", GapOverCommands(50.0), Delta, Adapter, U1, "hand-space").bar("SPACE", SPACE),
        roll("command", "commands", NONE, CMD, Command, U1, "hand-command").bar("commands", BASELINE),
    ],
    claims: &[ClaimSpec::gap("hand-held data helps through SPACE (+{paper} %)", "space", "command")],
    success_plot: true,
};

#[rustfmt::skip]
const UNIT: ExperimentSpec = ExperimentSpec {
    id: "unit",
    title: "Unit 1 → unit 2 (pnp-box)",
    conditions: &[
        roll("unit1_command", "unit 1: commands", Success(98.0), CMD, Command, U1, "unit1-command").bar("unit 1 commands", BASELINE).home(),
        roll("unit1_space", "unit 1: SPACE", NONE, Delta, Adapter, U1, "unit1-space").bar("unit 1 SPACE", SPACE).home(),
        roll("unit2_command", "unit 2: commands", Success(18.0), CMD, Command, U2, "unit2-command").bar("unit 2 commands", BASELINE),
        roll("unit2_space", "unit 2: SPACE", Success(84.0), Delta, Adapter, U2, "unit2-space").bar("unit 2 SPACE", SPACE),
    ],
    claims: &[
        ClaimSpec::new(
            "a command policy collapses on another unit of the same robot",
            "unit-1 − unit-2 command success ≥ {half} pp (½ of the paper's {paper}), 95 % interval above 0",
            Test::Drop { from: "unit1_command", to: "unit2_command" },
        ),
        ClaimSpec::gap("SPACE holds on unit 2", "unit2_space", "unit2_command"),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const MANY_UNITS: ExperimentSpec = ExperimentSpec {
    id: "many-units",
    title: "Many-unit data (DROID-like fleet)",
    conditions: &[
        roll("{t}_space", "{t}: SPACE", NONE, Delta, Adapter, U2, "fleet-{t}-space").bar("{t} SPACE", SPACE),
        roll("{t}_command", "{t}: commands", NONE, CMD, Command, U2, "fleet-{t}-command").bar("{t} commands", BASELINE),
    ],
    claims: &[ClaimSpec::gap("{t}: SPACE +{paper} % over commands on fleet data", "{t}_space", "{t}_command")
        .paper(Paper::PerTask(&[(TaskKind::MarkerToCup, 80.0), (TaskKind::MarkerFromCup, 84.0)]))],
    success_plot: true,
};

#[rustfmt::skip]
const RATE: ExperimentSpec = ExperimentSpec {
    id: "rate",
    title: "Control rate 15 → 30 Hz (pnp-box)",
    conditions: &[
        roll("hz15_command", "15 Hz: commands", NONE, CMD, Command, U1.rate(15.0), "unit1-command").bar("15 Hz commands", BASELINE),
        roll("hz15_space", "15 Hz: SPACE", Completion(12.4), Delta, Adapter, U1.rate(15.0), "unit1-space").show(Show::RateAndCompletion).bar("15 Hz SPACE", SPACE),
        roll("hz30_command", "30 Hz: commands", Loss(48.0), CMD, Command, U1.rate(30.0), "rate30-command").bar("30 Hz commands", BASELINE),
        roll("hz30_space", "30 Hz: SPACE", KeptWithCompletion(8.1), Delta, Adapter, U1.rate(30.0), "rate30-space").show(Show::RateAndCompletion).bar("30 Hz SPACE", SPACE),
    ],
    claims: &[
        // "Success kept" in words only: a loss of up to 15 pp is tolerated.
        ClaimSpec::new(
            "SPACE keeps its success at 30 Hz",
            "30 Hz − 15 Hz SPACE success: 95 % interval above −{tolerance} pp",
            Test::Kept { from: "hz15_space", to: "hz30_space", tolerance: 15.0 },
        ).paper(Paper::None),
        // The paper's ratio of its median completions (12.4 / 8.1 s);
        // simulated: the ratio of the mean completions of the successes.
        ClaimSpec::new(
            "SPACE finishes faster at 30 Hz ({hz15_space} s → {hz30_space} s)",
            "15 Hz / 30 Hz mean completion ≥ √ of the paper's {paper:.2}× ({needed:.2}×), 95 % interval above 1",
            Test::Faster { from: "hz15_space", to: "hz30_space" },
        ),
        ClaimSpec::new(
            "commands lose success at 30 Hz (−{paper} %)",
            "15 Hz − 30 Hz command success ≥ {half} pp, 95 % interval above 0",
            Test::Drop { from: "hz15_command", to: "hz30_command" },
        ),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const PAYLOAD: ExperimentSpec = ExperimentSpec {
    id: "payload",
    title: "Payload 90 g → 530 g (pnp-box)",
    conditions: &[
        roll("command", "commands", Success(0.0), CMD, Command, U1.object_mass(0.53), "payload-command").bar("commands", BASELINE),
        roll("space", "SPACE", Success(92.0), Delta, Adapter, U1.object_mass(0.53).traced(), "payload-space").bar("SPACE", SPACE),
        measured("bias_z_rise_mm", "adapter b_z, 1–3 s after the grasp − before", Words("rises"), Show::SignedMm),
    ],
    claims: &[
        ClaimSpec::gap("SPACE handles a 530 g payload, commands do not", "space", "command"),
        // "Rises" in words only: judged against 0 mm.
        ClaimSpec::new(
            "the adapter's z bias rises after the grasp",
            "mean over the rollouts of b_z 1–3 s after the grasp − in the 0.5 s before: 95 % interval above 0 mm",
            Test::Positive { of: "bias_z_rise_mm" },
        ).paper(Paper::Stated(0.0)),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const KP: ExperimentSpec = ExperimentSpec {
    id: "kp",
    title: "Controller stiffness Kp × 0.5 / × 1.5 (pnp-box)",
    conditions: &[
        roll("kp0.5_command", "Kp × 0.5: commands", Success(25.0), CMD, Command, U1.kp(0.5), "kp0.5-command").bar("Kp × 0.5 commands", BASELINE),
        roll("kp0.5_space", "Kp × 0.5: SPACE", Success(95.0), Delta, Adapter, U1.kp(0.5), "kp0.5-space").bar("Kp × 0.5 SPACE", SPACE),
        roll("kp1.5_command", "Kp × 1.5: commands", Success(0.0), CMD, Command, U1.kp(1.5), "kp1.5-command").bar("Kp × 1.5 commands", BASELINE),
        roll("kp1.5_space", "Kp × 1.5: SPACE", Success(100.0), Delta, Adapter, U1.kp(1.5), "kp1.5-space").bar("Kp × 1.5 SPACE", SPACE),
    ],
    claims: &[
        ClaimSpec::gap("SPACE is robust to Kp × 0.5, commands are not", "kp0.5_space", "kp0.5_command"),
        ClaimSpec::gap("SPACE is robust to Kp × 1.5, commands are not", "kp1.5_space", "kp1.5_command"),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const RAW: ExperimentSpec = ExperimentSpec {
    id: "raw",
    title: "Δp policy executed without the adapter",
    conditions: &[
        roll("raw", "Δp raw", Success(0.0), Delta, Raw, U1, "unit1-raw").bar("Δp raw", BASELINE),
        roll("space", "Δp + adapter", NONE, Delta, Adapter, U1, "unit1-space").bar("Δp + adapter", SPACE),
    ],
    // The paper gives raw 0 % but no adapter figure in this setting (unit 1,
    // 15 Hz): the gap is judged against 60 pp, whose half is the 30 pp this
    // table asked before the one rule (the paper's Δp + adapter reaches
    // 92–100 % on pnp-box elsewhere, so 60 pp understates its gap).
    claims: &[ClaimSpec::new(
        "a Δp policy without the adapter fails (under-reach)",
        "adapter − raw success ≥ ½ × {paper} pp ({half:.0} pp), 95 % interval above 0",
        Test::Gap { space: "space", base: "raw" },
    ).paper(Paper::Stated(60.0))],
    success_plot: true,
};

#[rustfmt::skip]
const ABLATION: ExperimentSpec = ExperimentSpec {
    id: "ablation",
    title: "Adapter ablation (pnp-box)",
    conditions: &[
        roll("offline_online", "offline + online", Success(96.0), Delta, Adapter, U2.ablation(), "abl-full").bar("offline + online", SPACE),
        roll("offline_only", "offline only", Success(15.0), Delta, AdapterOffline, U2.ablation(), "abl-offline").bar("offline only", OTHER),
        roll("online_only", "online only", Success(0.0), Delta, AdapterOnline, U2.ablation(), "abl-online").bar("online only", OTHER),
        roll("online_continuous", "online continuous", Success(30.0), Delta, AdapterOnline, U2.ablation().continuous(), "abl-continuous").bar("online continuous", OTHER),
        roll("offline_rls", "beyond the paper: offline + RLS (λ = {lambda})", NONE, Delta, AdapterRls, U2.ablation(), "abl-rls").bar("offline + RLS", OTHER),
    ],
    claims: &[
        ClaimSpec::gap("offline + online beats offline only", "offline_online", "offline_only"),
        ClaimSpec::gap("offline + online beats online only", "offline_online", "online_only"),
        ClaimSpec::new(
            "online continuous is better than online only",
            "continuous − online only ≥ ½ × the paper's gap ({half:.0} pp), 95 % interval above 0",
            Test::Gap { space: "online_continuous", base: "online_only" },
        ),
    ],
    success_plot: true,
};

#[rustfmt::skip]
const ALTERNATIVES: ExperimentSpec = ExperimentSpec {
    id: "alternatives",
    title: "Alternatives to the adapter (pnp-box, FR3 unit 2)",
    conditions: &[
        roll("adapter", "adapter", MmAndSuccess(14.6, 94.0), Delta, Adapter, U2, "unit2-space").show(Show::MmAndRate).bar("adapter", SPACE),
        roll("gain_tuned", "gain tuning (chose Kp × {kp}, Kd × {kd})", MmAndSuccess(29.9, 20.0), Delta, GainTuned, U2, "unit2-gain-tuned").show(Show::MmAndRate).bar("gain tuning", BASELINE),
        roll("accumulate", "delta accumulation", MmAndSuccess(40.1, 45.0), Delta, Accumulate, U2, "unit2-accumulate").show(Show::MmAndRate).bar("delta accumulation", BASELINE),
    ],
    claims: &[
        ClaimSpec::gap("the adapter beats gain tuning", "adapter", "gain_tuned"),
        ClaimSpec::gap("the adapter beats delta accumulation", "adapter", "accumulate"),
        ClaimSpec::new(
            "the adapter tracks best ({adapter} vs {gain_tuned} vs {accumulate} mm)",
            "gain tuning's / the adapter's error ≥ √ of the paper's {paper:.2}× ({needed:.2}×) and accumulation's ≥ √ of its {paper2:.2}× ({needed2:.2}×), 95 % intervals above 1",
            Test::Lowest { best: "adapter", others: &["gain_tuned", "accumulate"] },
        ),
    ],
    success_plot: true,
};
