//! The paper's training curves: average distance, visible steps and reward
//! per episode, one panel each, raw and smoothed, with epsilon on a second
//! axis; several runs overlaid.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::metrics_csv::{EpisodeRow, Run};
use super::{axis_number, draw_error, Picture, FONT};

/// Line colours of runs, in order (the first is the paper-figure blue).
const RUN_COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(214, 39, 40),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// One panel: which metric, and how its axis reads.
struct Panel {
    title: &'static str,
    y_desc: &'static str,
    value: fn(&EpisodeRow) -> f64,
}

const PANELS: [Panel; 3] = [
    Panel {
        title: "Avg. distance per episode",
        y_desc: "avg distance UAV-target (m)",
        value: |r| r.avg_distance_m,
    },
    Panel {
        title: "Avg. visible time per episode",
        y_desc: "visible steps (ticks of 1 s)",
        value: |r| f64::from(r.visible_steps),
    },
    Panel {
        title: "Avg. reward per episode",
        y_desc: "episode reward",
        value: |r| r.reward,
    },
];

/// The curves of one or more runs.
pub struct Curves<'a> {
    /// The runs, overlaid in this order.
    pub runs: &'a [Run],
    /// Smoothing window, episodes (trailing mean).
    pub window: usize,
}

/// The default smoothing window for runs of up to `n` episodes: about a
/// twenty-fifth of the run, at least 5 and at most 200 episodes.
pub fn default_window(n: usize) -> usize {
    (n / 25).clamp(5, 200)
}

/// Trailing mean over the last `window` values (fewer at the start).
pub fn trailing_mean(xs: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(xs.len());
    let mut sum = 0.0;
    for (i, x) in xs.iter().enumerate() {
        sum += x;
        if i >= window {
            sum -= xs[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// `lo..hi` padded by 5 %, never empty.
fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    if !lo.is_finite() || !hi.is_finite() {
        return 0.0..1.0;
    }
    let span = if hi - lo > 1e-9 {
        hi - lo
    } else {
        lo.abs().max(1.0)
    };
    (lo - 0.05 * span)..(hi + 0.05 * span)
}

impl Picture for Curves<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 1230 + 26 * self.runs.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(draw_error)?;
        let names: Vec<&str> = self.runs.iter().map(|r| r.name.as_str()).collect();
        let root = root
            .titled(
                &format!("Training curves: {}", names.join(", ")),
                (FONT, 26).into_font(),
            )
            .map_err(draw_error)?;
        let band_h = 16 + 26 * self.runs.len() as u32;
        let (band, rest) = root.split_vertically(band_h);
        self.draw_legend(&band)?;
        let panels = rest.split_evenly((3, 1));
        let max_episode = self
            .runs
            .iter()
            .flat_map(|r| r.rows.iter().map(|x| x.episode))
            .max()
            .unwrap_or(1)
            .max(1);
        let min_episode = self
            .runs
            .iter()
            .flat_map(|r| r.rows.iter().map(|x| x.episode))
            .min()
            .unwrap_or(0);
        for (panel, area) in PANELS.iter().zip(&panels) {
            self.draw_panel(panel, area, min_episode as f64..max_episode as f64)?;
        }
        Ok(())
    }
}

impl Curves<'_> {
    fn draw_panel<DB: DrawingBackend>(
        &self,
        panel: &Panel,
        area: &DrawingArea<DB, Shift>,
        x_range: std::ops::Range<f64>,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let values = self
            .runs
            .iter()
            .flat_map(|r| r.rows.iter().map(panel.value));
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        let x_range = if x_range.end > x_range.start {
            x_range
        } else {
            x_range.start..x_range.start + 1.0
        };
        let y_range = padded(lo, hi);
        let y_labels = axis_number(y_range.end - y_range.start);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, (FONT, 20))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(80)
            .right_y_label_area_size(64)
            .build_cartesian_2d(x_range.clone(), y_range)
            .map_err(draw_error)?
            .set_secondary_coord(x_range, 0.0..1.05);
        chart
            .configure_mesh()
            .x_desc("training episode")
            .y_desc(panel.y_desc)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&y_labels)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .max_light_lines(2)
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(draw_error)?;
        chart
            .configure_secondary_axes()
            .y_desc("epsilon (exploration probability)")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()
            .map_err(draw_error)?;

        for (i, run) in self.runs.iter().enumerate() {
            let colour = RUN_COLOURS[i % RUN_COLOURS.len()];
            let xs: Vec<f64> = run.rows.iter().map(|r| r.episode as f64).collect();
            let ys: Vec<f64> = run.rows.iter().map(panel.value).collect();
            let smooth = trailing_mean(&ys, self.window);
            chart
                .draw_series(LineSeries::new(
                    xs.iter().copied().zip(ys.iter().copied()),
                    colour.mix(0.25).stroke_width(1),
                ))
                .map_err(draw_error)?;
            chart
                .draw_series(LineSeries::new(
                    xs.iter().copied().zip(smooth),
                    colour.stroke_width(3),
                ))
                .map_err(draw_error)?;
            let eps = xs.iter().copied().zip(run.rows.iter().map(|r| r.epsilon));
            let eps_colour = self.epsilon_colour(colour);
            chart
                .draw_secondary_series(DashedLineSeries::new(eps, 6, 4, eps_colour.stroke_width(1)))
                .map_err(draw_error)?;
        }
        Ok(())
    }

    /// One legend for all three panels, above them: a row per run with its
    /// raw, smoothed and epsilon lines (the panels draw the same series).
    fn draw_legend<DB: DrawingBackend>(&self, band: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let style = TextStyle::from((FONT, 15).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        let (name_x, raw_x, mean_x, eps_x) = (96, 520, 700, 960);
        for (i, run) in self.runs.iter().enumerate() {
            let colour = RUN_COLOURS[i % RUN_COLOURS.len()];
            let eps_colour = self.epsilon_colour(colour);
            let y = 14 + 26 * i as i32;
            let name: String = if run.name.chars().count() > 44 {
                run.name
                    .chars()
                    .take(43)
                    .chain(std::iter::once('…'))
                    .collect()
            } else {
                run.name.clone()
            };
            let line = |x: i32| vec![(x, y), (x + 28, y)];
            band.draw(&Text::new(name, (name_x, y), style.clone()))
                .map_err(draw_error)?;
            band.draw(&PathElement::new(
                line(raw_x),
                colour.mix(0.35).stroke_width(2),
            ))
            .map_err(draw_error)?;
            band.draw(&Text::new("raw episodes", (raw_x + 36, y), style.clone()))
                .map_err(draw_error)?;
            band.draw(&PathElement::new(line(mean_x), colour.stroke_width(3)))
                .map_err(draw_error)?;
            let mean = format!("mean of last {} episodes", self.window);
            band.draw(&Text::new(mean, (mean_x + 36, y), style.clone()))
                .map_err(draw_error)?;
            band.draw(&DashedPathElement::new(
                line(eps_x),
                6,
                4,
                eps_colour.stroke_width(1),
            ))
            .map_err(draw_error)?;
            band.draw(&Text::new(
                "epsilon (right axis)",
                (eps_x + 36, y),
                style.clone(),
            ))
            .map_err(draw_error)?;
        }
        Ok(())
    }

    /// Epsilon's line: grey for one run, the run's colour when several overlap.
    fn epsilon_colour(&self, run_colour: RGBColor) -> RGBColor {
        if self.runs.len() == 1 {
            RGBColor(90, 90, 90)
        } else {
            run_colour
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::metrics_csv::parse;
    use crate::viz::{render, ImageFormat};

    #[test]
    fn trailing_mean_by_hand() {
        assert_eq!(
            trailing_mean(&[1.0, 2.0, 3.0, 4.0], 2),
            vec![1.0, 1.5, 2.5, 3.5]
        );
        assert_eq!(trailing_mean(&[4.0, 2.0], 10), vec![4.0, 3.0]);
        assert_eq!(trailing_mean(&[4.0, 2.0], 0), vec![4.0, 2.0]);
        assert!(trailing_mean(&[], 3).is_empty());
    }

    #[test]
    fn windows_stay_in_bounds() {
        assert_eq!(default_window(10), 5);
        assert_eq!(default_window(2500), 100);
        assert_eq!(default_window(1_000_000), 200);
    }

    #[test]
    fn ranges_are_never_empty() {
        let r = padded(3.0, 3.0);
        assert!(r.start < 3.0 && r.end > 3.0);
        assert_eq!(padded(f64::INFINITY, f64::NEG_INFINITY), 0.0..1.0);
    }

    fn run(name: &str, n: u64) -> Run {
        let mut text = EpisodeRow::COLUMNS.join(",") + "\n";
        for k in 0..n {
            let eps = (-(k as f64) / 30.0).exp();
            text += &format!(
                "{k},500,{eps},{},{},{},0,\n",
                40.0 - k as f64 * 0.2,
                k * 2,
                k as f64 * 3.0 - 100.0
            );
        }
        Run {
            name: name.into(),
            path: "x".into(),
            rows: parse(&text).unwrap().0,
            skipped_partial_line: false,
        }
    }

    #[test]
    fn several_runs_render_with_legends_and_units() {
        let runs = [run("paper-n3__dqn__0", 120), run("paper-n3__dqn__1", 80)];
        let svg = String::from_utf8(
            render(
                &Curves {
                    runs: &runs,
                    window: 10,
                },
                ImageFormat::Svg,
            )
            .unwrap(),
        )
        .unwrap();
        for text in [
            "avg distance UAV-target (m)",
            "paper-n3__dqn__1",
            "raw episodes",
            "epsilon (right axis)",
            "training episode",
            "mean of last 10 episodes",
        ] {
            assert!(svg.contains(text), "missing `{text}`");
        }
        let png = render(
            &Curves {
                runs: &runs[..1],
                window: 10,
            },
            ImageFormat::Png,
        )
        .unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }

    #[test]
    fn a_single_episode_renders() {
        let runs = [run("one", 1)];
        render(
            &Curves {
                runs: &runs,
                window: 5,
            },
            ImageFormat::Png,
        )
        .unwrap();
    }
}
