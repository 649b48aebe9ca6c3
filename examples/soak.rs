//! Soak: a long rendered flight through the `stream` example on one thread,
//! watching its resident memory and its `track` latency over time.
//!
//! ```text
//! cargo build --release --example stream --example soak
//! nice target/release/examples/soak [--frames 100000] [--distinct 12] [--every 10000]
//! ```
//! `--distinct` frames of a moving flight (examples/common/sequence.rs: the RCM
//! circling the image, the camera rolling, tilting and changing height) are
//! rendered once, converted to I420, and cycled with their poses, so the camera
//! moves between every two frames while rendering stays out of the measurement.
//! The frames go to `stream`'s stdin (one detector thread, `[detector] threads = 1`),
//! its lines are read back, and for every `--every` frames this prints the found
//! count, the p50/p99/max of `elapsed_ms` (the `track` time) and `stream`'s VmRSS
//! and VmHWM from /proc (Linux), as a Markdown table.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

#[path = "common/sequence.rs"]
mod sequence;

struct Args {
    frames: usize,
    distinct: usize,
    every: usize,
}

fn parse_args() -> Result<Args, lexopt::Error> {
    use lexopt::prelude::*;
    let mut a = Args {
        frames: 100_000,
        distinct: 12,
        every: 10_000,
    };
    let mut p = lexopt::Parser::from_env();
    while let Some(arg) = p.next()? {
        match arg {
            Long("frames") => a.frames = p.value()?.parse()?,
            Long("distinct") => a.distinct = p.value()?.parse()?,
            Long("every") => a.every = p.value()?.parse()?,
            _ => return Err(arg.unexpected()),
        }
    }
    Ok(a)
}

/// A `Vm*` line of /proc/<pid>/status, kB; `None` once the process is gone.
fn vm_kb(pid: u32, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    sorted[((p * n as f64).ceil() as usize).clamp(1, n) - 1]
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) if a.distinct > 0 && a.every > 0 && a.frames > 0 => a,
        Ok(_) => {
            eprintln!("--frames, --distinct and --every must be positive");
            return ExitCode::from(2);
        }
        Err(e) => {
            eprintln!("{e}\nusage: soak [--frames N] [--distinct K] [--every M]");
            return ExitCode::from(2);
        }
    };
    let exe = std::env::current_exe().expect("own path");
    let stream = exe.with_file_name(format!("stream{}", std::env::consts::EXE_SUFFIX));
    if !stream.is_file() {
        eprintln!(
            "{} not found: cargo build --release --example stream",
            stream.display()
        );
        return ExitCode::from(2);
    }
    let dir = std::env::temp_dir().join(format!("colormark-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch directory");
    let t0 = Instant::now();
    let specs: Vec<_> = (0..args.distinct).map(sequence::flight_spec).collect();
    let frames: Vec<Vec<u8>> = specs
        .iter()
        .map(|s| sequence::i420(&sequence::render_rgb(s)))
        .collect();
    eprintln!(
        "soak: {} frames rendered in {:.1} s",
        frames.len(),
        t0.elapsed().as_secs_f64()
    );
    let config = dir.join("flight.toml");
    std::fs::write(&config, sequence::config_toml(&specs[0])).expect("write config");
    let poses_path: PathBuf = dir.join("poses.jsonl");
    {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&poses_path).expect("poses"));
        let records: Vec<String> = specs
            .iter()
            .map(|s| sequence::pose_record(&s.pose, None))
            .collect();
        for i in 0..args.frames {
            // The time of a 30 fps camera, so the lines carry "t" as a log would.
            let r = &records[i % records.len()];
            let with_t = format!("{{\"t\": {},{}", i as f64 / 30.0, &r[1..]);
            writeln!(w, "{with_t}").expect("write poses");
        }
    }
    let mut child = Command::new(&stream)
        .args(["--config".as_ref(), config.as_os_str()])
        .args(["--format", "i420", "--poses"])
        .arg(&poses_path)
        .arg("-")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start stream");
    let pid = child.id();
    let mut stdin = child.stdin.take().expect("stdin");
    let n = args.frames;
    let writer = std::thread::spawn(move || {
        for i in 0..n {
            if stdin.write_all(&frames[i % frames.len()]).is_err() {
                break;
            }
        }
    });
    let reader = BufReader::new(child.stdout.take().expect("stdout"));
    println!("| frames | found | track p50 ms | p99 ms | max ms | VmRSS kB | VmHWM kB |");
    println!("|---|---|---|---|---|---|---|");
    let (mut block, mut found, mut seen) = (Vec::with_capacity(args.every), 0usize, 0usize);
    let (mut rss_first, mut rss_last) = (None, None);
    let start = Instant::now();
    for line in reader.lines() {
        let line = line.expect("read stream output");
        let v: serde_json::Value = serde_json::from_str(&line).expect("a JSON line");
        seen += 1;
        if v["found"] == true {
            found += 1;
        }
        if let Some(ms) = v["elapsed_ms"].as_f64() {
            block.push(ms);
        }
        if seen == 1 {
            rss_first = vm_kb(pid, "VmRSS:");
        }
        if seen % args.every == 0 || seen == n {
            let rss = vm_kb(pid, "VmRSS:");
            rss_last = rss.or(rss_last);
            block.sort_by(f64::total_cmp);
            println!(
                "| {seen} | {found} | {:.3} | {:.3} | {:.3} | {} | {} |",
                percentile(&block, 0.5),
                percentile(&block, 0.99),
                block.last().copied().unwrap_or(f64::NAN),
                rss.map_or("-".into(), |k| k.to_string()),
                vm_kb(pid, "VmHWM:").map_or("-".into(), |k| k.to_string()),
            );
            block.clear();
            found = 0;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    writer.join().expect("writer");
    let status = child.wait().expect("stream exit");
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "\n{seen} frames in {wall:.1} s ({:.0} fps through the pipe); VmRSS after frame 1: {} kB, after frame {seen}: {} kB; stream exit {status}",
        seen as f64 / wall,
        rss_first.map_or("-".into(), |k| k.to_string()),
        rss_last.map_or("-".into(), |k| k.to_string()),
    );
    if seen == n && status.success() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
