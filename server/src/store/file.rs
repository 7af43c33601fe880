//! The store file itself: made only where none exists, and an existing one checked before redb
//! sees it, so that an empty, truncated or foreign file is refused with a clear error instead
//! of being taken for a new store (or tripping one of redb's assertions).

use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Read};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use redb::{Builder, Database, DatabaseError, StorageError};

use crate::Error;

/// The first bytes of every redb file (redb 2's super-header, `MAGICNUMBER`).
const MAGIC: [u8; 9] = [b'r', b'e', b'd', b'b', 0x1A, 0x0A, 0xA9, 0x0D, 0x0A];
/// redb's database header: magic, god byte, layout fields, then two 128-byte commit slots.
const HEADER_BYTES: usize = 64 + 2 * 128;
/// redb's page size; its builder offers no other.
const PAGE_SIZE: u32 = 4096;
// Where the layout fields sit in the header (little-endian u32 each).
const PAGE_SIZE_AT: usize = 12;
const REGION_HEADER_PAGES_AT: usize = 16;
const REGION_MAX_DATA_PAGES_AT: usize = 20;
const FULL_REGIONS_AT: usize = 24;
const TRAILING_REGION_PAGES_AT: usize = 28;

/// Makes a new redb file at `path`, which must not exist yet. A file this call made but could
/// not initialise is removed again, so a failed creation never leaves an empty "store" behind.
pub(super) fn create(builder: &Builder, path: &Path) -> Result<Database, Error> {
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|source| Error::StoreFile {
            path: path.into(),
            what: "cannot create the store file",
            source,
        })?;
    match guarded(path, || builder.create_file(file)) {
        Ok(db) => Ok(db),
        Err(e) => {
            if let Err(remove) = std::fs::remove_file(path) {
                tracing::error!(path = %path.display(), "cannot remove the half-made store: {remove}");
            }
            Err(e)
        }
    }
}

/// Opens the redb file at `path`, which exists: checked first, never re-created.
pub(super) fn open_existing(builder: &Builder, path: &Path) -> Result<Database, Error> {
    check(path)?;
    guarded(path, || builder.open(path))
}

/// Refuses a file redb would take for a new database (empty), mis-read (short, foreign) or
/// stumble over (shorter than the layout its header describes). Reads only.
fn check(path: &Path) -> Result<(), Error> {
    let damaged = |problem: String| Error::DamagedStore {
        path: path.into(),
        problem,
    };
    let io = |what| {
        move |source| Error::StoreFile {
            path: path.into(),
            what,
            source,
        }
    };
    let meta = std::fs::metadata(path).map_err(io("cannot read the file's metadata"))?;
    if !meta.is_file() {
        return Err(damaged("is not a regular file".into()));
    }
    let len = meta.len();
    if len == 0 {
        return Err(damaged("is empty (0 bytes)".into()));
    }
    let mut header = Vec::with_capacity(HEADER_BYTES);
    File::open(path)
        .map_err(io("cannot open the file"))?
        .take(HEADER_BYTES as u64)
        .read_to_end(&mut header)
        .map_err(io("cannot read the file's header"))?;
    if !header.starts_with(&MAGIC[..header.len().min(MAGIC.len())]) {
        return Err(damaged(format!(
            "does not start with redb's magic bytes (is {len} bytes, not a redb file)"
        )));
    }
    if header.len() < HEADER_BYTES {
        return Err(damaged(format!(
            "is {len} bytes, shorter than redb's {HEADER_BYTES}-byte header (truncated)"
        )));
    }
    let field = |at: usize| u32::from_le_bytes(header[at..at + 4].try_into().expect("4 bytes"));
    let page_size = field(PAGE_SIZE_AT);
    if page_size != PAGE_SIZE {
        return Err(damaged(format!(
            "has a header giving a page size of {page_size} bytes, not {PAGE_SIZE} (damaged header)"
        )));
    }
    let page = u128::from(page_size);
    let region_header_pages = u128::from(field(REGION_HEADER_PAGES_AT));
    let region_data_pages = u128::from(field(REGION_MAX_DATA_PAGES_AT));
    let full_regions = u128::from(field(FULL_REGIONS_AT));
    let trailing_pages = u128::from(field(TRAILING_REGION_PAGES_AT));
    if region_data_pages == 0 || (full_regions == 0 && trailing_pages == 0) {
        return Err(damaged(
            "has a header describing no data regions (damaged header)".into(),
        ));
    }
    // redb's DatabaseLayout::len: the super-header page, the full regions, the trailing one.
    let trailing = if trailing_pages > 0 {
        (region_header_pages + trailing_pages) * page
    } else {
        0
    };
    let described =
        page + full_regions * (region_header_pages + region_data_pages) * page + trailing;
    if u128::from(len) < described {
        return Err(damaged(format!(
            "is {len} bytes but its header describes {described} bytes (truncated)"
        )));
    }
    Ok(())
}

/// Runs a redb open or create, turning its errors and its panics (redb asserts on some damaged
/// files) into errors naming the file.
fn guarded(
    path: &Path,
    open: impl FnOnce() -> Result<Database, DatabaseError>,
) -> Result<Database, Error> {
    match catch_unwind(AssertUnwindSafe(open)) {
        Ok(Ok(db)) => Ok(db),
        Ok(Err(DatabaseError::Storage(StorageError::Corrupted(why)))) => Err(Error::DamagedStore {
            path: path.into(),
            problem: format!("is corrupted ({why})"),
        }),
        Ok(Err(DatabaseError::Storage(StorageError::Io(e))))
            if e.kind() == ErrorKind::InvalidData =>
        {
            Err(Error::DamagedStore {
                path: path.into(),
                problem: format!("cannot be read as a redb database ({e})"),
            })
        }
        Ok(Err(e)) => Err(Error::Store {
            path: path.into(),
            what: "cannot open the store".into(),
            source: Box::new(e.into()),
        }),
        Err(panic) => Err(Error::DamagedStore {
            path: path.into(),
            problem: format!("made redb fail while opening it ({})", panic_text(&panic)),
        }),
    }
}

/// The message of a caught panic, on one line.
pub(super) fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into())
        .replace('\n', " ")
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use crate::store::{Store, DB_FILE, STORE_SCHEMA};
    use crate::Error;

    /// The schema-0 store of `server/tests/fixtures/v0-store`: a real file with 30 trials.
    fn fixture() -> Vec<u8> {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/v0-store")
            .join(DB_FILE);
        std::fs::read(path).unwrap()
    }

    /// Opens a state directory whose store file holds `bytes`; the error, and the file after.
    fn refused(bytes: &[u8]) -> (Error, Vec<u8>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(DB_FILE);
        std::fs::write(&path, bytes).unwrap();
        let err = match Store::open(dir.path()) {
            Ok(_) => panic!("a store of {} bytes was opened", bytes.len()),
            Err(e) => e,
        };
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "the error does not name the file: {err}"
        );
        (err, std::fs::read(&path).unwrap())
    }

    #[test]
    fn a_missing_file_makes_a_new_store() {
        let dir = tempfile::tempdir().unwrap();
        let state = dir.path().join("state");
        let store = Store::open(&state).unwrap();
        assert_eq!(store.path(), state.join(DB_FILE));
        assert!(store.path().is_file());
        assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
        assert!(store.axes().unwrap().is_empty());
    }

    #[test]
    fn an_empty_file_is_refused_and_left_empty() {
        for _ in 0..2 {
            let (err, after) = refused(&[]);
            assert!(matches!(err, Error::DamagedStore { .. }), "{err:?}");
            let msg = err.to_string();
            assert!(msg.contains("is empty (0 bytes)"), "{msg}");
            assert!(msg.contains("restore it from a backup"), "{msg}");
            assert!(after.is_empty());
        }
    }

    #[test]
    fn a_truncated_store_is_refused_and_left_as_it_is() {
        let full = fixture();
        let len = full.len();
        for cut in [1, 9, 100, 319, 320, 4096, len / 2, len - 4096, len - 1] {
            let (err, after) = refused(&full[..cut]);
            assert!(matches!(err, Error::DamagedStore { .. }), "{cut}: {err:?}");
            assert!(err.to_string().contains("truncated"), "{cut}: {err}");
            assert!(after == full[..cut], "cut at {cut}: the file changed");
        }
    }

    #[test]
    fn a_file_that_is_not_a_redb_store_is_refused_and_left_as_it_is() {
        let mut foreign = fixture();
        foreign[..4].copy_from_slice(b"SQLi");
        for bytes in [b"hello\n".to_vec(), vec![0; 8192], foreign] {
            let (err, after) = refused(&bytes);
            assert!(err.to_string().contains("magic bytes"), "{err}");
            assert!(after == bytes, "the file changed");
        }
    }

    #[test]
    fn a_header_with_a_wrong_page_size_is_refused() {
        let mut bytes = fixture();
        bytes[super::PAGE_SIZE_AT..super::PAGE_SIZE_AT + 4].copy_from_slice(&512u32.to_le_bytes());
        let (err, after) = refused(&bytes);
        assert!(err.to_string().contains("page size of 512"), "{err}");
        assert!(after == bytes, "the file changed");
    }

    /// Damage past the header that only redb can see: it panics inside (an assertion in its
    /// region allocator) and the panic becomes the same refusal.
    #[test]
    fn a_store_with_its_pages_overwritten_is_refused_without_a_panic() {
        let mut bytes = fixture();
        bytes[4096..].fill(0);
        let (err, after) = refused(&bytes);
        assert!(matches!(err, Error::DamagedStore { .. }), "{err:?}");
        assert!(after == bytes, "the file changed");
    }

    #[test]
    fn a_directory_in_place_of_the_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join(DB_FILE)).unwrap();
        let err = Store::open(dir.path()).err().expect("opened a directory");
        assert!(err.to_string().contains("not a regular file"), "{err}");
    }
}
