//! An interrupted run leaves no partial output: the temporary file of a write under way is
//! removed, and the command line stops on Ctrl-C with exit status 130. (Its own test binary:
//! removing the writes under way would remove those of other tests running beside it.)

use radiosity::io::{remove_unfinished, write_atomically};
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn an_interrupted_write_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.ply");
    let result = write_atomically(&path, |w| {
        std::io::Write::write_all(w, b"ply\n")?;
        // The interrupt arrives mid-write: its temporary file is the one under way.
        assert_eq!(remove_unfinished(), 1);
        Ok(())
    });
    assert!(result.is_err());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
    // Once a write has ended, whichever way, nothing of it is under way.
    write_atomically(&path, |w| std::io::Write::write_all(w, b"ply\n")).unwrap();
    assert_eq!(remove_unfinished(), 0);
    assert_eq!(std::fs::read(&path).unwrap(), b"ply\n");
}

#[test]
fn ctrl_c_stops_the_command_line_with_status_130_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("room.png");
    // Several seconds of work: the interrupt arrives while it solves.
    let child = Command::new(env!("CARGO_BIN_EXE_radiosity"))
        .args(["render", "room-100k", "-q", "-o"])
        .arg(&out)
        .env("RAYON_NUM_THREADS", "1")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}
