//! How laws encode what they carry across a restart.
//!
//! A law writes its state straight from its own buffers through a borrowed mirror of its stored
//! type (no copy of the state before encoding), and reads it back into the owned type. Both
//! use the wire codec's value encoding, so the bytes are bincode with fixed-width integers.
//!
//! **The layout byte.** Every saved state is one byte, the number of the layout the rest is
//! in, then the body in that layout. Each family numbers its own layouts from 1 (the axis's
//! `LawSpec` says which family a state belongs to), and a change to what a law stores is a new
//! number: `restore_state` reads each layout it knows by its number, never by trying one
//! decode after another, and refuses a number it does not know, naming it
//! ([`Error::UnknownStateLayout`]), before anything changes.
//!
//! **Unversioned states.** A state saved before the byte existed (in a store of schema 5 or
//! older) starts with the last trial learned, a u64, so its first byte can be anything: it
//! cannot be told from a versioned state by looking. `law::upgrade_unversioned_state` reads
//! such bytes as the code that wrote them did (each family's older layouts, tried longest
//! first, as that code tried them) and writes them in the family's current layout, value for
//! value. The store's upgrade to schema 6 calls it once for every stored state
//! (server/src/store/migrate.rs), so `restore_state` is never given one.

use rustfft::num_complex::Complex64;
use serde::ser::{SerializeSeq, Serializer};
use serde::Serialize;

use crate::Error;

/// A slice of complex numbers encoded as a sequence of (re, im) pairs, the layout of
/// `Vec<(f64, f64)>`.
pub(crate) struct ComplexSeq<'a>(pub &'a [Complex64]);

impl Serialize for ComplexSeq<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for c in self.0 {
            seq.serialize_element(&(c.re, c.im))?;
        }
        seq.end()
    }
}

pub(crate) fn to_complex(pairs: &[(f64, f64)]) -> Vec<Complex64> {
    pairs
        .iter()
        .map(|&(re, im)| Complex64::new(re, im))
        .collect()
}

/// `[layout][body]`: bincode writes a `u8` as its one byte, so the pair is the layout byte
/// followed by the body's own encoding, with no copy of the body.
pub(crate) fn encode<T: Serialize>(layout: u8, body: &T) -> Result<Vec<u8>, Error> {
    ilc_proto::codec::encode_value(&(layout, body)).map_err(Error::StateEncoding)
}

/// The layout byte of saved bytes, and the body after it.
pub(crate) fn split(bytes: &[u8]) -> Result<(u8, &[u8]), Error> {
    bytes
        .split_first()
        .map(|(layout, body)| (*layout, body))
        .ok_or_else(|| Error::LawState("no bytes, not even a layout byte".into()))
}

/// The refusal of a layout byte that `law`, whose newest layout is `newest`, does not know.
pub(crate) fn unknown_layout(law: &str, found: u8, newest: u8) -> Error {
    Error::UnknownStateLayout {
        law: law.to_string(),
        found,
        newest,
    }
}

/// A body (after its layout byte), or an unversioned state, in the layout `T`.
pub(crate) fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, Error> {
    ilc_proto::codec::decode_value(bytes).map_err(Error::StateEncoding)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::Law;
    use crate::Error;

    /// Saved bytes of `law` with any layout byte but its own, or no bytes at all, are refused,
    /// the layout byte named, and `law` is left as it was.
    pub(crate) fn refuses_unknown_layouts(law: &mut dyn Law, layout: u8) {
        let before = law.save_state().unwrap();
        assert_eq!(before[0], layout);
        for found in [0, layout + 1, u8::MAX] {
            let mut bytes = before.clone();
            bytes[0] = found;
            let err = law.restore_state(&bytes).unwrap_err();
            assert!(
                matches!(&err, Error::UnknownStateLayout { law: name, found: f, newest }
                    if *f == found && *newest == layout && name == law.name()),
                "{err:?}"
            );
            let text = err.to_string();
            assert!(text.contains(&format!("layout {found},")), "{text}");
            assert_eq!(law.save_state().unwrap(), before);
        }
        assert!(matches!(law.restore_state(&[]), Err(Error::LawState(_))));
        assert_eq!(law.save_state().unwrap(), before);
    }
}
