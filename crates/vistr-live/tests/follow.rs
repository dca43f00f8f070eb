//! The `dir:` feed against a writer that owes it nothing.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::Path;
use std::thread;
use std::time::{Duration, Instant};

use vistr_data::{AngleUnit, Mask, encode_mask_png};
use vistr_live::{DirCell, DirFeed, Event, FollowError, FollowSettings, MaskProblem, Position};

const H: usize = 24;
const W: usize = 32;
const FPS: f64 = 30.0;

fn cell() -> DirCell {
    DirCell {
        joints: vec!["s".into(), "l".into()],
        height: H,
        width: W,
        fps: FPS,
        angle_unit: AngleUnit::Deg,
        object_ids: None,
    }
}

fn settings() -> FollowSettings {
    FollowSettings { poll: Duration::from_millis(2), grace: Duration::from_millis(200) }
}

fn mask(k: u64) -> Mask {
    Mask::from_fn(H, W, |r, c| (r + 2 * c + k as usize).is_multiple_of(5))
}

/// Frame `k`'s time and angles (degrees) as the writer writes them.
fn row_values(k: u64) -> (f64, [f64; 2]) {
    (k as f64 / FPS, [10.0 + 1.5 * k as f64, -20.0 + 0.25 * k as f64])
}

fn row_text(k: u64) -> String {
    let (t, [s, l]) = row_values(k);
    format!("{k},{t},{s},{l}\n")
}

fn new_run() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    fs::create_dir(dir.path().join("masks")).unwrap();
    dir
}

fn write_mask(run: &Path, k: u64) {
    fs::write(run.join(format!("masks/{k:06}.png")), encode_mask_png(&mask(k))).unwrap();
}

fn append(run: &Path, text: &str) {
    let mut file = OpenOptions::new().create(true).append(true).open(run.join("encoder.csv")).unwrap();
    file.write_all(text.as_bytes()).unwrap();
}

fn end(run: &Path) {
    fs::write(run.join("END"), "").unwrap();
}

/// Events until `End` (included), failing after a few seconds.
fn collect(feed: &mut DirFeed) -> Vec<Event> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut events = Vec::new();
    while Instant::now() < deadline {
        if let Some(event) = feed.next_event(Duration::from_millis(100)).unwrap() {
            let done = event == Event::End;
            events.push(event);
            if done {
                return events;
            }
        }
    }
    panic!("no END after {events:?}");
}

fn next(feed: &mut DirFeed) -> Event {
    feed.next_event(Duration::from_secs(5)).unwrap().expect("an event within 5 s")
}

/// Checks a frame with its row as the writer wrote it.
fn assert_frame(event: &Event, k: u64) {
    let Event::Frame { frame, time_s, mask: Ok(m), reported: Some(reported) } = event else {
        panic!("frame {k} with mask and row expected, got {event:?}");
    };
    let (t, degrees) = row_values(k);
    assert_eq!(*frame, k);
    assert!((time_s - t).abs() < 1e-12, "frame {k}: time {time_s}");
    assert_eq!(m, &mask(k), "frame {k}: mask");
    for (got, want) in reported.iter().zip(degrees) {
        assert!((got - want.to_radians()).abs() < 1e-12, "frame {k}: {reported:?}");
    }
}

#[test]
fn follows_a_writer_that_writes_half_files() {
    let dir = new_run();
    let run = dir.path().to_path_buf();
    const FRAMES: u64 = 10;
    let writer = thread::spawn(move || {
        let pause = || thread::sleep(Duration::from_millis(8));
        append(&run, "frame,time_s,");
        pause();
        append(&run, "s,l\n");
        for k in 0..FRAMES {
            let row_first = k.is_multiple_of(3);
            if row_first {
                append(&run, &row_text(k));
            }
            // The PNG in two halves, with a pause between.
            let bytes = encode_mask_png(&mask(k));
            let mut file = File::create(run.join(format!("masks/{k:06}.png"))).unwrap();
            file.write_all(&bytes[..bytes.len() / 2]).unwrap();
            file.flush().unwrap();
            pause();
            file.write_all(&bytes[bytes.len() / 2..]).unwrap();
            drop(file);
            if !row_first {
                // Sometimes the row in two writes, a half line first.
                let text = row_text(k);
                if k % 2 == 1 {
                    let (a, b) = text.split_at(text.len() / 2);
                    append(&run, a);
                    pause();
                    append(&run, b);
                } else {
                    append(&run, &text);
                }
            }
            pause();
        }
        end(&run);
    });
    let mut feed = DirFeed::open(dir.path(), cell(), settings()).unwrap();
    let events = collect(&mut feed);
    writer.join().unwrap();
    assert_eq!(events.len() as u64, FRAMES + 1, "{events:?}");
    for (k, event) in events[..FRAMES as usize].iter().enumerate() {
        assert_frame(event, k as u64);
    }
    // The end is reported again.
    assert_eq!(next(&mut feed), Event::End);
}

#[test]
fn a_mask_that_never_decodes_is_degraded_after_the_grace_once_the_next_is_complete() {
    let dir = new_run();
    let run = dir.path();
    append(run, "frame,time_s,s,l\n");
    for k in 0..2 {
        append(run, &row_text(k));
    }
    write_mask(run, 0);
    fs::write(run.join("masks/000001.png"), b"\x89PNG not really").unwrap();
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    assert_frame(&next(&mut feed), 0);
    // Frame 2 is not there yet: frame 1 waits, however long.
    assert_eq!(feed.next_event(Duration::from_millis(400)).unwrap(), None);

    write_mask(run, 2);
    append(run, &row_text(2));
    let complete = Instant::now();
    match next(&mut feed) {
        Event::Frame { frame: 1, mask: Err(problem), reported: Some(_), .. } => {
            assert!(complete.elapsed() >= settings().grace, "delivered after {:?}", complete.elapsed());
            assert_eq!(problem.tag(), "mask_unreadable");
            let MaskProblem::Unreadable { path, message } = &problem else { panic!("{problem:?}") };
            assert!(path.ends_with("masks/000001.png"));
            assert!(message.contains("000001.png: not a readable PNG"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert_frame(&next(&mut feed), 2);
    assert_eq!(feed.next_event(Duration::from_millis(50)).unwrap(), None);
}

#[test]
fn a_row_that_does_not_come_leaves_its_frame_encoder_stale_once_the_camera_moved_on() {
    let dir = new_run();
    let run = dir.path();
    append(run, "frame,time_s,s,l\n");
    append(run, &row_text(0));
    write_mask(run, 0);
    write_mask(run, 1);
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    assert_frame(&next(&mut feed), 0);
    // Frame 1 has its mask, not its row; frame 2's mask is not there: frame 1 waits.
    assert_eq!(feed.next_event(Duration::from_millis(400)).unwrap(), None);
    write_mask(run, 2);
    let moved_on = Instant::now();
    match next(&mut feed) {
        Event::Frame { frame: 1, mask: Ok(_), reported: None, time_s } => {
            assert!(moved_on.elapsed() >= settings().grace, "delivered after {:?}", moved_on.elapsed());
            assert!((time_s - 1.0 / FPS).abs() < 1e-9, "extrapolated from frame 0: {time_s}");
        }
        other => panic!("{other:?}"),
    }
    // Row 1, late, is dropped; row 2 comes in time for its frame.
    append(run, &row_text(1));
    append(run, &row_text(2));
    assert_frame(&next(&mut feed), 2);
}

#[test]
fn at_end_what_is_complete_is_delivered() {
    let dir = new_run();
    let run = dir.path();
    // Five-digit names (SAM-Track's), a mask that never decodes, a mask
    // without a row, and a last row without its newline.
    for k in [0u64, 2] {
        fs::write(run.join(format!("masks/{k:05}.png")), encode_mask_png(&mask(k))).unwrap();
    }
    fs::write(run.join("masks/00001.png"), b"broken").unwrap();
    fs::write(run.join("masks/00000_new.png"), b"ignored").unwrap();
    append(run, "frame,time_s,s,l\n");
    append(run, &row_text(0));
    append(run, row_text(1).trim_end());
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    assert_frame(&next(&mut feed), 0);
    assert_eq!(feed.next_event(Duration::from_millis(50)).unwrap(), None);
    end(run);
    let events = collect(&mut feed);
    assert_eq!(events.len(), 3, "{events:?}");
    match &events[0] {
        Event::Frame { frame: 1, mask: Err(MaskProblem::Unreadable { .. }), reported: Some(angles), .. } => {
            assert!((angles[0] - row_values(1).1[0].to_radians()).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    match &events[1] {
        Event::Frame { frame: 2, mask: Ok(m), reported: None, time_s } => {
            assert_eq!(m, &mask(2));
            assert!((time_s - (row_values(1).0 + 1.0 / FPS)).abs() < 1e-12, "{time_s}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(events[2], Event::End);
}

#[test]
fn rows_past_the_last_mask_are_readings_at_end() {
    let dir = new_run();
    let run = dir.path();
    write_mask(run, 0);
    append(run, "frame,time_s,s,l\n");
    for k in 0..3 {
        append(run, &row_text(k));
    }
    end(run);
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    let events = collect(&mut feed);
    assert_eq!(events.len(), 4, "{events:?}");
    assert_frame(&events[0], 0);
    for (k, event) in [1u64, 2].into_iter().zip(&events[1..3]) {
        let Event::Reading { frame, time_s, reported } = event else { panic!("{event:?}") };
        assert_eq!((*frame, *time_s), (k, row_values(k).0));
        assert_eq!(reported.len(), 2);
    }
}

#[test]
fn bad_rows_are_refused_with_their_lines_and_the_feed_goes_on() {
    let dir = new_run();
    let run = dir.path();
    for k in 0..=6 {
        write_mask(run, k);
    }
    append(
        run,
        "frame,time_s,s,l\n\
         0,0.0,1,2\n\
         1,0.1,x,2\n\
         2,0.2,1\n\
         3,-1.0,1,2\n\
         5,0.5,1,2\n\
         \n\
         6,0.6,1,2\n\
         6,0.7,1,2\n",
    );
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    // No END: frames whose rows were refused or skipped still flow.
    let mut refused = Vec::new();
    let mut frames = Vec::new();
    while frames.len() < 7 {
        match next(&mut feed) {
            Event::Refused(line) => refused.push(line.to_string()),
            Event::Frame { frame, reported, mask, .. } => {
                assert!(mask.is_ok());
                frames.push((frame, reported.is_some()));
            }
            other => panic!("{other:?}"),
        }
    }
    let path = run.join("encoder.csv");
    let at = |line: u32, reason: &str| format!("{}:{line}: {reason}", path.display());
    assert_eq!(
        refused,
        vec![
            at(3, "column `s`: `x` is not a number"),
            at(4, "3 fields, expected 4 (frame, time_s and 2 joints)"),
            at(5, "column `time_s`: -1 s is before the previous row's 0 s (time must not go backwards)"),
            at(6, "column `frame`: frame 5 where frame 4 was expected (frames count from 0 without gaps)"),
            at(9, "column `frame`: frame 6 where frame 7 was expected (frames count from 0 without gaps)"),
        ]
    );
    assert_eq!(frames, vec![(0, true), (1, false), (2, false), (3, false), (4, false), (5, false), (6, true)]);
    assert_eq!(feed.next_event(Duration::from_millis(50)).unwrap(), None);
}

#[test]
fn a_header_that_does_not_match_the_joints_is_fatal() {
    let dir = new_run();
    let run = dir.path();
    append(run, "frame,time_s,s,x\n");
    let error = DirFeed::open(run, cell(), settings()).unwrap_err();
    assert!(matches!(error, FollowError::Header(_)), "{error:?}");
    assert_eq!(
        error.to_string(),
        format!("{}:1: header must be `frame,time_s,s,l`, found `frame,time_s,s,x`", run.join("encoder.csv").display())
    );

    // A header written after the feed opened fails the next call.
    let dir = new_run();
    let mut feed = DirFeed::open(dir.path(), cell(), settings()).unwrap();
    append(dir.path(), "frame,time_s,s\n");
    let error = feed.next_event(Duration::from_millis(100)).unwrap_err();
    assert!(error.to_string().contains(":1: header has 1 joint columns, the manifest lists 2 joints"), "{error}");
}

#[test]
fn a_missing_folder_is_refused_at_open() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-run");
    let error = DirFeed::open(&missing, cell(), settings()).unwrap_err();
    assert!(matches!(error, FollowError::MissingFolder { .. }), "{error:?}");
    assert_eq!(error.to_string(), format!("{}: no such run folder", missing.display()));
}

#[test]
fn a_resumed_feed_skips_the_frames_delivered() {
    let dir = new_run();
    let run = dir.path();
    // Rows run ahead of the masks, so the position must point before pending rows.
    append(run, "frame,time_s,s,l\n");
    for k in 0..6 {
        append(run, &row_text(k));
    }
    for k in 0..3 {
        write_mask(run, k);
    }
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    for k in 0..3 {
        assert_frame(&next(&mut feed), k);
    }
    let saved = serde_json::to_string(&feed.position()).unwrap();
    drop(feed);
    let position: Position = serde_json::from_str(&saved).unwrap();
    assert_eq!(position.next_frame, 3);
    assert!(position.encoder_bytes > 0);

    // The delivered masks are gone: a resumed feed must not need them.
    for k in 0..3 {
        fs::remove_file(run.join(format!("masks/{k:06}.png"))).unwrap();
    }
    for k in 3..6 {
        write_mask(run, k);
    }
    end(run);
    for start in [position, Position::at_frame(3)] {
        let mut feed = DirFeed::resume(run, cell(), settings(), &start).unwrap();
        let events = collect(&mut feed);
        assert_eq!(events.len(), 4, "{events:?}");
        for (k, event) in (3..6).zip(&events) {
            assert_frame(event, k);
        }
    }
}

#[test]
fn a_shrinking_encoder_file_is_fatal() {
    let dir = new_run();
    let run = dir.path();
    append(run, "frame,time_s,s,l\n0,0,1,2\n");
    let mut feed = DirFeed::open(run, cell(), settings()).unwrap();
    fs::write(run.join("encoder.csv"), "frame,").unwrap();
    let error = feed.next_event(Duration::from_millis(50)).unwrap_err();
    assert!(matches!(error, FollowError::Truncated { consumed: 25, len: 6, .. }), "{error:?}");
}

#[test]
fn public_types_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<DirFeed>();
    check::<Event>();
    check::<FollowError>();
    check::<Position>();
}

#[test]
fn labelled_masks_are_decoded_with_the_models_object_ids() {
    use vistr_data::{LabelMask, ObjectIds, encode_label_png};
    let dir = new_run();
    let run = dir.path();
    let ids: ObjectIds = "1,3".parse().unwrap();
    // Robot 1 and gripper 3 in frame 0, only the workpiece 2 in frame 1.
    let labels = [
        LabelMask::from_fn(H, W, |r, c| [0, 1, 2, 3][(r + c) % 4]),
        LabelMask::from_fn(H, W, |r, c| if (r + c) % 4 == 2 { 2 } else { 0 }),
    ];
    append(run, "frame,time_s,s,l\n");
    for (k, l) in labels.iter().enumerate() {
        fs::write(run.join(format!("masks/{k:06}.png")), encode_label_png(l)).unwrap();
        append(run, &row_text(k as u64));
    }
    end(run);
    let mut feed = DirFeed::open(run, DirCell { object_ids: Some(ids.clone()), ..cell() }, settings()).unwrap();
    let events = collect(&mut feed);
    let masks: Vec<&Mask> = events
        .iter()
        .filter_map(|e| match e {
            Event::Frame { mask: Ok(m), .. } => Some(m),
            _ => None,
        })
        .collect();
    assert_eq!(masks, [&labels[0].foreground(Some(&ids)), &labels[1].foreground(Some(&ids))]);
    assert_eq!(masks[1].count_ones(), 0, "the workpiece alone is no robot");
}
