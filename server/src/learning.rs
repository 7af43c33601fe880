//! Where a trial's CPU-heavy step runs: the law's update, the projection onto the limits and
//! the encoding of what is stored and sent.
//!
//! For most axes that step takes tens of µs and runs inline in the axis task. For a large
//! axis with a fine slew limit it takes seconds (two N = 2^20 axes, about 6 s of CPU a
//! trial), and inline it would hold the async workers that every queryable and every other
//! axis task needs. Such steps run on tokio's blocking threads instead, at most
//! one per core but one at a time, so that a core is left for everything else; the axis
//! task waits for its step without holding a worker.
//!
//! An axis's step goes to the pool when the axis has [`POOL_SAMPLES`] samples or more (the
//! step's cost grows with N; below that it is a few ms at most). Small axes stay inline, and
//! so never queue behind a heavy axis for a permit. (Placing by the last step's wall time
//! sent a small axis to the pool on a loaded machine, where it waited 51 s behind two heavy
//! ones.)

use std::sync::Arc;

use tokio::sync::Semaphore;

/// Axes of at least this many samples per trial learn on the pool.
pub const POOL_SAMPLES: usize = 1 << 14;

/// The bounded pool for heavy steps; cheap to clone.
#[derive(Clone)]
pub struct LearningPool {
    permits: Arc<Semaphore>,
}

impl LearningPool {
    /// At most `size` heavy steps at a time (at least one).
    pub fn new(size: usize) -> LearningPool {
        LearningPool {
            permits: Arc::new(Semaphore::new(size.max(1))),
        }
    }

    /// One heavy step at a time per core but one, so that a core stays with the queryables
    /// and the small axes; one on a single core.
    pub fn for_cores() -> LearningPool {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        LearningPool::new(cores.saturating_sub(1))
    }

    /// Runs `step` on `value` (an axis of `samples` samples, with what it needs), inline for
    /// a small axis and on the pool for a large one, and gives `value` back with the result.
    /// A panic in `step` is the caller's, as it would be inline.
    pub async fn run<T, R>(
        &self,
        samples: usize,
        mut value: T,
        step: impl FnOnce(&mut T) -> R + Send + 'static,
    ) -> (T, R)
    where
        T: Send + 'static,
        R: Send + 'static,
    {
        if samples < POOL_SAMPLES {
            let result = step(&mut value);
            return (value, result);
        }
        // The semaphore is never closed, so a permit always comes.
        let permit = self.permits.clone().acquire_owned().await;
        let pooled = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let result = step(&mut value);
            (value, result)
        })
        .await;
        match pooled {
            Ok(done) => done,
            Err(e) => std::panic::resume_unwind(e.into_panic()),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::*;

    #[tokio::test(flavor = "current_thread")]
    async fn small_axes_step_inline_and_large_ones_on_the_pool() {
        let pool = LearningPool::new(1);
        let here = std::thread::current().id();
        let (_, thread) = pool
            .run(POOL_SAMPLES - 1, (), |_| std::thread::current().id())
            .await;
        assert_eq!(thread, here, "a small axis's step runs inline");
        let (value, thread) = pool
            .run(POOL_SAMPLES, 41, |v| {
                *v += 1;
                std::thread::current().id()
            })
            .await;
        assert_ne!(thread, here, "a large axis's step runs on the pool");
        assert_eq!(value, 42, "the value comes back as the step left it");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn no_more_than_the_permits_run_at_once() {
        use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
        let pool = LearningPool::new(2);
        let running = Arc::new(AtomicUsize::new(0));
        let most = Arc::new(AtomicUsize::new(0));
        let mut steps = tokio::task::JoinSet::new();
        for _ in 0..6 {
            let (pool, running, most) = (pool.clone(), running.clone(), most.clone());
            steps.spawn(async move {
                pool.run(POOL_SAMPLES, (), move |_| {
                    let now = running.fetch_add(1, SeqCst) + 1;
                    most.fetch_max(now, SeqCst);
                    let start = Instant::now();
                    while start.elapsed() < Duration::from_millis(20) {
                        std::hint::spin_loop();
                    }
                    running.fetch_sub(1, SeqCst);
                })
                .await
            });
        }
        while steps.join_next().await.is_some() {}
        assert_eq!(most.load(SeqCst), 2);
    }

    #[tokio::test(flavor = "current_thread")]
    #[should_panic(expected = "the step's own panic")]
    async fn a_panic_on_the_pool_is_the_callers() {
        let pool = LearningPool::new(1);
        pool.run(POOL_SAMPLES, (), |_| panic!("the step's own panic"))
            .await;
    }
}
