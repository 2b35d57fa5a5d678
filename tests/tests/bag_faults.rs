//! Truncated and corrupted storage files: the reader delivers every message before the fault,
//! then one error naming the file and the byte offset (MCAP) or the row (sqlite3), then ends.

use std::path::Path;

use genmapping::bag::{Bag, BagError, BagWriter, ChunkCompression, Qos, WriterOptions};
use genmapping_msgs::std_msgs::Header;

const COUNT: usize = 100;

fn header(i: usize) -> Header {
    Header {
        // ~400 bytes a message, so a 4 KiB chunk holds about ten.
        frame_id: format!("msg{i:04}-{}", "x".repeat(380 + i % 7)),
        ..Default::default()
    }
}

/// Writes COUNT messages with the given chunking; returns the MCAP file's bytes.
fn mcap_bytes(dir: &Path, compression: ChunkCompression, chunk_size: Option<u64>) -> Vec<u8> {
    let bag = dir.join("src");
    let mut w = BagWriter::create_with(
        &bag,
        WriterOptions {
            compression,
            chunk_size,
        },
    )
    .unwrap();
    let a = w.add_topic::<Header>("/a", Qos::RELIABLE_VOLATILE).unwrap();
    let b = w.add_topic::<Header>("/b", Qos::LATCHED).unwrap();
    for i in 0..COUNT {
        w.write(
            if i % 2 == 0 { &a } else { &b },
            1_000 + i as u64,
            &header(i),
        )
        .unwrap();
    }
    w.finish().unwrap();
    std::fs::read(bag.join("src_0.mcap")).unwrap()
}

/// Reads every message of `file`: the Ok prefix (frame ids) and the error that ended it.
fn read_all(file: &Path) -> (Vec<String>, Option<BagError>) {
    let bag = match Bag::open(file) {
        Ok(bag) => bag,
        Err(err) => return (Vec::new(), Some(err)),
    };
    let mut ok = Vec::new();
    let mut it = bag.messages();
    let mut error = None;
    for item in it.by_ref() {
        match item {
            Ok(m) => {
                assert!(error.is_none(), "an Ok message after the error");
                ok.push(m.decode::<Header>().unwrap().frame_id);
            }
            Err(e) => {
                assert!(error.is_none(), "two errors");
                error = Some(e);
            }
        }
    }
    assert!(it.next().is_none(), "the iterator goes on after its end");
    (ok, error)
}

/// Messages in chunks that end at or before `cut`, from the complete file's chunk index.
fn messages_in_chunks_before(full: &[u8], cut: usize) -> usize {
    let summary = mcap::read::Summary::read(full).unwrap().unwrap();
    let mut n = 0;
    for index in &summary.chunk_indexes {
        if (index.chunk_start_offset + index.chunk_length) as usize <= cut {
            let entries = summary.read_message_indexes(full, index).unwrap();
            n += entries.values().map(Vec::len).sum::<usize>();
        }
    }
    n
}

fn expected_prefix(n: usize) -> Vec<String> {
    (0..n).map(|i| header(i).frame_id).collect()
}

#[test]
fn truncated_mcap_delivers_the_chunks_before_the_cut_then_names_file_and_offset() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
        ChunkCompression::None,
    ] {
        let full = mcap_bytes(tmp.path(), compression, Some(4096));
        std::fs::remove_dir_all(tmp.path().join("src")).unwrap();
        let summary = mcap::read::Summary::read(&full).unwrap().unwrap();
        assert!(summary.chunk_indexes.len() >= 8, "want many chunks");
        let len = full.len();
        let mid_chunk = summary.chunk_indexes[3].chunk_start_offset as usize + 20;
        let mut cuts = vec![
            9,
            40,
            len / 4,
            mid_chunk,
            len / 2,
            3 * len / 4,
            len - 30,
            len - 9,
            len - 1,
        ];
        cuts.sort();
        let mut last_count = 0;
        for cut in cuts {
            let file = tmp.path().join(format!("cut_{cut}.mcap"));
            std::fs::write(&file, &full[..cut]).unwrap();
            let (ok, err) = read_all(&file);
            let want = messages_in_chunks_before(&full, cut);
            assert_eq!(ok.len(), want, "{compression:?} cut at {cut} of {len}");
            assert_eq!(
                ok,
                expected_prefix(want),
                "{compression:?} cut at {cut}: not the prefix"
            );
            assert!(ok.len() >= last_count);
            last_count = ok.len();
            match err {
                Some(BagError::Mcap {
                    path,
                    offset,
                    reason,
                }) => {
                    assert_eq!(path, file);
                    assert!(offset as usize <= cut, "offset {offset} past the cut {cut}");
                    let text = BagError::Mcap {
                        path,
                        offset,
                        reason,
                    }
                    .to_string();
                    assert!(
                        text.contains(&file.display().to_string()) && text.contains("byte"),
                        "{text}"
                    );
                }
                other => {
                    panic!("{compression:?} cut at {cut}: expected an MCAP error, got {other:?}")
                }
            }
        }
        // Cut inside the summary section: every message was read, and the fault is still told.
        assert_eq!(last_count, COUNT, "{compression:?}");
        // The complete file has no error.
        let file = tmp.path().join("full.mcap");
        std::fs::write(&file, &full).unwrap();
        let (ok, err) = read_all(&file);
        assert_eq!(ok.len(), COUNT);
        assert!(err.is_none(), "{err:?}");
    }
}

#[test]
fn unchunked_truncated_mcap_delivers_a_growing_prefix() {
    let tmp = tempfile::tempdir().unwrap();
    let full = mcap_bytes(tmp.path(), ChunkCompression::None, None);
    let mut last = 0;
    for k in 1..=10 {
        let cut = full.len() * k / 11;
        let file = tmp.path().join(format!("u{k}.mcap"));
        std::fs::write(&file, &full[..cut]).unwrap();
        let (ok, err) = read_all(&file);
        assert!(
            ok == expected_prefix(ok.len()),
            "{} delivered: not the prefix",
            ok.len()
        );
        assert!(
            ok.len() >= last && ok.len() < COUNT,
            "cut {cut}: {}",
            ok.len()
        );
        last = ok.len();
        assert!(
            matches!(err, Some(BagError::Mcap { ref path, offset, .. }) if *path == file && offset as usize <= cut)
        );
    }
    assert!(last > COUNT / 2);
}

#[test]
fn corrupt_chunk_is_reported_at_its_offset_after_the_chunks_before_it() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
        ChunkCompression::None,
    ] {
        let mut bytes = mcap_bytes(tmp.path(), compression, Some(4096));
        std::fs::remove_dir_all(tmp.path().join("src")).unwrap();
        let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
        let chunk = &summary.chunk_indexes[4];
        let start = chunk.chunk_start_offset as usize;
        let before = messages_in_chunks_before(&bytes, start);
        // Scribble over the compressed records, past the chunk header.
        let data_at = start + (chunk.chunk_length as usize) / 2;
        for b in &mut bytes[data_at..data_at + 16] {
            *b ^= 0x5a;
        }
        let file = tmp.path().join("bad.mcap");
        std::fs::write(&file, &bytes).unwrap();
        let (ok, err) = read_all(&file);
        // The damaged chunk (CRC checked) is dropped whole; every chunk before it arrives.
        assert_eq!(ok.len(), before, "{compression:?}");
        assert!(
            ok == expected_prefix(before),
            "{compression:?}: not the prefix"
        );
        match err {
            Some(BagError::Mcap { path, offset, .. }) => {
                assert_eq!(path, file);
                assert_eq!(
                    offset as usize, start,
                    "{compression:?}: the chunk's offset"
                );
            }
            other => panic!("{compression:?}: {other:?}"),
        }
        // A length field claiming more than the file holds.
        let mut bytes = std::fs::read(&file).unwrap();
        bytes[start + 1..start + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(&file, &bytes).unwrap();
        let (ok, err) = read_all(&file);
        assert!(
            ok == expected_prefix(before),
            "{compression:?}: {} delivered",
            ok.len()
        );
        assert!(matches!(err, Some(BagError::Mcap { offset, .. }) if offset as usize == start));
    }
}

#[test]
fn not_an_mcap_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("junk.mcap");
    std::fs::write(&file, b"definitely not an mcap file").unwrap();
    let err = Bag::open(&file).unwrap_err();
    assert!(matches!(err, BagError::Mcap { offset: 0, .. }), "{err:?}");
    assert!(err.to_string().contains("junk.mcap"));
    std::fs::write(&file, b"").unwrap();
    assert!(Bag::open(&file).is_err());
}

/// A db3 as rosbag2's sqlite3 plugin lays it out, with `n` messages of ~600 bytes.
fn make_db3(path: &Path, n: usize) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         INSERT INTO schema VALUES (4, 'jazzy');
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
           type_description_hash TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
           timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);
         INSERT INTO topics VALUES (1, '/a', 'std_msgs/msg/Header', 'cdr', '', '');",
    )
    .unwrap();
    for i in 0..n {
        let mut h = header(i);
        h.frame_id = format!("row{:04}MARK{}", i + 1, "y".repeat(580));
        let data = genmapping_msgs::cdr::encode(&h).unwrap();
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?1, ?2)",
            rusqlite::params![5_000 + i as i64, data],
        )
        .unwrap();
    }
}

#[test]
fn corrupt_db3_page_delivers_the_rows_before_it_then_names_file_and_row() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("bag.db3");
    make_db3(&file, 200);
    let mut bytes = std::fs::read(&file).unwrap();
    let page_size = u16::from_be_bytes([bytes[16], bytes[17]]) as usize;
    let marker = b"row0150MARK";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap();
    let page = at / page_size;
    // An invalid b-tree page type: sqlite reports the page as malformed when it gets there.
    bytes[page * page_size..page * page_size + 8].fill(0xff);
    std::fs::write(&file, &bytes).unwrap();

    let bag = Bag::open(&file).unwrap();
    let (ok, err) = read_all(&file);
    assert_eq!(bag.topic("/a").unwrap().message_count as usize, ok.len());
    assert!(
        (120..150).contains(&ok.len()),
        "{} rows delivered",
        ok.len()
    );
    for (i, frame) in ok.iter().enumerate() {
        assert!(
            frame.starts_with(&format!("row{:04}MARK", i + 1)),
            "row {i}: {frame}"
        );
    }
    match err {
        Some(BagError::SqliteRow { path, row, reason }) => {
            assert_eq!(path, file);
            assert_eq!(row as usize, ok.len() + 1, "{reason}");
            let text = BagError::SqliteRow { path, row, reason }.to_string();
            assert!(text.contains("bag.db3") && text.contains("row"), "{text}");
        }
        other => panic!("expected a row error, got {other:?}"),
    }
}

#[test]
fn db3_with_a_broken_header_or_bad_payload_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("h.db3");
    make_db3(&file, 3);
    let intact = std::fs::read(&file).unwrap();
    let mut bytes = intact.clone();
    bytes[..16].copy_from_slice(b"not sqlite here!");
    std::fs::write(&file, &bytes).unwrap();
    let err = Bag::open(&file).unwrap_err();
    assert!(err.to_string().contains("h.db3"), "{err}");

    // A payload that is not CDR of its type: the typed read names file and topic.
    std::fs::write(&file, &intact).unwrap();
    let conn = rusqlite::Connection::open(&file).unwrap();
    conn.execute("UPDATE messages SET data = x'00010000ff' WHERE id = 2", [])
        .unwrap();
    drop(conn);
    let bag = Bag::open(&file).unwrap();
    let items: Vec<_> = bag.typed::<Header>("/a").unwrap().collect();
    assert_eq!(
        items.len(),
        2,
        "one Ok, then the decode error, then the end"
    );
    assert!(items[0].is_ok());
    let err = items[1].as_ref().unwrap_err().to_string();
    assert!(err.contains("h.db3") && err.contains("/a"), "{err}");
}
