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
    /// On the trainer's own pool (shared with [`Exec::enter`]'s callers).
    Own(std::sync::Arc<rayon::ThreadPool>),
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

    /// Runs `op` on a worker of the trainer's own pool, if it has one, so
    /// that every [`Exec::run`] inside it starts its loops from within the
    /// pool (no hand-over from an outside thread and back per loop). With
    /// no own pool it runs `op` here. Only where the work is: the arithmetic
    /// is the same either way.
    pub(crate) fn enter<T: Send, R: Send>(
        pool: Option<std::sync::Arc<rayon::ThreadPool>>,
        target: &mut T,
        op: impl FnOnce(&mut T) -> R + Send,
    ) -> R {
        match pool {
            Some(pool) => pool.install(|| op(target)),
            None => op(target),
        }
    }

    /// The own pool, if any (a shared handle for [`Exec::enter`]).
    pub(crate) fn own_pool(&self) -> Option<std::sync::Arc<rayon::ThreadPool>> {
        match self {
            Exec::Own(pool) => Some(pool.clone()),
            _ => None,
        }
    }

    /// Whether the loops run in parallel.
    pub(crate) fn is_parallel(&self) -> bool {
        !matches!(self, Exec::Serial)
    }
}
