//! The viewer on a machine without a display: `nge view --web` serves a replay with Rerun's web
//! viewer, headless Chromium (installed by scripts/setup.sh) opens it through
//! `scripts/web_screenshot.py`, and the screenshot's 3D view shows the creature: enough pixels of
//! the fish's orange in the middle of the view (the blueprint frames it; it is not a speck).

mod common;
use common::*;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

/// Two consecutive free TCP ports (the web viewer's and the recording's).
fn free_ports() -> u16 {
    for _ in 0..100 {
        let Ok(a) = std::net::TcpListener::bind("127.0.0.1:0") else { continue };
        let p = a.local_addr().unwrap().port();
        if p < 65000 && std::net::TcpListener::bind(("127.0.0.1", p + 1)).is_ok() {
            return p;
        }
    }
    panic!("no two free ports");
}

/// Pixels of the fish's orange (its rgba 0.85 0.55 0.25, shaded) in the central part of the 3D
/// view, which sits between the left and right panels of a 1280 × 720 window.
fn orange_pixels(png_path: &Path) -> usize {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png_path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let mut n = 0;
    for y in h / 5..h * 4 / 5 {
        for x in w / 4..w * 3 / 4 {
            let p = &buf[(y * w + x) * ch..];
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            if r > 120 && r - b > 90 && g > b && r > g {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn the_web_viewer_shows_a_replayed_fish_in_headless_chromium() {
    let dir = tempdir();
    let rrd = dir.path().join("fish.rrd");
    let o =
        nge().args(["replay", assets()[0].to_str().unwrap(), "--task", "fish", "-o", rrd.to_str().unwrap()]).output();
    assert!(o.unwrap().status.success());
    let port = free_ports();
    let mut server = Group::spawn(
        nge()
            .args(["view", rrd.to_str().unwrap(), "--web", "--port", &port.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    );
    let stdout = server.0.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().expect("nge view prints the URL").unwrap();
    // Keep reading what it prints, so that its writes never meet a closed pipe.
    std::thread::spawn(move || lines.for_each(drop));
    let url = first.split_whitespace().find(|w| w.starts_with("http://")).expect("a URL").to_string();
    assert!(url.contains(&format!(":{port}/")), "{first}");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(std::time::Instant::now() < deadline, "the web viewer did not start");
        std::thread::sleep(std::time::Duration::from_millis(300));
    }
    let shot = dir.path().join("fish.png");
    let o = Command::new("python3")
        .arg(root().join("scripts/web_screenshot.py"))
        .args([&url, shot.to_str().unwrap(), "--wait", "20"])
        .output()
        .unwrap();
    assert!(o.status.success(), "screenshot: {}", String::from_utf8_lossy(&o.stderr));
    drop(server);
    let n = orange_pixels(&shot);
    assert!(n > 2000, "the fish covers {n} pixels of the view's centre (a speck or nothing)");
}
