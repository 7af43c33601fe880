//! How laws encode what they carry across a restart.
//!
//! A law writes its state straight from its own buffers through a borrowed mirror of its stored
//! type (no copy of the state before encoding), and reads it back into the owned type. Both
//! use the wire codec's value encoding, so the bytes are bincode with fixed-width integers.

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

pub(crate) fn encode<T: Serialize>(state: &T) -> Result<Vec<u8>, Error> {
    ilc_proto::codec::encode_value(state).map_err(Error::StateEncoding)
}

pub(crate) fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, Error> {
    ilc_proto::codec::decode_value(bytes).map_err(Error::StateEncoding)
}
