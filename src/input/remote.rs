//! Stage `read`, object storage: recordings at `s3://`, `gs://`, `az://`
//! (and `abfs://`) and `http(s)://` URLs, read through the `object_store`
//! crate with the credentials and endpoints the providers' own tools take
//! from the environment (`AWS_ACCESS_KEY_ID`, `AWS_ENDPOINT_URL`,
//! `GOOGLE_APPLICATION_CREDENTIALS`, `AZURE_STORAGE_ACCOUNT_NAME`, ...).
//!
//! An object is read through a local sparse copy: a read fetches the blocks
//! it needs that are not there yet (by range requests, with retries and
//! backoff on transient errors), so the indexed read fetches the header,
//! the summary and the chunks of the channels it needs, in parallel, and a
//! streaming read fetches the object once, in order, ahead of the reader.
//! The bytes fetched are counted per object.
//!
//! In: a URL. Out: [`RemoteReader`]s (`Read + Seek`), object listings,
//! whole small objects, uploads; [`Fetched`] counts.

use std::{
    collections::HashMap,
    io::{self, Read, Seek, SeekFrom},
    ops::Range,
    os::unix::fs::FileExt,
    path::Path,
    sync::{
        Arc, Mutex, OnceLock,
        atomic::{AtomicU64, Ordering},
    },
    time::Duration,
};

use object_store::{
    BackoffConfig, ObjectStore, ObjectStoreExt, ObjectStoreScheme, PutPayload, RetryConfig,
    path::Path as ObjectPath,
};

/// Whether `path` names an object in object storage (a URL with a scheme
/// umbmark reads) rather than a local file.
pub fn is_remote(path: &Path) -> bool {
    let text = path.to_string_lossy();
    SCHEMES.iter().any(|scheme| {
        text.len() > scheme.len() + 3
            && text[..scheme.len()].eq_ignore_ascii_case(scheme)
            && text[scheme.len()..].starts_with("://")
    })
}

/// The URL schemes of object storage.
const SCHEMES: [&str; 8] = ["s3", "s3a", "gs", "az", "abfs", "abfss", "http", "https"];

/// Blocks of the local copy: the unit of fetching.
const BLOCK: u64 = 256 * 1024;
/// The most one streaming read fetches.
const READ_AHEAD: u64 = 8 * 1024 * 1024;

/// The runtime the `object_store` futures run on (two threads; the work is
/// waiting on the network).
fn runtime() -> &'static tokio::runtime::Runtime {
    static RUNTIME: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    RUNTIME.get_or_init(|| {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("umbmark-io")
            .enable_all()
            .build()
            .expect("a tokio runtime starts")
    })
}

/// Retries of a failed request: transient errors (timeouts, connections
/// cut, 5xx, 429) are retried with exponential backoff, at most 4 times and
/// within 30 s; others (a missing object, access denied) fail at once.
fn retry() -> RetryConfig {
    RetryConfig {
        backoff: BackoffConfig {
            init_backoff: Duration::from_millis(100),
            max_backoff: Duration::from_secs(4),
            base: 2.0,
        },
        max_retries: 4,
        retry_timeout: Duration::from_secs(30),
    }
}

/// An object store and an object (or prefix) in it.
#[derive(Debug, Clone)]
pub struct Location {
    /// The URL as given.
    pub url: String,
    store: Arc<dyn ObjectStore>,
    path: ObjectPath,
}

fn invalid(url: &str, reason: impl std::fmt::Display) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, format!("{url}: {reason}"))
}

/// The error of a request, as one line naming the URL.
fn failed(error: object_store::Error) -> io::Error {
    let kind = match &error {
        object_store::Error::NotFound { .. } => io::ErrorKind::NotFound,
        object_store::Error::PermissionDenied { .. }
        | object_store::Error::Unauthenticated { .. } => io::ErrorKind::PermissionDenied,
        _ => io::ErrorKind::Other,
    };
    let reason = match &error {
        object_store::Error::NotFound { .. } => "no such object".to_string(),
        object_store::Error::PermissionDenied { .. } => "access denied".to_string(),
        object_store::Error::Unauthenticated { .. } => {
            "not authenticated (check the credentials in the environment)".to_string()
        }
        other => other.to_string().replace('\n', " "),
    };
    io::Error::new(kind, reason)
}

impl Location {
    /// The store and path of `url`, the store configured from the
    /// environment.
    pub fn parse(url: &str) -> io::Result<Self> {
        let parsed = url::Url::parse(url).map_err(|e| invalid(url, e))?;
        let (scheme, path) = ObjectStoreScheme::parse(&parsed).map_err(|e| invalid(url, e))?;
        // Each provider's builder, from the environment, with the retries.
        macro_rules! from_env {
            ($builder:ty) => {
                Arc::new(
                    <$builder>::from_env()
                        .with_url(url)
                        .with_retry(retry())
                        .build()
                        .map_err(|e| invalid(url, e))?,
                )
            };
        }
        let store: Arc<dyn ObjectStore> = match scheme {
            ObjectStoreScheme::AmazonS3 => from_env!(object_store::aws::AmazonS3Builder),
            ObjectStoreScheme::GoogleCloudStorage => {
                from_env!(object_store::gcp::GoogleCloudStorageBuilder)
            }
            ObjectStoreScheme::MicrosoftAzure => {
                from_env!(object_store::azure::MicrosoftAzureBuilder)
            }
            ObjectStoreScheme::Http => {
                let base = &parsed[..url::Position::BeforePath];
                Arc::new(
                    object_store::http::HttpBuilder::new()
                        .with_url(base)
                        .with_retry(retry())
                        .build()
                        .map_err(|e| invalid(url, e))?,
                )
            }
            _ => return Err(invalid(url, "not an object store umbmark reads")),
        };
        Ok(Self {
            url: url.to_string(),
            store,
            path,
        })
    }

    /// The location of `name` under this prefix.
    pub fn child(&self, name: &str) -> Self {
        let mut path = self.path.clone();
        for part in name.split('/').filter(|p| !p.is_empty()) {
            path = path.clone().join(part);
        }
        Self {
            url: format!("{}/{name}", self.url.trim_end_matches('/')),
            store: Arc::clone(&self.store),
            path,
        }
    }

    fn block_on<T>(
        &self,
        request: impl std::future::Future<Output = object_store::Result<T>>,
    ) -> io::Result<T> {
        runtime().block_on(request).map_err(failed)
    }

    /// The URLs of the objects under this prefix whose names end with one
    /// of `suffixes`, sorted.
    pub fn list(&self, suffixes: &[&str]) -> io::Result<Vec<String>> {
        use futures_util::TryStreamExt;
        let prefix = (!self.path.as_ref().is_empty()).then_some(&self.path);
        let objects: Vec<object_store::ObjectMeta> =
            self.block_on(self.store.list(prefix).try_collect())?;
        let base = self.url.trim_end_matches('/');
        let mut urls: Vec<String> = objects
            .into_iter()
            .filter(|o| suffixes.iter().any(|s| o.location.as_ref().ends_with(s)))
            .filter_map(|o| {
                let key = o.location.as_ref();
                let rest = key.strip_prefix(self.path.as_ref())?;
                Some(format!("{base}/{}", rest.trim_start_matches('/')))
            })
            .collect();
        urls.sort();
        Ok(urls)
    }

    /// The whole object (a report, a summary: small ones).
    pub fn get(&self) -> io::Result<Vec<u8>> {
        let result = self.block_on(self.store.get(&self.path))?;
        Ok(self.block_on(result.bytes())?.to_vec())
    }

    /// Writes `bytes` to the object so that it is complete or absent: to a
    /// temporary key beside it first, then renamed into place.
    pub fn put_atomic(&self, bytes: Vec<u8>) -> io::Result<()> {
        let name = self.path.filename().unwrap_or("object");
        let parts: Vec<object_store::path::PathPart<'_>> = self.path.parts().collect();
        let temporary = ObjectPath::from_iter(
            parts[..parts.len().saturating_sub(1)]
                .iter()
                .cloned()
                .chain(std::iter::once(object_store::path::PathPart::from(
                    format!(".{name}.umbmark-{}", unique()),
                ))),
        );
        self.block_on(self.store.put(&temporary, PutPayload::from(bytes)))?;
        let renamed = self.block_on(self.store.rename(&temporary, &self.path));
        if renamed.is_err() {
            let _ = self.block_on(self.store.delete(&temporary));
        }
        renamed
    }
}

/// A key part no other upload of this process (or another) takes.
fn unique() -> String {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    format!(
        "{}-{}-{}",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
    )
}

/// What was fetched of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Fetched {
    /// Bytes fetched (a byte fetched twice counts twice).
    pub fetched_bytes: u64,
    /// Bytes in the object.
    pub size_bytes: u64,
}

/// An object being read: its size, and the local sparse copy of the blocks
/// fetched so far.
#[derive(Debug)]
struct RemoteObject {
    location: Location,
    size: u64,
    copy: std::fs::File,
    present: Mutex<Vec<bool>>,
    fetched: AtomicU64,
}

/// The objects opened by this process, by URL: each is fetched once
/// however often it is opened (the summary, the read, the copy).
fn objects() -> &'static Mutex<HashMap<String, Arc<RemoteObject>>> {
    static OBJECTS: OnceLock<Mutex<HashMap<String, Arc<RemoteObject>>>> = OnceLock::new();
    OBJECTS.get_or_init(Default::default)
}

fn object(url: &str) -> io::Result<Arc<RemoteObject>> {
    let mut open = objects()
        .lock()
        .map_err(|_| io::Error::other("remote objects lock poisoned"))?;
    if let Some(object) = open.get(url) {
        return Ok(Arc::clone(object));
    }
    let location = Location::parse(url)?;
    let meta = location.block_on(location.store.head(&location.path))?;
    let copy = tempfile::tempfile()?;
    copy.set_len(meta.size)?;
    let blocks = usize::try_from(meta.size.div_ceil(BLOCK)).map_err(io::Error::other)?;
    let object = Arc::new(RemoteObject {
        location,
        size: meta.size,
        copy,
        present: Mutex::new(vec![false; blocks]),
        fetched: AtomicU64::new(0),
    });
    open.insert(url.to_string(), Arc::clone(&object));
    Ok(object)
}

/// What was fetched of the object at `url`, if it was opened.
pub fn fetched(url: &Path) -> Option<Fetched> {
    let open = objects().lock().ok()?;
    let object = open.get(url.to_string_lossy().as_ref())?;
    Some(Fetched {
        fetched_bytes: object.fetched.load(Ordering::Relaxed),
        size_bytes: object.size,
    })
}

/// Drops the local copy of the object at `url` (its run is done).
pub fn forget(url: &Path) {
    if let Ok(mut open) = objects().lock() {
        open.remove(url.to_string_lossy().as_ref());
    }
}

impl RemoteObject {
    /// Makes `range` present in the local copy, fetching the blocks that
    /// are missing (each run of them with one request).
    fn ensure(&self, range: Range<u64>) -> io::Result<()> {
        self.ensure_all(std::slice::from_ref(&range))
    }

    /// Makes every one of `ranges` present, the missing runs of blocks
    /// fetched at once (concurrent range requests).
    fn ensure_all(&self, ranges: &[Range<u64>]) -> io::Result<()> {
        let missing: Vec<Range<usize>> = {
            let present = self
                .present
                .lock()
                .map_err(|_| io::Error::other("remote object lock poisoned"))?;
            let mut runs: Vec<Range<usize>> = Vec::new();
            for range in ranges.iter().filter(|r| !r.is_empty()) {
                let first = (range.start / BLOCK) as usize;
                let last = (range.end.min(self.size).div_ceil(BLOCK) as usize).min(present.len());
                for block in first..last {
                    if present[block] || runs.iter().any(|r| r.contains(&block)) {
                        continue;
                    }
                    match runs.last_mut() {
                        Some(run) if run.end == block => run.end += 1,
                        _ => runs.push(block..block + 1),
                    }
                }
            }
            runs
        };
        if missing.is_empty() {
            return Ok(());
        }
        let requests = missing.iter().map(|run| {
            let bytes = run.start as u64 * BLOCK..(run.end as u64 * BLOCK).min(self.size);
            log::debug!("{}: fetching bytes {bytes:?}", self.location.url);
            let (store, path) = (Arc::clone(&self.location.store), self.location.path.clone());
            async move {
                let data = store.get_range(&path, bytes.clone()).await?;
                Ok::<_, object_store::Error>((bytes, data))
            }
        });
        let fetched = self
            .location
            .block_on(futures_util::future::try_join_all(requests))?;
        for (bytes, data) in fetched {
            if data.len() as u64 != bytes.end - bytes.start {
                return Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    format!(
                        "{} bytes at {} asked, {} given",
                        bytes.end - bytes.start,
                        bytes.start,
                        data.len()
                    ),
                ));
            }
            self.copy.write_all_at(&data, bytes.start)?;
            self.fetched.fetch_add(data.len() as u64, Ordering::Relaxed);
        }
        let mut present = self
            .present
            .lock()
            .map_err(|_| io::Error::other("remote object lock poisoned"))?;
        for run in missing {
            present[run].fill(true);
        }
        Ok(())
    }
}

/// A reader of an object in object storage, `Read + Seek` as a file is.
/// A streaming reader's reads fetch more while they follow each other,
/// twice as much each time up to 8 MiB (a reader that reads a few
/// records and stops or seeks on fetches little it does not read).
#[derive(Debug)]
pub struct RemoteReader {
    object: Arc<RemoteObject>,
    position: u64,
    streaming: bool,
    /// Where the last read ended, and its window.
    last: (u64, u64),
}

impl RemoteReader {
    /// Opens the object at `url` for reads here and there (the summary, the
    /// chunks an index points to): each read fetches what it needs.
    pub fn open(url: &Path) -> io::Result<Self> {
        Self::with(url, false)
    }

    /// Opens the object at `url` for reading it through: reads fetch ahead.
    pub fn open_streaming(url: &Path) -> io::Result<Self> {
        Self::with(url, true)
    }

    fn with(url: &Path, streaming: bool) -> io::Result<Self> {
        Ok(Self {
            object: object(&url.to_string_lossy())?,
            position: 0,
            streaming,
            last: (u64::MAX, 0),
        })
    }

    /// The object's size, bytes.
    pub fn len(&self) -> u64 {
        self.object.size
    }

    /// Whether the object is empty.
    pub fn is_empty(&self) -> bool {
        self.object.size == 0
    }

    /// Fetches `ranges` at once, ahead of reading them.
    pub fn prefetch(&self, ranges: &[Range<u64>]) -> io::Result<()> {
        self.object.ensure_all(ranges)
    }
}

impl Read for RemoteReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // A streaming read returns (and fetches) at most its window, which
        // doubles while reads follow each other: the readers above ask for
        // large buffers they need not fill.
        let window = match (self.streaming, self.last) {
            (false, _) => u64::MAX,
            (true, (last_end, window)) if last_end == self.position => {
                (2 * window).clamp(BLOCK, READ_AHEAD)
            }
            (true, _) => BLOCK,
        };
        let end = (self.position + buf.len() as u64)
            .min(self.object.size)
            .min(self.position.saturating_add(window));
        if end <= self.position {
            return Ok(0);
        }
        self.object.ensure(self.position..end)?;
        self.last = (end, window);
        let n = (end - self.position) as usize;
        self.object
            .copy
            .read_exact_at(&mut buf[..n], self.position)?;
        self.position = end;
        Ok(n)
    }
}

impl Seek for RemoteReader {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let position = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.object.size.checked_add_signed(d),
            SeekFrom::Current(d) => self.position.checked_add_signed(d),
        };
        self.position = position
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "seek before the start"))?;
        Ok(self.position)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_of_object_stores_are_remote_and_paths_are_not() {
        for url in [
            "s3://bucket/key.mcap",
            "S3://bucket/prefix/",
            "gs://b/k",
            "az://container/k",
            "https://host/bags/run.mcap",
            "http://127.0.0.1:9000/b/k",
        ] {
            assert!(is_remote(Path::new(url)), "{url}");
        }
        for path in [
            "run.mcap",
            "/data/s3/run.mcap",
            "s3:/x",
            "./s3://x",
            "file.s3",
        ] {
            assert!(!is_remote(Path::new(path)), "{path}");
        }
    }
}
