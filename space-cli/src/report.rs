//! `report.md` from the results of `reproduce` ([`crate::results`] only).

use crate::experiments::verdict::{Verdict, RULE};
use crate::results::{show_tally, ReproduceResults, Stages};
use std::fmt::Write;

/// The report: a summary of the verdicts and the one rule they follow;
/// the physics calibration (the replay targets and where the simulation
/// sits); the learner's base success on each robot that recorded its data;
/// then one section per experiment with its protocol, its table (paper
/// beside simulation), its claims with their intervals and verdicts, and
/// its plots.
pub fn markdown(r: &ReproduceResults) -> String {
    let mut s = String::new();
    let tally = show_tally(r.claims());
    let _ = writeln!(s, "# SPACE in simulation: reproduction report\n");
    let _ = writeln!(
        s,
        "Preset `{}` ({} rollouts per condition, {} for ablations, {} training seed(s), trained with {}, {}), \
         seed {}, {} on {}; this invocation took {:.0} s ({}; steps found in its cache are reused, not re-run){}.\n",
        r.preset.name,
        r.preset.rollouts,
        r.preset.ablation_rollouts,
        r.preset.seeds,
        r.preset.train_budget_text(),
        match r.preset.ensemble_decay {
            None => "chunks executed 4 of 16, then re-planned, as in the paper".to_string(),
            Some(d) => format!(
                "**chunks executed by temporal ensembling (decay {d}; delta accumulation 4 of 16), \
                 not the paper's 4 of 16**"
            ),
        },
        r.seed,
        r.date,
        r.machine,
        r.wall_s,
        r.experiments
            .iter()
            .fold(Stages::default(), |a, e| a.plus(e.stages))
            .show(r.wall_s),
        if r.shard.count > 1 {
            format!(" (shard {}/{})", r.shard.index, r.shard.count)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "**Claims: {tally}.** Success rates are pooled over training seeds with \
         Wilson 95 % intervals in brackets; every method in a row meets the same evaluation \
         layouts and rollout seeds. The physics, controllers and training settings are fixed \
         once for all experiments; a claim that does not reproduce is reported as such.\n"
    );
    let _ = writeln!(s, "{RULE}\n");
    let _ = writeln!(
        s,
        "| experiment | claim | rule | measured | 95 % interval | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for e in &r.experiments {
        for c in &e.claims {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                e.id,
                c.claim,
                c.rule,
                c.measured,
                c.show_intervals(),
                match c.verdict {
                    Verdict::Reproduced => "reproduced".to_string(),
                    v => format!("**{v}**"),
                }
            );
        }
    }
    physics_calibration(r, &mut s);
    base_success(r, &mut s);
    for e in &r.experiments {
        let _ = writeln!(s, "\n## {} (`{}`)\n", e.title, e.id);
        let _ = writeln!(s, "{}\n", e.protocol);
        let _ = writeln!(s, "| condition | paper | simulation |");
        let _ = writeln!(s, "|---|---|---|");
        for row in &e.rows {
            let _ = writeln!(s, "| {} | {} | {} |", row.condition, row.paper, row.sim);
        }
        let _ = writeln!(s);
        for c in &e.claims {
            let _ = writeln!(
                s,
                "- {}: **{}** — {}; {} (rule: {}).",
                c.claim,
                c.verdict,
                c.measured,
                c.show_intervals(),
                c.rule
            );
            if let Some(why) = &c.why {
                let _ = writeln!(s, "  - Why: {why}");
            }
        }
        if !e.failures.is_empty() {
            let _ = writeln!(s, "\nHow the failed rollouts ended:\n");
            for f in &e.failures {
                let _ = writeln!(s, "- {}.", f.show());
            }
        }
        for p in &e.plots {
            let _ = writeln!(s, "\n![{}]({p})", e.title);
        }
        let _ = writeln!(s, "\n_{:.0} s: {}._", e.wall_s, e.stages.show(e.wall_s));
    }
    s
}

/// The replay experiment's rows (recorded commands and Δp + adapter replayed
/// on another arm, against the paper's measurements on real robots): the
/// physics targets, first, because every other experiment rests on them.
fn physics_calibration(r: &ReproduceResults, s: &mut String) {
    let Some(e) = r.experiments.iter().find(|e| e.id == "replay") else {
        return;
    };
    let _ = writeln!(
        s,
        "\n## Physics calibration: where the simulation sits\n\n\
         The simulated arms are calibrated against physical measurements only (datasheets and the \
         paper's replay table), never against a claim. The replay of recorded demos is that \
         table's measurement (section `replay` below has its protocol and claims):\n"
    );
    let _ = writeln!(s, "| replay | paper (real robots) | simulation |");
    let _ = writeln!(s, "|---|---|---|");
    for row in &e.rows {
        let _ = writeln!(s, "| {} | {} | {} |", row.condition, row.paper, row.sim);
    }
}

/// The in-domain rows: each policy evaluated where its training data was
/// recorded (the conditions the table marks as home: FR3 unit 1 at 15 Hz,
/// the UR5-only policies on the UR5), so a gap in an experiment can be told
/// from a learner that fails at home.
fn base_success(r: &ReproduceResults, s: &mut String) {
    if r.experiments.iter().all(|e| e.home.is_empty()) {
        return;
    }
    let _ = writeln!(
        s,
        "\n## The learner on the robot that recorded its data\n\n\
         Every comparison below is between policies that should work where their data was \
         recorded; these are their success rates there (Wilson 95 % intervals).\n"
    );
    let _ = writeln!(s, "| experiment | condition | success |");
    let _ = writeln!(s, "|---|---|---|");
    for e in &r.experiments {
        for h in &e.home {
            let _ = writeln!(s, "| {} | {} | {} |", e.id, h.condition, h.rate.show());
        }
    }
}

#[cfg(test)]
mod tests {
    /// The report opens with the verdicts, then the physics calibration,
    /// then the learner's base success on each robot, then the experiments;
    /// read from the committed `--quick` run.
    #[test]
    fn the_report_shows_physics_then_base_success_then_the_experiments() {
        let r: crate::results::ReproduceResults =
            serde_json::from_str(include_str!("../../results/reproduce-quick/results.json"))
                .unwrap();
        let md = super::markdown(&r);
        let at = |h: &str| {
            md.find(h)
                .unwrap_or_else(|| panic!("no {h:?} in the report"))
        };
        let claims = at("| experiment | claim | rule |");
        let physics = at("## Physics calibration");
        let base = at("## The learner on the robot that recorded its data");
        let first = at("(`replay`)");
        assert!(claims < physics && physics < base && base < first);
        // the base-success table lists the conditions the table marks as
        // home: FR3 unit 1 and the UR5-only policies on the UR5
        let section = &md[base..first];
        assert!(section.contains("| unit | unit 1: SPACE |"), "{section}");
        assert!(section.contains("| unit | unit 1: commands |"), "{section}");
        assert!(
            section.contains("| zero-shot | in-domain control: SPACE on the UR5 |"),
            "{section}"
        );
        assert!(
            section.contains("| cotrain | stack: in-domain control, UR5-only SPACE on the UR5 |"),
            "{section}"
        );
        // the physics table repeats the replay rows
        assert!(md[physics..base].contains("UR5 → FR3: commands"));
    }
}
