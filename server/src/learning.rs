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
//! An axis's step goes to the pool when the axis has [`POOL_SAMPLES`] samples or more, or
//! when its previous step took [`POOL_STEP`] or longer. Small axes stay inline, and so
//! never queue behind a heavy axis for a permit.

use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::Semaphore;

/// Axes of at least this many samples per trial learn on the pool from their first trial.
pub const POOL_SAMPLES: usize = 1 << 14;

/// A step that took at least this long sends the axis's next steps to the pool.
pub const POOL_STEP: Duration = Duration::from_millis(2);

/// The bounded pool for heavy steps; cheap to clone.
#[derive(Clone)]
pub struct LearningPool {
    permits: Arc<Semaphore>,
}

/// What an axis's last step cost, to place its next one.
#[derive(Debug, Default)]
pub struct StepCost {
    last: Duration,
}

impl StepCost {
    /// Whether the next step of an axis of `samples` samples runs inline.
    fn inline(&self, samples: usize) -> bool {
        samples < POOL_SAMPLES && self.last < POOL_STEP
    }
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

    /// Runs `step` on `value` (an axis of `samples` samples, with what it needs) inline or on
    /// the pool as `cost` says, records what it cost, and gives `value` back with the result.
    /// A panic in `step` is the caller's, as it would be inline.
    pub async fn run<T, R>(
        &self,
        cost: &mut StepCost,
        samples: usize,
        mut value: T,
        step: impl FnOnce(&mut T) -> R + Send + 'static,
    ) -> (T, R)
    where
        T: Send + 'static,
        R: Send + 'static,
    {
        if cost.inline(samples) {
            let started = Instant::now();
            let result = step(&mut value);
            cost.last = started.elapsed();
            return (value, result);
        }
        // The semaphore is never closed, so a permit always comes.
        let permit = self.permits.clone().acquire_owned().await;
        let pooled = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let started = Instant::now();
            let result = step(&mut value);
            (value, result, started.elapsed())
        })
        .await;
        match pooled {
            Ok((value, result, took)) => {
                cost.last = took;
                (value, result)
            }
            Err(e) => std::panic::resume_unwind(e.into_panic()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn busy(d: Duration) {
        let start = Instant::now();
        while start.elapsed() < d {
            std::hint::spin_loop();
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn small_cheap_steps_run_inline_and_large_or_slow_ones_on_the_pool() {
        let pool = LearningPool::new(1);
        let here = std::thread::current().id();
        let mut cost = StepCost::default();
        let (_, thread) = pool
            .run(&mut cost, 100, (), |_| std::thread::current().id())
            .await;
        assert_eq!(thread, here, "a small, cheap step runs inline");
        let (_, thread) = pool
            .run(&mut cost, POOL_SAMPLES, (), |_| std::thread::current().id())
            .await;
        assert_ne!(thread, here, "a large axis's step runs on the pool");

        let mut cost = StepCost::default();
        pool.run(&mut cost, 100, (), |_| busy(POOL_STEP * 2)).await;
        let (_, thread) = pool
            .run(&mut cost, 100, (), |_| std::thread::current().id())
            .await;
        assert_ne!(thread, here, "the step after a slow one runs on the pool");
        let (_, thread) = pool
            .run(&mut cost, 100, (), |_| std::thread::current().id())
            .await;
        assert_eq!(thread, here, "after a cheap one it is inline again");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn no_more_than_the_permits_run_at_once() {
        let pool = LearningPool::new(2);
        let running = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let most = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut steps = tokio::task::JoinSet::new();
        for _ in 0..6 {
            let (pool, running, most) = (pool.clone(), running.clone(), most.clone());
            steps.spawn(async move {
                let mut cost = StepCost::default();
                pool.run(&mut cost, POOL_SAMPLES, (), move |_| {
                    use std::sync::atomic::Ordering::SeqCst;
                    let now = running.fetch_add(1, SeqCst) + 1;
                    most.fetch_max(now, SeqCst);
                    busy(Duration::from_millis(20));
                    running.fetch_sub(1, SeqCst);
                })
                .await
            });
        }
        while steps.join_next().await.is_some() {}
        assert_eq!(most.load(std::sync::atomic::Ordering::SeqCst), 2);
    }

    #[tokio::test(flavor = "current_thread")]
    #[should_panic(expected = "the step's own panic")]
    async fn a_panic_on_the_pool_is_the_callers() {
        let pool = LearningPool::new(1);
        let mut cost = StepCost::default();
        pool.run(&mut cost, POOL_SAMPLES, (), |_| panic!("the step's own panic"))
            .await;
    }
}
