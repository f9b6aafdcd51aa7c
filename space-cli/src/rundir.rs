//! Where a command writes, so that runs are kept: without `--out`, each
//! run gets a new dated folder `out/<command>/<YYYYMMDD-HHMMSS>[-TAG]`
//! (UTC) and `out/<command>/latest` is pointed at it, so a later command's
//! default input (`space eval`'s `--model out/train/latest/model`) is the
//! previous run's. Every run folder holds `run.json`: the command and the
//! flags that decide its results. An explicit `--out` that holds a
//! different run of the command is refused (exit 2) unless `--overwrite`,
//! which deletes it first; the same run resumes as before (a killed
//! `train` from its checkpoint, `reproduce` from its cache; `--overwrite`
//! keeps a `reproduce` run's `cache/`). A folder
//! without `run.json` (from before it existed, or any other folder) is
//! taken as it is.

use crate::output::write_json;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file naming a folder's run.
pub const RUN_JSON: &str = "run.json";

/// Where runs go by default: `out/<command>/…`.
pub const OUT_ROOT: &str = "out";

/// What `--overwrite` keeps of a `reproduce` run: its cache, keyed by
/// configuration, so the new run reuses the datasets, checkpoints and
/// evaluations that still apply.
pub const KEPT_CACHE: &str = "cache";

/// The name of the link to the newest dated folder of a command.
pub const LATEST: &str = "latest";

/// The output flags every writing command shares.
#[derive(Clone, Debug, Default, Args)]
pub struct OutArgs {
    /// Output folder. Default: a new dated folder out/COMMAND/YYYYMMDD-HHMMSS[-TAG] (UTC),
    /// with out/COMMAND/latest pointing at it. A folder that holds a different run of this
    /// command (another run.json) is refused unless --overwrite; the same run resumes
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Suffix of the dated folder's name (letters, digits, `-`, `_`, `.`; not with --out)
    #[arg(long)]
    pub tag: Option<String>,
    /// Replace the run that --out holds: its files are deleted first (a reproduce run keeps its
    /// cache/, keyed by configuration, so the new run reuses what still applies)
    #[arg(long)]
    pub overwrite: bool,
    /// The folder [`OutArgs::resolve`] chose.
    #[arg(skip)]
    resolved: std::sync::OnceLock<PathBuf>,
}

/// What `run.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The subcommand (`train`, `eval`, …).
    pub command: String,
    /// The flags that decide the run's results, by long name (presentation
    /// and parallelism flags left out: `--json`, `--threads`, `--shard`, …).
    pub args: serde_json::Value,
}

impl OutArgs {
    /// The folder `command` (with flags `args`, minus the keys `ignore`)
    /// writes to, created, with its `run.json` written; see the [module
    /// docs](self).
    pub fn resolve<A: Serialize>(
        &self,
        command: &str,
        args: &A,
        ignore: &[&str],
    ) -> Result<PathBuf> {
        self.resolve_in(Path::new(OUT_ROOT), command, args, ignore, &utc_stamp())
    }

    /// The folder chosen by the first [`OutArgs::resolve`] (an error
    /// before it).
    pub fn dir(&self) -> Result<&Path> {
        self.resolved
            .get()
            .map(PathBuf::as_path)
            .context("the output folder is chosen (OutArgs::resolve) before it is used")
    }

    /// Whether no `--out` was given (the run goes to a dated folder).
    pub fn is_dated(&self) -> bool {
        self.out.is_none()
    }

    /// [`OutArgs::resolve`] with the root of the dated folders and the time
    /// stamp given; a second call returns the first one's folder.
    pub fn resolve_in<A: Serialize>(
        &self,
        root: &Path,
        command: &str,
        args: &A,
        ignore: &[&str],
        stamp: &str,
    ) -> Result<PathBuf> {
        if let Some(dir) = self.resolved.get() {
            return Ok(dir.clone());
        }
        let record = RunRecord {
            command: command.into(),
            args: identity(args, ignore)?,
        };
        let dir = match &self.out {
            Some(dir) => {
                if self.tag.is_some() {
                    usage!("--tag names a dated folder: drop it or --out");
                }
                claim(dir, &record, self.overwrite)?;
                dir.clone()
            }
            None => {
                let tag = match &self.tag {
                    Some(t) => {
                        let ok = !t.is_empty()
                            && t.chars()
                                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
                        if !ok {
                            usage!("--tag `{t}`: use letters, digits, `-`, `_` or `.`");
                        }
                        format!("-{t}")
                    }
                    None => String::new(),
                };
                let base = root.join(command);
                std::fs::create_dir_all(&base)
                    .with_context(|| format!("cannot create folder {}", base.display()))?;
                let dir = fresh(&base, &format!("{stamp}{tag}"))?;
                point_latest(&base, &dir)?;
                dir
            }
        };
        write_json(&dir.join(RUN_JSON), &record)?;
        Ok(self.resolved.get_or_init(|| dir).clone())
    }
}

/// `args` as JSON without the keys `ignore` (and `json`).
fn identity<A: Serialize>(args: &A, ignore: &[&str]) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(args)?;
    if let Some(map) = v.as_object_mut() {
        for k in ignore.iter().chain(&["json"]) {
            map.remove(*k);
        }
    }
    Ok(v)
}

/// Take `dir` for `record`: refuse a different run unless `overwrite`.
fn claim(dir: &Path, record: &RunRecord, overwrite: bool) -> Result<()> {
    let path = dir.join(RUN_JSON);
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let old: RunRecord = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a run record", path.display()))?;
    if &old == record {
        return Ok(());
    }
    if overwrite {
        // everything but a `reproduce` cache, which is keyed by
        // configuration: the new run reuses what still applies
        let entries = std::fs::read_dir(dir)
            .with_context(|| format!("cannot list {} to overwrite it", dir.display()))?;
        for entry in entries {
            let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
            if old.command == "reproduce" && entry.file_name() == KEPT_CACHE {
                continue;
            }
            let path = entry.path();
            let removed = if entry.file_type().is_ok_and(|t| t.is_dir()) {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.with_context(|| format!("cannot delete {} to overwrite it", path.display()))?;
        }
        return Ok(());
    }
    let what = if old.command != record.command {
        format!("a `{}` run", old.command)
    } else {
        format!(
            "a different `{}` run ({})",
            old.command,
            differences(&old.args, &record.args)
        )
    };
    usage!(
        "{} holds {what}: pass --overwrite to replace it, or choose another --out",
        dir.display()
    )
}

/// `--epochs 100 → 300, --seed 0 → 1`: the flags that differ.
fn differences(old: &serde_json::Value, new: &serde_json::Value) -> String {
    let (Some(a), Some(b)) = (old.as_object(), new.as_object()) else {
        return "other flags".into();
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let show = |v: Option<&serde_json::Value>| v.map_or("unset".to_string(), |v| v.to_string());
    let diff: Vec<String> = keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            format!(
                "--{} {} → {}",
                k.replace('_', "-"),
                show(a.get(k)),
                show(b.get(k))
            )
        })
        .collect();
    if diff.is_empty() {
        "other flags".into()
    } else {
        diff.join(", ")
    }
}

/// A new folder `base/name` (`name-2`, `-3`, … if taken), created.
fn fresh(base: &Path, name: &str) -> Result<PathBuf> {
    for k in 1.. {
        let dir = if k == 1 {
            base.join(name)
        } else {
            base.join(format!("{name}-{k}"))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(e).with_context(|| format!("cannot create folder {}", dir.display()))
            }
        }
    }
    unreachable!("an unbounded range ends only by returning")
}

/// Point `base/latest` at `dir` (a relative symbolic link, replaced
/// atomically; where links are not available, a text file with the name).
fn point_latest(base: &Path, dir: &Path) -> Result<()> {
    let name = dir.file_name().context("a run folder has a name")?;
    let link = base.join(LATEST);
    let tmp = base.join(format!(".{LATEST}.{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    #[cfg(unix)]
    std::os::unix::fs::symlink(name, &tmp)
        .with_context(|| format!("cannot create link {}", tmp.display()))?;
    #[cfg(not(unix))]
    std::fs::write(&tmp, name.to_string_lossy().as_bytes())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, &link).with_context(|| format!("cannot update {}", link.display()))
}

/// The time now, UTC, as `YYYYMMDD-HHMMSS`.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (y, m, d) = civil(secs.div_euclid(86_400));
    let s = secs.rem_euclid(86_400);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

/// Days since 1970-01-01 → (year, month, day), proleptic Gregorian
/// (Howard Hinnant's `civil_from_days`).
pub fn civil(days: i64) -> (i64, i64, i64) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Flags {
        epochs: usize,
        threads: usize,
        json: bool,
    }

    const fn flags(epochs: usize, threads: usize) -> Flags {
        Flags {
            epochs,
            threads,
            json: false,
        }
    }

    #[test]
    fn days_map_to_civil_dates() {
        assert_eq!(civil(0), (1970, 1, 1));
        assert_eq!(civil(59), (1970, 3, 1));
        assert_eq!(civil(11_016), (2000, 2, 29));
        assert_eq!(civil(20_804), (2026, 12, 17));
        let s = utc_stamp();
        assert_eq!((s.len(), &s[8..9]), (15, "-"), "{s}");
    }

    #[test]
    fn runs_without_out_get_their_own_dated_folder_and_latest_follows() {
        let root = tempfile::tempdir().unwrap();
        let at = |tag: Option<&str>, stamp| {
            let o = OutArgs {
                tag: tag.map(Into::into),
                ..Default::default()
            };
            o.resolve_in(root.path(), "train", &flags(100, 1), &["threads"], stamp)
                .unwrap()
        };
        let a = at(None, "20261217-120000");
        let b = at(None, "20261217-120000");
        let c = at(Some("wide"), "20261217-120001");
        assert_eq!(a, root.path().join("train/20261217-120000"));
        assert_eq!(b, root.path().join("train/20261217-120000-2"));
        assert_eq!(c, root.path().join("train/20261217-120001-wide"));
        for d in [&a, &b, &c] {
            let r: RunRecord =
                serde_json::from_str(&std::fs::read_to_string(d.join(RUN_JSON)).unwrap()).unwrap();
            assert_eq!(r.command, "train");
            assert_eq!(r.args, serde_json::json!({"epochs": 100}));
        }
        let latest = root.path().join("train/latest");
        assert_eq!(
            std::fs::canonicalize(&latest).unwrap(),
            std::fs::canonicalize(&c).unwrap()
        );
        let bad = OutArgs {
            tag: Some("a/b".into()),
            ..Default::default()
        };
        let e = bad
            .resolve_in(root.path(), "train", &flags(1, 1), &[], "x")
            .unwrap_err();
        assert!(e.downcast_ref::<crate::UsageError>().is_some(), "{e:#}");
    }

    #[test]
    fn an_explicit_out_resumes_its_own_run_and_refuses_another_unless_overwritten() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("mine");
        let out = |overwrite| OutArgs {
            out: Some(dir.clone()),
            overwrite,
            ..Default::default()
        };
        let run = |o: OutArgs, f: Flags| o.resolve_in(root.path(), "train", &f, &["threads"], "x");
        // a folder that is no run yet is taken; the same run again resumes
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("notes.txt"), "kept").unwrap();
        assert_eq!(run(out(false), flags(100, 1)).unwrap(), dir);
        assert_eq!(
            run(out(false), flags(100, 2)).unwrap(),
            dir,
            "threads ignored"
        );
        assert!(dir.join("notes.txt").exists());
        // another configuration is refused with the flag that differs
        let e = run(out(false), flags(300, 1)).unwrap_err();
        assert!(e.downcast_ref::<crate::UsageError>().is_some());
        assert!(e.to_string().contains("--epochs 100 → 300"), "{e}");
        assert!(e.to_string().contains("--overwrite"), "{e}");
        // … and another command's run too
        let e = out(false)
            .resolve_in(root.path(), "eval", &flags(100, 1), &[], "x")
            .unwrap_err();
        assert!(e.to_string().contains("holds a `train` run"), "{e}");
        // --overwrite replaces it: the old files are gone
        assert_eq!(run(out(true), flags(300, 1)).unwrap(), dir);
        assert!(!dir.join("notes.txt").exists());
        // … except a reproduce run's cache
        let rep = root.path().join("rep");
        let rout = |overwrite, epochs| {
            OutArgs {
                out: Some(rep.clone()),
                overwrite,
                ..Default::default()
            }
            .resolve_in(root.path(), "reproduce", &flags(epochs, 1), &[], "x")
        };
        rout(false, 1).unwrap();
        std::fs::create_dir_all(rep.join("cache/models")).unwrap();
        std::fs::write(rep.join("report.md"), "old").unwrap();
        assert!(rout(false, 2).is_err());
        rout(true, 2).unwrap();
        assert!(rep.join("cache/models").exists() && !rep.join("report.md").exists());
        assert!(run(out(false), flags(300, 1)).is_ok());
        // no dated folders or links were made for explicit folders
        assert!(!root.path().join("train").exists());
    }
}
