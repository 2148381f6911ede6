//! Pictures of runs and episodes: the paper's training curves and trajectory
//! plots, and a self-contained HTML replay.
//!
//! - [`metrics_csv`]: reads the trainer's `metrics.csv`;
//! - [`curves`]: draws the three training curves of the paper;
//! - [`episode_log`]: one episode as JSON, recorded from the world or written
//!   by SITL (`docs/replay-log.md`); trajectory plots and replays read only it;
//! - [`trajectory`]: the top view and the 3D and altitude views (paper figures 7 to 9);
//! - [`replay_page`]: the HTML player (`tfdqn replay`).
//!
//! Plots go through plotters into memory, PNG or SVG, and are written with
//! [`crate::output::write_atomic`]: a failed plot never leaves half a file.
//! Text is drawn with a bundled font (DejaVu Sans, `tools/assets/`), so no
//! system font library is needed and a plot looks the same on every machine.

pub mod curves;
pub mod episode_log;
pub mod metrics_csv;
pub mod replay_page;
pub mod trajectory;

use std::path::Path;

use anyhow::{anyhow, bail, Context as _};
use plotters::coord::Shift;
use plotters::prelude::*;

/// DejaVu Sans, the one font of every plot (licence in `tools/assets/LICENSE-DejaVu.txt`).
static FONT_TTF: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The font family name plots ask for.
pub const FONT: &str = "sans-serif";

/// The picture formats `--out` accepts, chosen by the file's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// A PNG bitmap.
    Png,
    /// An SVG document (text stays text).
    Svg,
}

impl ImageFormat {
    /// The format for `path`, from its extension (`.png` or `.svg`, any case).
    pub fn from_path(path: &Path) -> anyhow::Result<ImageFormat> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(ImageFormat::Png),
            Some("svg") => Ok(ImageFormat::Svg),
            _ => bail!(
                "cannot tell the picture format of {}: give a file ending in .png or .svg",
                path.display()
            ),
        }
    }
}

/// Something drawn onto one drawing area of a given size, whatever the backend.
pub trait Picture {
    /// Width and height, pixels.
    fn size(&self) -> (u32, u32);

    /// Draw onto `root`, which is `size()` big and not yet filled.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static;
}

/// Turn a plotters error into one that names what failed.
pub fn draw_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("cannot draw the plot: {e}")
}

/// Register the bundled font once per process.
fn register_font() -> anyhow::Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok());
    if ok {
        Ok(())
    } else {
        bail!("the bundled font tools/assets/DejaVuSans.ttf cannot be parsed")
    }
}

/// Draw `picture` and encode it as `format`: the bytes of a PNG or SVG file.
pub fn render(picture: &impl Picture, format: ImageFormat) -> anyhow::Result<Vec<u8>> {
    register_font()?;
    let (w, h) = picture.size();
    match format {
        ImageFormat::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
                picture.draw(&root)?;
                root.present().map_err(draw_error)?;
            }
            Ok(svg.into_bytes())
        }
        ImageFormat::Png => {
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                picture.draw(&root)?;
                root.present().map_err(draw_error)?;
            }
            encode_png(&rgb, w, h)
        }
    }
}

/// Encode an RGB8 buffer as PNG.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().context("cannot encode PNG")?;
    writer.write_image_data(rgb).context("cannot encode PNG")?;
    writer.finish().context("cannot encode PNG")?;
    Ok(out)
}

/// The line `plot trajectory` and `replay` print after writing `path` from `log`.
pub fn wrote_episode(path: &Path, log: &episode_log::EpisodeLog) -> String {
    format!(
        "wrote {}: {} on {}, {} ticks, visible {}, reward {:.1}",
        path.display(),
        log.policy,
        log.scenario,
        log.steps.len(),
        log.visible_steps(),
        log.total_reward()
    )
}

/// Refuse an output path before any work is done: its folder must exist.
/// (`write_atomic` would fail too, but only after the episode or plot.)
pub fn check_out_dir(path: &Path) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!(
            "cannot write {}: the folder {} does not exist",
            path.display(),
            dir.display()
        );
    }
    if path.is_dir() {
        bail!("cannot write {}: it is a folder", path.display());
    }
    Ok(())
}

/// The colour of a building `height_m` tall, where `max_m` is the tallest
/// thing in the picture: pale green for low ones, dark green for tall ones
/// (the paper's green cylinders, shaded by height).
pub fn obstacle_colour(height_m: f64, max_m: f64) -> RGBColor {
    let t = if max_m > 0.0 {
        (height_m / max_m).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let lerp = |lo: f64, hi: f64| (lo + (hi - lo) * t).round().clamp(0.0, 255.0) as u8;
    RGBColor(lerp(170.0, 20.0), lerp(225.0, 110.0), lerp(160.0, 35.0))
}

/// Where a legend covers the fewest data points: the corner whose box of
/// `box_w` by `box_h` (fractions of the plot) holds the fewest of `points`
/// (fractions too, x right and y up). Ties go to the upper right, then upper
/// left, lower right, lower left.
pub fn emptiest_corner(
    points: impl Iterator<Item = (f64, f64)>,
    box_w: f64,
    box_h: f64,
) -> SeriesLabelPosition {
    // Counts for upper right, upper left, lower right, lower left.
    let mut counts = [0usize; 4];
    for (x, y) in points {
        let (right, left) = (x >= 1.0 - box_w, x <= box_w);
        let (upper, lower) = (y >= 1.0 - box_h, y <= box_h);
        counts[0] += usize::from(upper && right);
        counts[1] += usize::from(upper && left);
        counts[2] += usize::from(lower && right);
        counts[3] += usize::from(lower && left);
    }
    let best = (0..4).min_by_key(|&i| counts[i]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

/// Axis labels without trailing noise: whole numbers where the axis spans
/// tens or more, one decimal below that.
pub fn axis_number(span: f64) -> impl Fn(&f64) -> String {
    move |v: &f64| {
        if span >= 20.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.1}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Square;

    impl Picture for Square {
        fn size(&self) -> (u32, u32) {
            (40, 30)
        }

        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
        where
            DB::ErrorType: 'static,
        {
            root.fill(&WHITE).map_err(draw_error)?;
            root.draw(&Rectangle::new([(10, 10), (20, 20)], RED.filled()))
                .map_err(draw_error)?;
            root.draw_text("m", &(FONT, 12).into_font().color(&BLACK), (25, 5))
                .map_err(draw_error)?;
            Ok(())
        }
    }

    #[test]
    fn formats_follow_the_extension() {
        assert_eq!(
            ImageFormat::from_path(Path::new("a/b.png")).unwrap(),
            ImageFormat::Png
        );
        assert_eq!(
            ImageFormat::from_path(Path::new("b.SVG")).unwrap(),
            ImageFormat::Svg
        );
        let err = ImageFormat::from_path(Path::new("b.jpg"))
            .unwrap_err()
            .to_string();
        assert!(err.contains(".png or .svg"), "{err}");
        assert!(ImageFormat::from_path(Path::new("noext")).is_err());
    }

    #[test]
    fn png_has_the_size_and_the_pixels_drawn() {
        let bytes = render(&Square, ImageFormat::Png).unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (40, 30));
        let px = |x: usize, y: usize| &buf[(y * 40 + x) * 3..(y * 40 + x) * 3 + 3];
        assert_eq!(px(15, 15), &[255, 0, 0]);
        assert_eq!(px(2, 2), &[255, 255, 255]);
        // The glyph left some dark pixels in its corner.
        let dark = (25..40)
            .flat_map(|x| (0..20).map(move |y| (x, y)))
            .filter(|&(x, y)| px(x, y)[0] < 128)
            .count();
        assert!(dark > 3, "the text drew {dark} dark pixels");
    }

    #[test]
    fn svg_is_an_svg_with_text() {
        let svg = String::from_utf8(render(&Square, ImageFormat::Svg).unwrap()).unwrap();
        assert!(svg.starts_with("<svg"), "{svg}");
        assert!(
            svg.contains("<text") && svg.contains("\nm\n</text>"),
            "{svg}"
        );
    }

    #[test]
    fn taller_buildings_are_darker() {
        let low = obstacle_colour(5.0, 50.0);
        let tall = obstacle_colour(45.0, 50.0);
        assert!(u32::from(tall.1) < u32::from(low.1));
        assert_eq!(obstacle_colour(80.0, 50.0), obstacle_colour(50.0, 50.0));
    }

    #[test]
    fn legends_go_where_the_data_is_not() {
        let pos =
            |pts: &[(f64, f64)]| format!("{:?}", emptiest_corner(pts.iter().copied(), 0.3, 0.3));
        assert_eq!(pos(&[]), "UpperRight");
        assert_eq!(pos(&[(0.9, 0.9), (0.95, 0.8)]), "UpperLeft");
        assert_eq!(pos(&[(0.9, 0.9), (0.1, 0.9)]), "LowerRight");
        assert_eq!(pos(&[(0.9, 0.9), (0.1, 0.9), (0.9, 0.1)]), "LowerLeft");
        assert_eq!(axis_number(100.0)(&12.34), "12");
        assert_eq!(axis_number(5.0)(&12.34), "12.3");
    }

    #[test]
    fn missing_folder_is_refused_up_front() {
        let err = check_out_dir(Path::new("/nonexistent-folder-xyz/a.png"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("does not exist"), "{err}");
        check_out_dir(Path::new("a.png")).unwrap();
    }
}
