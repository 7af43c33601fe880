//! A bound on the trials between learning and their commit, in bytes.
//!
//! An accepted trial is encoded before it is committed: its signals (u and y), the axis's
//! record (its current input and its best one), the law's state (about N/2 + 1 complex bins)
//! and the reply (the next input). That is about [`BYTES_PER_SAMPLE`] bytes per sample, some
//! 96 KB at N = 2000, and it is held until the batch it joins is durable. When every plant
//! of a large line reports at once, all of them wait in the committer together: 1000 axes
//! held about 93 MB of encoded writes in one batch. The axis tasks therefore take a share of
//! [`BUDGET_BYTES`] before they learn and give it back once the trial is answered. A trial
//! that does not fit waits for the commits before it, in arrival order; the committer needs
//! no share, so it always finishes what holds the budget. At 64 axes of N = 2000 (about
//! 6 MB in flight) nothing waits.
//!
//! No share is larger than [`MAX_SHARE`] of the budget. Shares are handed out in arrival
//! order, so a trial of a large axis (N = 2^18 is 12 MB encoded) that waited for the whole of
//! its bytes would hold every small axis behind it for seconds. Large axes are bounded
//! already: they learn on the pool, a few at a time ([`crate::learning`]).

use std::sync::Arc;

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// What one sample of an accepted trial costs while it waits for its commit: six f64 (u and
/// y in the signals, the current and the best input in the record, about one in the law's
/// spectrum, one in the reply).
pub const BYTES_PER_SAMPLE: usize = 6 * 8;

/// The encoded trials that may wait for commits at once.
pub const BUDGET_BYTES: usize = 16 << 20;

/// The largest share of the budget one trial takes: a sixteenth.
pub const MAX_SHARE: u32 = 16;

/// Shares of the budget; cheap to clone.
#[derive(Clone)]
pub struct InFlight {
    samples: Arc<Semaphore>,
    budget: u32,
}

impl InFlight {
    pub fn new(budget_bytes: usize) -> InFlight {
        let budget = u32::try_from(budget_bytes / BYTES_PER_SAMPLE)
            .unwrap_or(u32::MAX)
            .max(1);
        InFlight {
            samples: Arc::new(Semaphore::new(budget as usize)),
            budget,
        }
    }

    /// Waits until a trial of `samples` samples fits, and holds its share (at most
    /// 1/[`MAX_SHARE`] of the budget) until the permit is dropped.
    pub async fn enter(&self, samples: usize) -> OwnedSemaphorePermit {
        let cap = (self.budget / MAX_SHARE).max(1);
        let share = u32::try_from(samples).unwrap_or(u32::MAX).min(cap);
        Arc::clone(&self.samples)
            .acquire_many_owned(share)
            .await
            .expect("the in-flight semaphore is never closed")
    }
}

impl Default for InFlight {
    fn default() -> InFlight {
        InFlight::new(BUDGET_BYTES)
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    /// Whether a trial of `samples` enters within a short wait.
    async fn enters(budget: &InFlight, samples: usize) -> Option<OwnedSemaphorePermit> {
        tokio::time::timeout(Duration::from_millis(20), budget.enter(samples))
            .await
            .ok()
    }

    /// A budget of 16 shares of 100 samples each.
    fn budget() -> InFlight {
        InFlight::new(1600 * BYTES_PER_SAMPLE)
    }

    #[tokio::test]
    async fn a_trial_that_does_not_fit_waits_until_a_share_is_given_back() {
        let budget = budget();
        let full: Vec<_> = enter_each(&budget, 16, 100).await;
        assert!(enters(&budget, 1).await.is_none(), "the budget is spent");
        drop(full.into_iter().next());
        assert!(
            enters(&budget, 100).await.is_some(),
            "a share given back lets one in"
        );
    }

    #[tokio::test]
    async fn a_large_trial_takes_at_most_its_cap_and_small_ones_pass_beside_it() {
        let budget = budget();
        let large = enters(&budget, 1 << 30).await;
        assert!(
            large.is_some(),
            "a trial larger than the budget is not refused"
        );
        let second = enters(&budget, 1 << 30).await;
        assert!(
            second.is_some(),
            "a second large trial fits beside the first"
        );
        let small: Vec<_> = enter_each(&budget, 14, 100).await;
        assert_eq!(small.len(), 14, "the small trials have the rest");
        assert!(
            enters(&budget, 1).await.is_none(),
            "and no more than the budget"
        );
    }

    /// `count` trials of `samples` each, entered one after another.
    async fn enter_each(
        budget: &InFlight,
        count: usize,
        samples: usize,
    ) -> Vec<OwnedSemaphorePermit> {
        let mut permits = Vec::new();
        for _ in 0..count {
            permits.push(enters(budget, samples).await.expect("fits"));
        }
        permits
    }
}
