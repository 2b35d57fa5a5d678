//! sqlite3 storage files (`.db3`): tables `topics(id, name, type, serialization_format,
//! offered_qos_profiles[, type_description_hash])` and `messages(id, topic_id, timestamp, data)`.
//!
//! Reading goes in two passes so that a corrupt page costs only the rows behind it: first the
//! small columns of every row in rowid order (a plain b-tree walk, which stops at a corrupt page
//! with everything before it in hand), sorted by timestamp; then each payload by its id.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use rusqlite::{Connection, OpenFlags, OptionalExtension};

use super::error::BagError;
use super::raw::RawMessage;

/// A row of the `topics` table.
#[derive(Debug, Clone)]
pub(crate) struct Db3Topic {
    pub id: i64,
    pub name: String,
    pub type_name: String,
    pub serialization_format: String,
    pub offered_qos_profiles: String,
    pub type_description_hash: String,
}

/// The index pass: `(timestamp, id, topic_id)` of every readable row, sorted, and the fault
/// that ended the pass early, if any.
struct Index {
    rows: Vec<(u64, i64, i64)>,
    error: Option<BagError>,
}

fn sqlite_err(path: &Path, e: impl std::fmt::Display) -> BagError {
    BagError::Sqlite {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// sqlite VM instructions between two calls of the progress handler.
const PROGRESS_OPS: i32 = 100_000;
/// Progress calls allowed for any file, and one more per this many bytes of it.
const PROGRESS_CALLS_BASE: u64 = 100;
const PROGRESS_BYTES_PER_CALL: u64 = 1024;

fn open(path: &Path) -> Result<Connection, BagError> {
    let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    open_with_budget(
        path,
        PROGRESS_CALLS_BASE + file_len / PROGRESS_BYTES_PER_CALL,
    )
}

/// [`open`] with `calls` progress-handler calls of work allowed.
fn open_with_budget(path: &Path, calls: u64) -> Result<Connection, BagError> {
    // sqlite would open a FIFO and block on it.
    crate::files::open_regular(path).map_err(|e| BagError::io(path, e))?;
    // Read-only: a reader must never create journals or change the file it inspects.
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|e| sqlite_err(path, e))?;
    // A budget of sqlite VM work proportional to the file: reading every row of a real bag costs
    // far less, so a query that runs past it (a corrupt page structure, a crafted schema) is
    // interrupted with an error instead of running for ever. Counted in work, not time, so a
    // replay at real-time rate that reads slowly is never cut.
    let mut calls_left = calls;
    conn.progress_handler(
        PROGRESS_OPS,
        Some(move || {
            calls_left = calls_left.saturating_sub(1);
            calls_left == 0
        }),
    );
    // Only stored tables: a view named `messages` can be a recursive query that never ends.
    for table in ["topics", "messages"] {
        let kind: Option<String> = conn
            .query_row(
                "SELECT type FROM sqlite_master WHERE name = ?1",
                [table],
                |row| row.get(0),
            )
            .optional()
            .map_err(|e| sqlite_err(path, format!("{table}: {e}")))?;
        match kind.as_deref() {
            Some("table") => {}
            Some(other) => {
                return Err(sqlite_err(
                    path,
                    format!("`{table}` is a {other}, not a table (a rosbag2 file has tables)"),
                ));
            }
            None => return Err(sqlite_err(path, format!("no table `{table}`"))),
        }
    }
    Ok(conn)
}

/// Reads the `topics` table (optional columns of older versions default to empty).
pub(crate) fn read_topics(path: &Path) -> Result<Vec<Db3Topic>, BagError> {
    let conn = open(path)?;
    read_topics_from(&conn, path)
}

fn read_topics_from(conn: &Connection, path: &Path) -> Result<Vec<Db3Topic>, BagError> {
    guard(path, || read_topics_unguarded(conn, path))
}

/// Runs sqlite work, turning a panic inside rusqlite (it has `expect`s on file-controlled
/// strings, e.g. column names) into an error: file contents must never take the process down.
fn guard<T>(path: &Path, f: impl FnOnce() -> Result<T, BagError>) -> Result<T, BagError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err(sqlite_err(path, "the sqlite layer panicked on this file")))
}

fn read_topics_unguarded(conn: &Connection, path: &Path) -> Result<Vec<Db3Topic>, BagError> {
    // Column names come from PRAGMA as values, never through rusqlite's column-name accessor,
    // which panics on non-UTF-8 names in a damaged schema.
    let mut info = conn
        .prepare("SELECT name FROM pragma_table_info('topics')")
        .map_err(|e| sqlite_err(path, e))?;
    let columns: Vec<String> = info
        .query_map([], |row| row.get::<_, String>(0))
        .and_then(|rows| rows.collect())
        .map_err(|e| sqlite_err(path, format!("table topics: {e}")))?;
    let has = |name: &str| columns.iter().any(|c| c == name);
    if !(has("id") && has("name") && has("type")) {
        return Err(sqlite_err(path, "table topics lacks id, name or type"));
    }
    // Optional columns of older versions read as empty text.
    let optional = |name: &str| {
        if has(name) {
            format!("COALESCE({name}, '')")
        } else {
            "''".to_owned()
        }
    };
    let sql = format!(
        "SELECT id, name, type, {}, {}, {} FROM topics ORDER BY id",
        optional("serialization_format"),
        optional("offered_qos_profiles"),
        optional("type_description_hash"),
    );
    let mut stmt = conn.prepare(&sql).map_err(|e| sqlite_err(path, e))?;
    let rows = stmt
        .query_map([], |row| {
            Ok(Db3Topic {
                id: row.get(0)?,
                name: row.get(1)?,
                type_name: row.get(2)?,
                serialization_format: row.get(3)?,
                offered_qos_profiles: row.get(4)?,
                type_description_hash: row.get(5)?,
            })
        })
        .map_err(|e| sqlite_err(path, e))?;
    rows.collect::<Result<Vec<_>, _>>()
        .map_err(|e| sqlite_err(path, format!("table topics: {e}")))
}

fn read_index(conn: &Connection, path: &Path) -> Result<Index, BagError> {
    guard(path, || read_index_unguarded(conn, path))
}

fn read_index_unguarded(conn: &Connection, path: &Path) -> Result<Index, BagError> {
    let mut stmt = conn
        .prepare("SELECT id, topic_id, timestamp FROM messages ORDER BY id")
        .map_err(|e| sqlite_err(path, e))?;
    let mut rows = stmt.query([]).map_err(|e| sqlite_err(path, e))?;
    let mut out = Vec::new();
    let mut last_id = 0i64;
    let fault = |row: i64, reason: String| BagError::SqliteRow {
        path: path.to_path_buf(),
        row,
        reason,
    };
    let error = loop {
        let row = match rows.next() {
            Ok(Some(row)) => row,
            Ok(None) => break None,
            Err(e) => {
                break Some(fault(
                    last_id.saturating_add(1),
                    format!("reading the row after id {last_id}: {e}"),
                ));
            }
        };
        let parsed = (|| -> rusqlite::Result<(i64, i64, i64)> {
            Ok((row.get(0)?, row.get(1)?, row.get(2)?))
        })();
        let (id, topic_id, timestamp) = match parsed {
            Ok(v) => v,
            Err(e) => break Some(fault(last_id.saturating_add(1), e.to_string())),
        };
        let Ok(timestamp) = u64::try_from(timestamp) else {
            break Some(fault(id, format!("negative timestamp {timestamp}")));
        };
        last_id = id;
        out.push((timestamp, id, topic_id));
    };
    // Stable order for equal stamps: insertion (id) order, as rosbag2 plays them.
    out.sort_unstable();
    Ok(Index { rows: out, error })
}

/// Messages per `topics.id`, and the first and last timestamp.
pub(crate) type Db3Summary = (HashMap<i64, u64>, Option<(u64, u64)>);

/// Counts per topic id and the time range of the readable rows (a corrupt tail is logged and
/// left to the message iterator to report).
pub(crate) fn summarize(path: &Path) -> Result<Db3Summary, BagError> {
    let conn = open(path)?;
    let index = read_index(&conn, path)?;
    if let Some(err) = &index.error {
        tracing::warn!("{err} (listing the messages before it)");
    }
    let mut counts = HashMap::new();
    for &(_, _, topic) in &index.rows {
        *counts.entry(topic).or_default() += 1;
    }
    let range = match (index.rows.first(), index.rows.last()) {
        (Some(first), Some(last)) => Some((first.0, last.0)),
        _ => None,
    };
    Ok((counts, range))
}

/// The messages of one `.db3` file in timestamp order.
pub(crate) struct Db3Messages {
    path: Arc<Path>,
    conn: Connection,
    topics: HashMap<i64, Arc<str>>,
    rows: std::vec::IntoIter<(u64, i64, i64)>,
    error: Option<BagError>,
    done: bool,
}

impl Db3Messages {
    /// Opens `path` and runs the index pass.
    pub(crate) fn open(path: &Path) -> Result<Self, BagError> {
        let conn = open(path)?;
        let topics = read_topics_from(&conn, path)?
            .into_iter()
            .map(|t| (t.id, Arc::from(t.name.as_str())))
            .collect();
        let index = read_index(&conn, path)?;
        Ok(Self {
            path: Arc::from(path),
            conn,
            topics,
            rows: index.rows.into_iter(),
            error: index.error,
            done: false,
        })
    }

    fn fetch(&self, id: i64) -> Result<Vec<u8>, BagError> {
        guard(&self.path, || self.fetch_unguarded(id))
    }

    fn fetch_unguarded(&self, id: i64) -> Result<Vec<u8>, BagError> {
        let fault = |reason: String| BagError::SqliteRow {
            path: self.path.to_path_buf(),
            row: id,
            reason,
        };
        let mut stmt = self
            .conn
            .prepare_cached("SELECT data FROM messages WHERE id = ?1")
            .map_err(|e| fault(e.to_string()))?;
        stmt.query_row([id], |row| row.get::<_, Vec<u8>>(0))
            .map_err(|e| fault(e.to_string()))
    }
}

impl Iterator for Db3Messages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let Some((timestamp, id, topic_id)) = self.rows.next() else {
            self.done = true;
            return self.error.take().map(Err);
        };
        let result = match self.topics.get(&topic_id) {
            None => Err(BagError::SqliteRow {
                path: self.path.to_path_buf(),
                row: id,
                reason: format!("topic_id {topic_id} is not in table topics"),
            }),
            Some(topic) => self.fetch(id).map(|data| RawMessage {
                topic: Arc::clone(topic),
                log_time_ns: timestamp,
                // rosbag2's sqlite3 schema has no publish time: the receive time stands in.
                publish_time_ns: timestamp,
                data,
                file: Arc::clone(&self.path),
            }),
        };
        if result.is_err() {
            self.done = true;
        }
        Some(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A db3 with `n` one-byte messages on one topic.
    fn bag_of(path: &Path, n: u32) {
        let conn = Connection::open(path).unwrap();
        conn.execute_batch(
            "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, \
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
             CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, \
             timestamp INTEGER NOT NULL, data BLOB NOT NULL);
             INSERT INTO topics VALUES (1, '/a', 'std_msgs/msg/Empty', 'cdr', '');
             BEGIN;",
        )
        .unwrap();
        let mut insert = conn
            .prepare("INSERT INTO messages(topic_id, timestamp, data) VALUES (1, ?1, x'00')")
            .unwrap();
        for i in 0..n {
            insert.execute([n - i]).unwrap();
        }
        conn.execute_batch("COMMIT;").unwrap();
    }

    #[test]
    fn a_query_past_its_work_budget_is_interrupted_and_a_real_bag_is_within_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.db3");
        bag_of(&path, 200_000);
        // The default budget reads the whole index (sorted, as replay needs it).
        let conn = open(&path).unwrap();
        let index = read_index(&conn, &path).unwrap();
        assert_eq!(index.rows.len(), 200_000);
        assert!(index.error.is_none(), "{:?}", index.error);
        // A budget far below what the index pass needs ends it with an error naming the file.
        let conn = open_with_budget(&path, 2).unwrap();
        let e = read_index(&conn, &path).map(|i| i.error);
        let text = match e {
            Err(e) | Ok(Some(e)) => e.to_string(),
            Ok(None) => panic!("the starved index pass finished"),
        };
        assert!(
            text.contains("b.db3") && text.contains("interrupt"),
            "{text}"
        );
    }
}
