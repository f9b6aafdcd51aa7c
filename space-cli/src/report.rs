//! `report.md` from the results of `reproduce` ([`crate::results`] only).

use crate::experiments::verdict::{Verdict, RULE};
use crate::results::{show_tally, ReproduceResults};
use std::fmt::Write;

/// The report: a summary of the verdicts and the one rule they follow,
/// then one section per experiment with its protocol, its table (paper
/// beside simulation), its claims with their intervals and verdicts, and
/// its plots.
pub fn markdown(r: &ReproduceResults) -> String {
    let mut s = String::new();
    let tally = show_tally(r.claims());
    let _ = writeln!(s, "# SPACE in simulation: reproduction report\n");
    let _ = writeln!(
        s,
        "Preset `{}` ({} rollouts per condition, {} for ablations, {} training seed(s), trained with {}), \
         seed {}, {} on {}; this invocation took {:.0} s (steps found in its cache are reused, not re-run){}.\n",
        r.preset.name,
        r.preset.rollouts,
        r.preset.ablation_rollouts,
        r.preset.seeds,
        r.preset.train_budget_text(),
        r.seed,
        r.date,
        r.machine,
        r.wall_s,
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
        }
        for p in &e.plots {
            let _ = writeln!(s, "\n![{}]({p})", e.title);
        }
        let _ = writeln!(s, "\n_{:.0} s._", e.wall_s);
    }
    s
}
