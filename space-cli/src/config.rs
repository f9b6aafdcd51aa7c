//! `--config FILE.toml`: every subcommand reads its flags from a TOML file.
//!
//! Keys are the subcommand's long flags (`rate_hz` or `rate-hz`); values are
//! strings, numbers, booleans (a `true` switch is given, `false` omitted) or
//! arrays (a repeated flag, e.g. `source = ["a", "b"]`). A file may hold one
//! table per subcommand (`[train]`, `[eval]`, ...); without a table for the
//! subcommand, its top-level keys are used. Flags on the command line win
//! over the file.

use crate::usage;
use anyhow::{Context, Result};
use std::ffi::OsString;
use std::path::PathBuf;

fn flag_values(key: &str, value: &toml::Value, out: &mut Vec<OsString>) -> Result<()> {
    let flag = format!("--{}", key.replace('_', "-"));
    match value {
        toml::Value::Boolean(true) => out.push(flag.into()),
        toml::Value::Boolean(false) => {}
        toml::Value::String(s) => {
            out.push(flag.into());
            out.push(s.into());
        }
        toml::Value::Integer(i) => {
            out.push(flag.into());
            out.push(i.to_string().into());
        }
        toml::Value::Float(f) => {
            out.push(flag.into());
            out.push(f.to_string().into());
        }
        toml::Value::Array(items) => {
            for item in items {
                if matches!(item, toml::Value::Array(_) | toml::Value::Table(_)) {
                    usage!("config key `{key}`: arrays may hold only strings, numbers or booleans");
                }
                flag_values(key, item, out)?;
            }
        }
        toml::Value::Table(_) | toml::Value::Datetime(_) => {
            usage!("config key `{key}`: use a string, number, boolean or array")
        }
    }
    Ok(())
}

/// Expand `--config FILE` in `args` into the file's flags, placed right
/// after the subcommand so the command line's own flags override them.
pub(crate) fn expand(args: Vec<OsString>) -> Result<Vec<OsString>> {
    let mut path: Option<PathBuf> = None;
    let mut rest = Vec::with_capacity(args.len());
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        let s = a.to_string_lossy();
        if s == "--config" {
            match it.next() {
                Some(p) => path = Some(p.into()),
                None => usage!("--config needs a file: --config run.toml"),
            }
        } else if let Some(p) = s.strip_prefix("--config=") {
            path = Some(p.into());
        } else {
            rest.push(a);
        }
    }
    let Some(path) = path else {
        return Ok(rest);
    };
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read the config file {}", path.display()))?;
    let table: toml::Table = match text.parse() {
        Ok(t) => t,
        Err(e) => usage!("{} is not valid TOML: {}", path.display(), e.message()),
    };
    // The subcommand: the first argument after the program that is not a flag.
    let Some(pos) = rest
        .iter()
        .skip(1)
        .position(|a| !a.to_string_lossy().starts_with('-'))
        .map(|p| p + 1)
    else {
        usage!("--config needs a subcommand, e.g. `space train --config run.toml`");
    };
    let sub = rest[pos].to_string_lossy().into_owned();
    let entries: Vec<(&String, &toml::Value)> = match table.get(&sub) {
        Some(toml::Value::Table(t)) => t.iter().collect(),
        _ => table.iter().filter(|(_, v)| !v.is_table()).collect(),
    };
    let mut flags = Vec::new();
    for (k, v) in entries {
        flag_values(k, v, &mut flags)?;
    }
    let mut out = rest[..=pos].to_vec();
    out.extend(flags);
    out.extend(rest[pos + 1..].iter().cloned());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strs(v: &[OsString]) -> Vec<String> {
        v.iter().map(|s| s.to_string_lossy().into_owned()).collect()
    }

    #[test]
    fn file_flags_go_before_the_command_line_ones() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(
            &p,
            "seed = 3\n[train]\nepochs = 5\njson = true\nquiet = false\nsource = [\"a\", \"b:command\"]\nobs_std_floor = 0.1\n",
        )
        .unwrap();
        let args: Vec<OsString> = [
            "space",
            "train",
            "--config",
            p.to_str().unwrap(),
            "--epochs",
            "7",
        ]
        .iter()
        .map(OsString::from)
        .collect();
        let out = strs(&expand(args).unwrap());
        assert_eq!(
            out,
            [
                "space",
                "train",
                "--epochs",
                "5",
                "--json",
                "--obs-std-floor",
                "0.1",
                "--source",
                "a",
                "--source",
                "b:command",
                "--epochs",
                "7"
            ]
        );
        // Without a [record] table the top-level keys apply.
        let args: Vec<OsString> = ["space", "record", &format!("--config={}", p.display())]
            .iter()
            .map(OsString::from)
            .collect();
        assert_eq!(
            strs(&expand(args).unwrap()),
            ["space", "record", "--seed", "3"]
        );
    }

    #[test]
    fn bad_files_are_usage_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, "seed = [[1]]").unwrap();
        let args = |p: &std::path::Path| -> Vec<OsString> {
            ["space", "eval", "--config", p.to_str().unwrap()]
                .iter()
                .map(OsString::from)
                .collect()
        };
        let e = expand(args(&p)).unwrap_err();
        assert!(e.downcast_ref::<crate::UsageError>().is_some(), "{e:#}");
        std::fs::write(&p, "seed = ").unwrap();
        assert!(expand(args(&p))
            .unwrap_err()
            .downcast_ref::<crate::UsageError>()
            .is_some());
        assert!(expand(args(&dir.path().join("missing.toml"))).is_err());
    }
}
