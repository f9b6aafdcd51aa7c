//! The fuzzers' corpora as test inputs: the seeds (`fuzz/seeds/<target>/`)
//! and the kept failing inputs (`fuzz/regressions/<target>/`), replayed on
//! stable through the fuzz targets' own harnesses (see `fuzz/README.md`).

use std::path::{Path, PathBuf};

/// The fuzz crate's folder, `fuzz/` at the repository root.
pub fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// Every file of `target`'s seed corpus, `fuzz/seeds/<target>/`, sorted by
/// path, with its bytes.
pub fn seeds(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    files(&dir().join("seeds").join(target))
}

/// Every file of `target`'s kept regressions, `fuzz/regressions/<target>/`,
/// sorted by path, with its bytes; none if the folder does not exist.
pub fn regressions(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    files(&dir().join("regressions").join(target))
}

/// The plain files directly in `dir`, sorted, with their bytes; none if
/// `dir` does not exist.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("readable fuzz corpus entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes =
                std::fs::read(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
            (p, bytes)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corpora_are_found_sorted_and_a_missing_target_is_empty() {
        let seeds = seeds("urdf_loader");
        assert!(seeds.len() >= 3, "{} seeds", seeds.len());
        assert!(seeds.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(seeds.iter().all(|(_, b)| !b.is_empty()));
        assert!(regressions("no_such_target").is_empty());
    }
}
