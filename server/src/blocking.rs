//! Blocking work (store reads and writes, loading axes) runs on tokio's blocking threads, so
//! that no async worker waits on a disk; [`off_worker`] is the one way in, and a panic there
//! comes back as [`Error::Panicked`] naming the work instead of taking the worker with it.

use crate::Error;

/// Runs `work` on a blocking thread and gives back its result; `what` names the work in the
/// error if it panicked.
pub async fn off_worker<T, F>(what: &'static str, work: F) -> Result<T, Error>
where
    F: FnOnce() -> Result<T, Error> + Send + 'static,
    T: Send + 'static,
{
    tokio::task::spawn_blocking(work)
        .await
        .map_err(|source| Error::Panicked { what, source })?
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn work_that_panics_is_an_error_naming_it_and_the_caller_goes_on() {
        let e = off_worker("reading the owners", || -> Result<(), Error> {
            panic!("a store bug")
        })
        .await
        .expect_err("a panic is an error");
        assert!(matches!(e, Error::Panicked { .. }), "{e:?}");
        assert_eq!(e.to_string(), "reading the owners panicked");
        assert_eq!(e.code(), ilc_proto::ErrorCode::Internal);
        let source = std::error::Error::source(&e).expect("the join error is kept");
        assert!(source.to_string().contains("panicked"), "{source}");
        assert_eq!(off_worker("adding", || Ok(2 + 2)).await.unwrap(), 4);
    }

    #[tokio::test]
    async fn work_that_fails_gives_its_own_error() {
        let e = off_worker("opening the store", || -> Result<(), Error> {
            Err(Error::Storage("disk gone".into()))
        })
        .await
        .expect_err("the work's error");
        assert_eq!(e.to_string(), "state store: disk gone");
    }
}
