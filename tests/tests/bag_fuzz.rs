//! File contents never panic the reader: every truncation of a small bag and many random byte
//! corruptions of MCAP (plain, zstd, lz4) and sqlite3 files are read to the end. A panic hook
//! counts panics, so one caught inside the reader's guard (a dependency panicking) fails too.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use genmapping::bag::{Bag, BagWriter, ChunkCompression, Qos, WriterOptions};
use genmapping_msgs::sensor_msgs::Image;
use tests::fixtures_dir;

static PANICS: AtomicUsize = AtomicUsize::new(0);

fn count_panics() {
    std::panic::set_hook(Box::new(|info| {
        PANICS.fetch_add(1, Ordering::SeqCst);
        eprintln!("panic: {info}");
    }));
}

/// Opens and reads everything; returns how many messages came before the end or the error.
fn read(file: &Path) -> usize {
    let Ok(bag) = Bag::open(file) else { return 0 };
    let mut n = 0;
    for item in bag.messages() {
        match item {
            Ok(m) => {
                // Decoding garbage must be an error too, never a panic.
                let _ = m.decode::<Image>();
                n += 1;
            }
            Err(_) => break,
        }
    }
    for t in bag.topics() {
        if t.type_name == "sensor_msgs/msg/Image"
            && let Ok(it) = bag.typed::<Image>(&t.name)
        {
            it.for_each(drop);
        }
    }
    n
}

/// A small deterministic generator (xorshift), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

fn corrupt_many(original: &[u8], name: &str, rounds: usize, seed: u64) {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join(name);
    let mut rng = Rng(seed);
    for _ in 0..rounds {
        let mut bytes = original.to_vec();
        for _ in 0..1 + rng.next() % 4 {
            let at = (rng.next() as usize) % bytes.len();
            bytes[at] = rng.next() as u8;
        }
        std::fs::write(&file, &bytes).unwrap();
        read(&file);
    }
}

fn our_mcap(compression: ChunkCompression) -> Vec<u8> {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("f");
    let options = WriterOptions {
        compression,
        chunk_size: Some(1024),
    };
    let mut w = BagWriter::create_with(&dir, options).unwrap();
    let t = w.add_topic::<Image>("/img", Qos::SENSOR).unwrap();
    for i in 0..12u8 {
        let img = Image {
            height: 1,
            width: 100,
            data: vec![i; 300],
            ..Default::default()
        };
        w.write(&t, u64::from(i), &img).unwrap();
    }
    w.finish().unwrap();
    std::fs::read(dir.join("f_0.mcap")).unwrap()
}

#[test]
fn no_input_makes_the_reader_panic() {
    count_panics();
    let tmp = tempfile::tempdir().unwrap();
    // Every truncation of a rosbags MCAP, in steps of 3 bytes.
    let mcap = std::fs::read(fixtures_dir().join("bags/rosbags_mcap/rosbags_mcap.mcap")).unwrap();
    let file = tmp.path().join("t.mcap");
    let mut last = 0;
    for cut in (0..mcap.len()).step_by(3) {
        std::fs::write(&file, &mcap[..cut]).unwrap();
        let n = read(&file);
        assert!(n >= last, "a longer prefix gave fewer messages at {cut}");
        last = n;
    }
    // Random corruption of our files with each compression, and of the rosbags ones.
    for (k, compression) in [
        ChunkCompression::None,
        ChunkCompression::Zstd,
        ChunkCompression::Lz4,
    ]
    .into_iter()
    .enumerate()
    {
        corrupt_many(
            &our_mcap(compression),
            "c.mcap",
            300,
            0x9e37_79b9 + k as u64,
        );
    }
    corrupt_many(&mcap, "r.mcap", 1000, 7);
    let zstd = std::fs::read(fixtures_dir().join("bags/rosbags_zstd/rosbags_zstd.mcap")).unwrap();
    corrupt_many(&zstd, "z.mcap", 1000, 11);
    let db3 = std::fs::read(fixtures_dir().join("bags/rosbags_db3/rosbags_db3.db3")).unwrap();
    corrupt_many(&db3, "d.db3", 500, 13);
    assert_eq!(
        PANICS.load(Ordering::SeqCst),
        0,
        "panics happened (see stderr)"
    );
}
