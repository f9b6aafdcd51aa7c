//! Where a trainer's parallel loops run: on no pool, on the trainer's own
//! pool, or on the rayon pool of its caller. The arithmetic never depends
//! on it: a batch is always cut into [`TrainConfig::threads`] shards whose
//! gradients are summed in shard order, and the elementwise steps use fixed
//! chunks, so the choice changes only which cores do the work.
//!
//! [`TrainConfig::threads`]: crate::train::TrainConfig::threads

/// How the parallel loops of one trainer run.
#[derive(Debug)]
pub(crate) enum Exec {
    /// One after another on the calling thread.
    Serial,
    /// On the trainer's own pool.
    Own(rayon::ThreadPool),
    /// As tasks of the rayon pool the caller runs in (the global pool
    /// outside any), so that several trainers share its threads.
    Caller,
}

impl Exec {
    /// Runs `op` where this mode says, telling it whether to use parallel
    /// iterators (`true`) or plain ones.
    pub(crate) fn run<R: Send>(&self, op: impl FnOnce(bool) -> R + Send) -> R {
        match self {
            Exec::Serial => op(false),
            Exec::Own(pool) => pool.install(|| op(true)),
            Exec::Caller => op(true),
        }
    }

    /// Whether the loops run in parallel.
    pub(crate) fn is_parallel(&self) -> bool {
        !matches!(self, Exec::Serial)
    }
}
