//! Every value the store keeps is sealed with a checksum, checked on every read.
//!
//! A stored value is `c ‖ payload`, where `c` is the CRC-32C (Castagnoli, the `crc32c`
//! crate: SSE 4.2 / ARMv8 CRC instructions where the CPU has them), 4 bytes little-endian, of
//!
//! ```text
//! table name ‖ 0x00 ‖ key ‖ payload,   key = len(id) as u32 LE ‖ id ‖ each number as u64 LE
//! ```
//!
//! so that a value changed in place, cut short, or moved under another key (or into another
//! table) no longer matches. CRC-32C detects every burst of up to 32 flipped bits and misses
//! other damage with probability 2⁻³²; it guards against a disk, a file system or a person
//! changing the file, not against someone who means to (they can recompute it).

/// Bytes the checksum adds in front of every stored value.
pub const CHECKSUM_BYTES: usize = 4;

/// The key a value is stored under: an axis id alone, or with a run, or with a run and an
/// iteration.
#[derive(Debug, Clone, Copy)]
pub enum Key<'a> {
    Axis(&'a str),
    Run(&'a str, u64),
    Trial(&'a str, u64, u64),
}

impl Key<'_> {
    fn checksum(&self, table: &str, payload: &[u8]) -> u32 {
        let (id, numbers): (&str, &[u64]) = match self {
            Key::Axis(id) => (id, &[]),
            Key::Run(id, run) => (id, &[*run][..]),
            Key::Trial(id, run, iteration) => (id, &[*run, *iteration][..]),
        };
        let mut crc = crc32c::crc32c(table.as_bytes());
        crc = crc32c::crc32c_append(crc, &[0]);
        crc = crc32c::crc32c_append(crc, &(id.len() as u32).to_le_bytes());
        crc = crc32c::crc32c_append(crc, id.as_bytes());
        for n in numbers {
            crc = crc32c::crc32c_append(crc, &n.to_le_bytes());
        }
        crc32c::crc32c_append(crc, payload)
    }
}

impl std::fmt::Display for Key<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Key::Axis(id) => write!(f, "{id:?}"),
            Key::Run(id, run) => write!(f, "({id:?}, run {run})"),
            Key::Trial(id, run, iteration) => {
                write!(f, "({id:?}, run {run}, iteration {iteration})")
            }
        }
    }
}

/// Writes the stored form of `payload` under `key` of `table` into `out` (cleared first).
pub fn seal(table: &str, key: Key<'_>, payload: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(CHECKSUM_BYTES + payload.len());
    out.extend_from_slice(&key.checksum(table, payload).to_le_bytes());
    out.extend_from_slice(payload);
}

/// The payload of a value stored under `key` of `table`, or what is wrong with it.
pub fn unseal<'v>(table: &str, key: Key<'_>, stored: &'v [u8]) -> Result<&'v [u8], String> {
    if stored.len() < CHECKSUM_BYTES {
        return Err(format!(
            "is {} bytes, shorter than its {CHECKSUM_BYTES}-byte checksum",
            stored.len()
        ));
    }
    let (head, payload) = stored.split_at(CHECKSUM_BYTES);
    let kept = u32::from_le_bytes(head.try_into().expect("4 bytes"));
    let computed = key.checksum(table, payload);
    if kept != computed {
        return Err(format!(
            "fails its checksum (stored {kept:#010x}, computed {computed:#010x} over its {} \
             bytes): the value was changed, cut short or moved",
            payload.len()
        ));
    }
    Ok(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sealed(table: &str, key: Key<'_>, payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        seal(table, key, payload, &mut out);
        out
    }

    /// CRC-32C's published check value: "123456789" gives 0xE3069283 (RFC 3720, B.4).
    #[test]
    fn the_crate_computes_crc32c() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn a_sealed_value_opens_and_any_flipped_bit_is_caught() {
        let payload = b"some stored value".to_vec();
        let stored = sealed("axes", Key::Axis("x"), &payload);
        assert_eq!(stored.len(), payload.len() + CHECKSUM_BYTES);
        assert_eq!(unseal("axes", Key::Axis("x"), &stored).unwrap(), payload);
        for byte in 0..stored.len() {
            for bit in 0..8 {
                let mut bad = stored.clone();
                bad[byte] ^= 1 << bit;
                let err = unseal("axes", Key::Axis("x"), &bad).unwrap_err();
                assert!(err.contains("fails its checksum"), "{err}");
            }
        }
        let short = unseal("axes", Key::Axis("x"), &stored[..3]).unwrap_err();
        assert!(
            short.contains("shorter than its 4-byte checksum"),
            "{short}"
        );
    }

    #[test]
    fn a_value_moved_under_another_key_or_table_is_caught() {
        let stored = sealed("trials", Key::Trial("x", 1, 2), b"trial");
        for (table, key) in [
            ("trials", Key::Trial("x", 1, 3)),
            ("trials", Key::Trial("x", 2, 2)),
            ("trials", Key::Trial("y", 1, 2)),
            ("signals", Key::Trial("x", 1, 2)),
        ] {
            assert!(unseal(table, key, &stored).is_err(), "{table} {key}");
        }
        // An id's length is part of the key: "ab" + run 1 is not "a" + something.
        let a = sealed("runs", Key::Run("ab", 1), b"");
        assert!(unseal("runs", Key::Run("a", 1), &a).is_err());
    }
}
