//! Size limits shared by both ends, so a peer can reject a payload before decoding it.

use crate::error::ProtoError;

/// Most samples in one trial (one array of `y`, `y_clean`, `u` or timestamps).
pub const MAX_SAMPLES: usize = 1 << 20;

/// Largest encoded payload: `Signals` carrying `reference`, `u`, `y` and the drive's
/// `timestamps` at [`MAX_SAMPLES`] each, plus slack for the header, ids, scalars and the
/// drive's message.
pub const MAX_MESSAGE_BYTES: usize = 4 * MAX_SAMPLES * size_of::<f64>() + 64 * 1024;

/// Longest axis id, in bytes.
pub const MAX_AXIS_ID_LEN: usize = 64;

/// Most records in one `History` reply; clients page with `from` for more.
pub const MAX_HISTORY_RECORDS: usize = 10_000;

/// Most runs of one axis (the archived ones and the run in progress): a reset past it is
/// refused, so a `Runs` reply always fits.
pub const MAX_RUNS: usize = 10_000;

/// The most tasks an axis holds (each keeps a learned input of N samples).
pub const MAX_TASKS: usize = 64;

/// Serde for a list of at most `MAX` items: the length prefix is checked before anything is
/// allocated. A legal-size payload of small items could otherwise decode to many times its
/// own size in memory (543,313 History records, found by fuzzing the decoder).
pub(crate) mod bounded {
    use std::fmt;
    use std::marker::PhantomData;

    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserialize, Deserializer};

    pub fn deserialize<'de, D, T, const MAX: usize>(d: D) -> Result<Vec<T>, D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        d.deserialize_seq(Bounded::<T, MAX>(PhantomData))
    }

    struct Bounded<T, const MAX: usize>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>, const MAX: usize> Visitor<'de> for Bounded<T, MAX> {
        type Value = Vec<T>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "a list of at most {MAX} items")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<T>, A::Error> {
            let len = seq.size_hint().unwrap_or(0);
            if len > MAX {
                return Err(A::Error::invalid_length(len, &self));
            }
            let mut items = Vec::with_capacity(len);
            while let Some(item) = seq.next_element()? {
                if items.len() == MAX {
                    return Err(A::Error::invalid_length(MAX + 1, &self));
                }
                items.push(item);
            }
            Ok(items)
        }
    }
}

/// Checks that `id` can name an axis: 1..=[`MAX_AXIS_ID_LEN`] ASCII letters, digits, `-`
/// or `_`. Anything else could break the key expressions the id is embedded in.
pub fn validate_axis_id(id: &str) -> Result<(), ProtoError> {
    name_problem(id).map_or(Ok(()), |reason| {
        Err(ProtoError::InvalidAxisId {
            id: shortened(id),
            reason,
        })
    })
}

/// Checks that `name` can name a task of an axis: the rule of [`validate_axis_id`], so that a
/// task name fits wherever an axis id does (keys, file names, CSV columns).
pub fn validate_task_name(name: &str) -> Result<(), ProtoError> {
    name_problem(name).map_or(Ok(()), |reason| {
        Err(ProtoError::InvalidTaskName {
            name: shortened(name),
            reason,
        })
    })
}

fn name_problem(id: &str) -> Option<&'static str> {
    if id.is_empty() {
        Some("is empty")
    } else if id.len() > MAX_AXIS_ID_LEN {
        Some("is longer than 64 bytes")
    } else if !id
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    {
        Some("may only contain ASCII letters, digits, '-' and '_'")
    } else {
        None
    }
}

/// Enough to recognise a name without echoing a huge one into logs and replies.
fn shortened(id: &str) -> String {
    id.chars().take(MAX_AXIS_ID_LEN + 8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_plain_ids() {
        for id in ["x", "axis-1", "Stage_2", "0", &"a".repeat(MAX_AXIS_ID_LEN)] {
            assert_eq!(validate_axis_id(id), Ok(()), "{id}");
        }
    }

    #[test]
    fn rejects_ids_that_would_break_keys() {
        let long = "a".repeat(MAX_AXIS_ID_LEN + 1);
        for id in [
            "", "a/b", "*", "**", "a$b", "a?", "#", "a b", "é", "a.b", "a\n", &long,
        ] {
            assert!(
                matches!(validate_axis_id(id), Err(ProtoError::InvalidAxisId { .. })),
                "{id:?} accepted"
            );
        }
    }

    #[test]
    fn rejection_names_the_id_and_reason() {
        let msg = validate_axis_id("a/b").unwrap_err().to_string();
        assert!(msg.contains("\"a/b\"") && msg.contains("'-'"), "{msg}");
    }
}
