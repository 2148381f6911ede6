//! The replay page in a real browser: Debian's chromium, headless.
//!
//! Each test writes a replay with the `tfdqn` binary, opens it in chromium,
//! reads the status the page leaves on its `<html>` element (`ok`, or the
//! script error) from the DOM after load, takes a screenshot and checks the
//! top view is not blank.
//!
//! Chromium comes from `CHROMIUM` or the usual names on `PATH`
//! (`apt-get install -y chromium` on Debian). Without it these tests fail when
//! `CI` is set, and otherwise print a loud note and pass without checking.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{scratch_dir, tfdqn_ok};

/// The window the screenshots are taken in, and the top view's place in it
/// (the canvas of `replay.html`, 600 px square below the heading).
const WINDOW: (u32, u32) = (1200, 900);
const TOP_VIEW: (u32, u32, u32, u32) = (16, 66, 612, 660);

/// How long one chromium run may take before the test gives up on it.
const BROWSER_TIMEOUT: Duration = Duration::from_secs(90);

/// The chromium binary, or `None` after saying why (fails under `CI`).
fn chromium() -> Option<PathBuf> {
    let named = std::env::var_os("CHROMIUM").map(PathBuf::from);
    let on_path = [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ]
    .iter()
    .find_map(|name| {
        let path = std::env::var_os("PATH")?;
        std::env::split_paths(&path)
            .map(|dir| dir.join(name))
            .find(|p| p.is_file())
    });
    if let Some(found) = named.filter(|p| p.is_file()).or(on_path) {
        return Some(found);
    }
    let why = "chromium is not installed (Debian: `apt-get install -y chromium`, or set CHROMIUM=/path/to/chrome)";
    if std::env::var_os("CI").is_some() {
        panic!("{why}; CI is set, so the browser test of the replay fails instead of skipping");
    }
    // Straight to standard error, past the test harness's capture, so the
    // skip shows in a plain `cargo test`.
    let note = format!("\n!!! SKIPPED: the replay browser test did not run: {why}.\n!!! Set CI=1 to make this a failure.\n\n");
    let _ = std::io::Write::write_all(&mut std::io::stderr(), note.as_bytes());
    None
}

/// Run chromium headless on `url` with `extra` flags; returns standard output.
fn run_chromium(chrome: &Path, profile: &Path, url: &str, extra: &[&str]) -> String {
    let mut child = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--window-size={},{}", WINDOW.0, WINDOW.1))
        .args(extra)
        .arg(url)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium starts");
    // Read standard output on a thread so a large DOM cannot fill the pipe.
    let mut stdout = child.stdout.take().expect("piped stdout");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).map(|_| s)
    });
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("can wait for chromium") {
            break status;
        }
        if start.elapsed() > BROWSER_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish within {BROWSER_TIMEOUT:?} on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "chromium failed on {url}: {status}");
    reader
        .join()
        .expect("reader thread")
        .expect("chromium's output is UTF-8")
}

/// The value of attribute `name` on the page's `<html>` element.
fn html_attr(dom: &str, name: &str) -> Option<String> {
    let open = &dom[dom.find("<html")?..];
    let tag = &open[..open.find('>')?];
    let key = format!("{name}=\"");
    let at = tag.find(&key)? + key.len();
    Some(tag[at..at + tag[at..].find('"')?].to_string())
}

/// What the page says about itself after load: status, frames, colours.
fn page_report(
    chrome: &Path,
    profile: &Path,
    page: &Path,
    fragment: &str,
) -> (String, usize, usize) {
    let url = format!("file://{}{fragment}", page.display());
    let dom = run_chromium(
        chrome,
        profile,
        &url,
        &["--virtual-time-budget=3000", "--dump-dom"],
    );
    let status = html_attr(&dom, "data-replay-status")
        .unwrap_or_else(|| panic!("no status on the page: {dom:.400}"));
    let number = |name: &str| {
        html_attr(&dom, name)
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    (
        status,
        number("data-replay-frames"),
        number("data-replay-colours"),
    )
}

/// Distinct colours in the top view of a screenshot, and the share of its
/// pixels that differ from its most common colour.
fn screenshot_colours(png_path: &Path) -> (usize, f64) {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png_path).expect("the screenshot exists"),
    ));
    let mut reader = decoder.read_info().expect("the screenshot is a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("a sane size")];
    let info = reader.next_frame(&mut buf).expect("the screenshot decodes");
    assert_eq!((info.width, info.height), WINDOW, "screenshot size");
    let channels = info.color_type.samples();
    let mut counts = std::collections::HashMap::new();
    let (x0, y0, x1, y1) = TOP_VIEW;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = (y as usize * info.width as usize + x as usize) * channels;
            // Grey screenshots (one or two channels) repeat the grey level.
            let rgb = if channels >= 3 {
                (buf[i], buf[i + 1], buf[i + 2])
            } else {
                (buf[i], buf[i], buf[i])
            };
            *counts.entry(rgb).or_insert(0usize) += 1;
        }
    }
    let total: usize = counts.values().sum();
    let most = counts.values().copied().max().unwrap_or(0);
    (counts.len(), 1.0 - most as f64 / total as f64)
}

/// Write a replay with `args`, open it, and check it drew; `frames` is the
/// number of frames expected (ticks plus the start), if known.
fn replay_and_check(chrome: &Path, dir: &Path, name: &str, args: &[&str], frames: Option<usize>) {
    let page = dir.join(format!("{name}.html"));
    let mut cmd = vec!["replay"];
    cmd.extend_from_slice(args);
    cmd.extend_from_slice(&["--out", page.to_str().unwrap()]);
    tfdqn_ok(&cmd);
    let profile = dir.join(format!("{name}-profile"));
    let (status, n, colours) = page_report(chrome, &profile, &page, "#t=120");
    assert_eq!(status, "ok", "{name}: the page reported a problem");
    match frames {
        Some(want) => assert_eq!(n, want, "{name}: frames drawn"),
        None => assert!(n > 1, "{name}: {n} frames drawn"),
    }
    assert!(
        colours >= 10,
        "{name}: the top view canvas holds only {colours} colours: blank?"
    );

    let shot = dir.join(format!("{name}.png"));
    run_chromium(
        chrome,
        &profile,
        &format!("file://{}#t=120", page.display()),
        &[&format!("--screenshot={}", shot.display())],
    );
    let (distinct, drawn) = screenshot_colours(&shot);
    assert!(
        distinct >= 20,
        "{name}: the screenshot's top view has {distinct} colours"
    );
    assert!(
        drawn > 0.05,
        "{name}: only {:.1} % of the top view differs from its background",
        drawn * 100.0
    );
}

#[test]
fn replay_of_a_world_episode_draws_in_chromium() {
    let Some(chrome) = chromium() else { return };
    let dir = scratch_dir("replay_browser_world");
    replay_and_check(
        &chrome,
        &dir,
        "paper-n3-greedy",
        &[
            "--scenario",
            "paper-n3",
            "--policy",
            "greedy",
            "--seed",
            "0",
        ],
        Some(501),
    );
}

#[test]
fn replay_of_moving_buildings_draws_in_chromium() {
    let Some(chrome) = chromium() else { return };
    let dir = scratch_dir("replay_browser_moving");
    replay_and_check(
        &chrome,
        &dir,
        "urban-hard-lookahead",
        &[
            "--scenario",
            "urban-hard",
            "--policy",
            "lookahead",
            "--seed",
            "2",
        ],
        None,
    );
}

#[test]
fn a_broken_page_is_caught() {
    // The checker must be able to fail: a page whose episode is not JSON
    // reports the script error instead of `ok`.
    let Some(chrome) = chromium() else { return };
    let dir = scratch_dir("replay_browser_broken");
    let page = dir.join("good.html");
    tfdqn_ok(&[
        "replay",
        "--scenario",
        "paper-n3",
        "--policy",
        "greedy",
        "--out",
        page.to_str().unwrap(),
    ]);
    let html = std::fs::read_to_string(&page).unwrap();
    let start =
        html.find(r#"type="application/json">"#).unwrap() + r#"type="application/json">"#.len();
    let end = start + html[start..].find("</script>").unwrap();
    let broken = dir.join("broken.html");
    std::fs::write(
        &broken,
        format!("{}{{not json{}", &html[..start], &html[end..]),
    )
    .unwrap();
    let (status, _, _) = page_report(&chrome, &dir.join("profile"), &broken, "");
    assert!(
        status.starts_with("error: "),
        "a broken page reported `{status}`"
    );
}
