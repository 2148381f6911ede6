//! Trajectory plots in the style of the paper's figures 7 to 9: the top view
//! (roads dotted, buildings as green discs shaded by height, the UAV's path
//! red, the target's orange, moments of lost sight marked), a 3D view, and
//! the UAV's altitude over time with the ticks the target was not seen.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::episode_log::{EpisodeLog, LogBranch, LogObstacle};
use super::{axis_number, draw_error, emptiest_corner, obstacle_colour, Picture, FONT};

/// The UAV's colour (the paper's red).
pub const UAV: RGBColor = RGBColor(220, 30, 30);
/// The target's colour (the paper's orange).
pub const TARGET: RGBColor = RGBColor(255, 140, 0);
/// Marks of lost sight where the target left the footprint.
const LOST_OUT_OF_VIEW: RGBColor = RGBColor(40, 40, 40);
/// Marks of lost sight behind a building.
const LOST_OCCLUDED: RGBColor = RGBColor(150, 40, 200);
/// The roads.
const ROAD: RGBColor = RGBColor(110, 110, 110);

/// Corners of a circle as a polygon, for discs drawn in data units.
fn circle_points(cx: f64, cy: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// A path as strokes that plotters can draw thick without artefacts: no
/// point repeated in a row (a move up or down repeats one in the top view)
/// and no stroke turning back on itself (a move east then west). plotters
/// joins thick segments with miters, and the miter of a turn near 180 degrees
/// is a long spike; each stroke here turns by at most 120 degrees at a point.
fn strokes(points: impl Iterator<Item = [f64; 3]>) -> Vec<Vec<[f64; 3]>> {
    let mut out: Vec<Vec<[f64; 3]>> = vec![Vec::new()];
    for p in points {
        let Some(stroke) = out.last_mut() else { break };
        if stroke.last() == Some(&p) {
            continue;
        }
        if let [.., a, b] = stroke.as_slice() {
            let (u, v) = (
                [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
                [p[0] - b[0], p[1] - b[1], p[2] - b[2]],
            );
            let dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            let norms = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
                * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if dot < -0.5 * norms {
                let corner = *b;
                out.push(vec![corner]);
            }
        }
        if let Some(stroke) = out.last_mut() {
            stroke.push(p);
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// How sight was lost at a tick after a visible one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Loss {
    /// The target left the footprint.
    OutOfView,
    /// A building came between.
    Occluded,
    /// The UAV flew into a building.
    Collision,
}

/// The ticks (indices into `steps`) where sight of the target was lost: a
/// tick that is not visible after one that was.
pub fn losses(log: &EpisodeLog) -> Vec<(usize, Loss)> {
    let mut out = Vec::new();
    let mut seen = false;
    for (i, s) in log.steps.iter().enumerate() {
        let loss = match s.branch {
            LogBranch::Visible => {
                seen = true;
                continue;
            }
            LogBranch::NotVisible => Loss::OutOfView,
            LogBranch::Occluded => Loss::Occluded,
            LogBranch::Collision => Loss::Collision,
        };
        if seen || loss == Loss::Collision {
            out.push((i, loss));
        }
        seen = false;
    }
    out
}

/// Runs of consecutive ticks with the same non-visible branch: `(first tick, last tick, branch)`.
fn unseen_runs(log: &EpisodeLog) -> Vec<(u32, u32, LogBranch)> {
    let mut out: Vec<(u32, u32, LogBranch)> = Vec::new();
    for s in log.steps.iter().filter(|s| s.branch != LogBranch::Visible) {
        match out.last_mut() {
            Some(run) if run.2 == s.branch && run.1 + 1 == s.tick => run.1 = s.tick,
            _ => out.push((s.tick, s.tick, s.branch)),
        }
    }
    out
}

/// The three views of one episode.
pub struct Trajectory<'a> {
    /// The episode.
    pub log: &'a EpisodeLog,
}

impl Picture for Trajectory<'_> {
    fn size(&self) -> (u32, u32) {
        (1650, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let log = self.log;
        root.fill(&WHITE).map_err(draw_error)?;
        let title = format!(
            "{} · {} · seed {} ({} source): visible {} of {} ticks, avg distance {:.1} m, reward {:.0}",
            log.scenario,
            log.policy,
            log.seed,
            log.source,
            log.visible_steps(),
            log.steps.len(),
            log.avg_distance_m(),
            log.total_reward()
        );
        let root = root
            .titled(&title, (FONT, 22).into_font())
            .map_err(draw_error)?;
        let (left, right) = root.split_horizontally(860);
        let (upper, lower) = right.split_vertically(520);
        self.top_view(&left)?;
        self.view_3d(&upper)?;
        self.altitude(&lower)?;
        Ok(())
    }
}

impl Trajectory<'_> {
    /// The tallest thing in the picture, for the vertical axes and the shading.
    fn z_max(&self) -> f64 {
        let tallest = self
            .log
            .obstacles
            .iter()
            .map(|o| o.height_m)
            .chain(self.log.polygons.iter().map(|p| p.height_m))
            .fold(0.0, f64::max);
        let flown = self.log.uav_path().map(|p| p[2]).fold(0.0, f64::max);
        self.log.uav.h_max_m.max(tallest).max(flown).max(1.0)
    }

    fn top_view<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let log = self.log;
        let side = log.side_m;
        let (lo, hi) = log.extent_m();
        let mut chart = ChartBuilder::on(area)
            .caption("Top view", (FONT, 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(draw_error)?;
        let labels = axis_number(hi - lo);
        chart
            .configure_mesh()
            .x_desc("x, east (m)")
            .y_desc("y, north (m)")
            .x_label_formatter(&labels)
            .y_label_formatter(&labels)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .max_light_lines(1)
            .light_line_style(RGBColor(243, 243, 243))
            .draw()
            .map_err(draw_error)?;

        // The arena's edge, where the view reaches beyond it.
        if lo < 0.0 || hi > side {
            let edge = vec![
                (0.0, 0.0),
                (side, 0.0),
                (side, side),
                (0.0, side),
                (0.0, 0.0),
            ];
            chart
                .draw_series(std::iter::once(PathElement::new(
                    edge,
                    RGBColor(150, 150, 150).stroke_width(1),
                )))
                .map_err(draw_error)?;
        }

        // Roads, dotted (drawn first: the target drives under buildings).
        for (i, e) in log.roads.edges.iter().enumerate() {
            let a = log.roads.nodes[e[0]];
            let b = log.roads.nodes[e[1]];
            let series = chart
                .draw_series(DashedLineSeries::new(
                    vec![(a[0], a[1]), (b[0], b[1])],
                    2,
                    5,
                    ROAD.stroke_width(2),
                ))
                .map_err(draw_error)?;
            if i == 0 {
                series.label("road").legend(|(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 20, y)], 2, 4, ROAD.stroke_width(2))
                });
            }
        }

        // Buildings: discs (and polygons) shaded by height, labelled with it.
        let z_max = self.z_max();
        for (i, p) in log.polygons.iter().enumerate() {
            let ring = p.outline.iter().map(|v| (v[0], v[1])).collect();
            let with_label = i == 0 && log.obstacles.is_empty();
            draw_footprint(&mut chart, ring, p.height_m, z_max, with_label)?;
        }
        for (i, o) in log.obstacles.iter().enumerate() {
            draw_disc(&mut chart, o, o.center, z_max, i == 0)?;
            if let Some(end) = o.moves_to {
                let track = vec![(o.center[0], o.center[1]), (end[0], end[1])];
                chart
                    .draw_series(DashedLineSeries::new(
                        track,
                        4,
                        4,
                        RGBColor(20, 110, 35).stroke_width(1),
                    ))
                    .map_err(draw_error)?;
                let mut ring = circle_points(end[0], end[1], o.radius_m, 48);
                ring.push(ring[0]);
                chart
                    .draw_series(std::iter::once(DashedPathElement::new(
                        ring,
                        4,
                        3,
                        RGBColor(20, 110, 35).stroke_width(1),
                    )))
                    .map_err(draw_error)?;
            }
        }

        // Paths.
        let flat = |p: [f64; 3]| [p[0], p[1], 0.0];
        let in_plane =
            |stroke: &Vec<[f64; 3]>| stroke.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>();
        let target_strokes = strokes(log.target_path().map(flat));
        let uav_strokes = strokes(log.uav_path().map(flat));
        let target: Vec<(f64, f64)> = log.target_path().map(|p| (p[0], p[1])).collect();
        let uav: Vec<(f64, f64)> = log.uav_path().map(|p| (p[0], p[1])).collect();
        chart
            .draw_series(
                target_strokes
                    .iter()
                    .map(|s| PathElement::new(in_plane(s), TARGET.stroke_width(3))),
            )
            .map_err(draw_error)?
            .label("target path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], TARGET.stroke_width(3)));
        chart
            .draw_series(
                uav_strokes
                    .iter()
                    .map(|s| PathElement::new(in_plane(s), UAV.stroke_width(2))),
            )
            .map_err(draw_error)?
            .label("UAV path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], UAV.stroke_width(2)));
        chart
            .draw_series([
                Circle::new(uav[0], 7, UAV.filled()),
                Circle::new(target[0], 5, TARGET.filled()),
            ])
            .map_err(draw_error)?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
        let (ue, te) = (uav[uav.len() - 1], target[target.len() - 1]);
        chart
            .draw_series([
                TriangleMarker::new(ue, 9, UAV.filled()),
                TriangleMarker::new(te, 8, TARGET.filled()),
            ])
            .map_err(draw_error)?
            .label("end")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, BLACK.filled()));

        // Moments of lost sight, where the target was when it vanished.
        let lost = losses(log);
        let marks = |kind: Loss| {
            lost.iter()
                .filter(move |(_, k)| *k == kind)
                .map(|&(i, _)| log.steps[i].target)
                .map(|p| (p[0], p[1]))
        };
        chart
            .draw_series(
                marks(Loss::OutOfView).map(|p| Cross::new(p, 6, LOST_OUT_OF_VIEW.stroke_width(2))),
            )
            .map_err(draw_error)?
            .label("lost sight: out of view")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, LOST_OUT_OF_VIEW.stroke_width(2)));
        chart
            .draw_series(
                marks(Loss::Occluded).map(|p| Cross::new(p, 6, LOST_OCCLUDED.stroke_width(2))),
            )
            .map_err(draw_error)?
            .label("lost sight: behind a building")
            .legend(|(x, y)| Cross::new((x + 10, y), 5, LOST_OCCLUDED.stroke_width(2)));
        let crashes: Vec<(f64, f64)> = lost
            .iter()
            .filter(|(_, k)| *k == Loss::Collision)
            .map(|&(i, _)| (log.steps[i].uav[0], log.steps[i].uav[1]))
            .collect();
        if !crashes.is_empty() {
            chart
                .draw_series(
                    crashes
                        .iter()
                        .map(|&p| Circle::new(p, 9, BLACK.stroke_width(3))),
                )
                .map_err(draw_error)?
                .label("collision")
                .legend(|(x, y)| Circle::new((x + 10, y), 6, BLACK.stroke_width(2)));
        }
        // The legend goes where it hides the least of the paths and buildings.
        let frac = |p: [f64; 3]| ((p[0] - lo) / (hi - lo), (p[1] - lo) / (hi - lo));
        let buildings = log.obstacles.iter().flat_map(|o| {
            circle_points(o.center[0], o.center[1], o.radius_m, 16)
                .into_iter()
                .map(|(x, y)| frac([x, y, 0.0]))
        });
        let covered = log
            .uav_path()
            .map(frac)
            .chain(log.target_path().map(frac))
            .chain(buildings);
        chart
            .configure_series_labels()
            .position(emptiest_corner(covered, 0.3, 0.25))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 13))
            .draw()
            .map_err(draw_error)?;
        Ok(())
    }

    fn view_3d<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let log = self.log;
        let side = log.side_m;
        let z_max = self.z_max() * 1.05;
        // plotters' 3D axes are (x, vertical, depth): altitude goes second.
        let mut chart = ChartBuilder::on(area)
            .caption("3D view (x east, y north, altitude; metres)", (FONT, 18))
            .margin(10)
            .build_cartesian_3d(0.0..side, 0.0..z_max, 0.0..side)
            .map_err(draw_error)?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.65;
            pb.pitch = 0.35;
            pb.scale = 0.8;
            pb.into_matrix()
        });
        let metres = |v: &f64| format!("{v:.0} m");
        chart
            .configure_axes()
            .label_style((FONT, 12))
            .x_formatter(&metres)
            .y_formatter(&metres)
            .z_formatter(&metres)
            .light_grid_style(RGBColor(235, 235, 235))
            .max_light_lines(3)
            .draw()
            .map_err(draw_error)?;
        for o in &log.obstacles {
            let colour = obstacle_colour(o.height_m, self.z_max());
            let ring = circle_points(o.center[0], o.center[1], o.radius_m, 24);
            let sides = (0..ring.len()).map(|i| {
                let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                Polygon::new(
                    vec![
                        (a.0, 0.0, a.1),
                        (b.0, 0.0, b.1),
                        (b.0, o.height_m, b.1),
                        (a.0, o.height_m, a.1),
                    ],
                    colour.mix(0.35).filled(),
                )
            });
            chart.draw_series(sides).map_err(draw_error)?;
            let top: Vec<(f64, f64, f64)> = ring.iter().map(|&(x, y)| (x, o.height_m, y)).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(top, colour.mix(0.8).filled())))
                .map_err(draw_error)?;
        }
        let roads = log.roads.edges.iter().map(|e| {
            let (a, b) = (log.roads.nodes[e[0]], log.roads.nodes[e[1]]);
            PathElement::new(
                vec![(a[0], 0.0, a[1]), (b[0], 0.0, b[1])],
                ROAD.mix(0.5).stroke_width(1),
            )
        });
        chart.draw_series(roads).map_err(draw_error)?;
        chart
            .draw_series(
                strokes(log.target_path().map(|p| [p[0], 0.0, p[1]]))
                    .into_iter()
                    .map(|s| {
                        PathElement::new(
                            s.into_iter()
                                .map(|p| (p[0], p[1], p[2]))
                                .collect::<Vec<_>>(),
                            TARGET.stroke_width(3),
                        )
                    }),
            )
            .map_err(draw_error)?;
        chart
            .draw_series(
                strokes(log.uav_path().map(|p| [p[0], p[2], p[1]]))
                    .into_iter()
                    .map(|s| {
                        PathElement::new(
                            s.into_iter()
                                .map(|p| (p[0], p[1], p[2]))
                                .collect::<Vec<_>>(),
                            UAV.stroke_width(2),
                        )
                    }),
            )
            .map_err(draw_error)?;
        Ok(())
    }

    fn altitude<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let log = self.log;
        let last_tick = log.steps.last().map_or(1, |s| s.tick).max(1);
        let z_max = self.z_max() * 1.1;
        let mut chart = ChartBuilder::on(area)
            .caption("Altitude over time", (FONT, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..f64::from(last_tick), 0.0..z_max)
            .map_err(draw_error)?;
        chart
            .configure_mesh()
            .x_desc("tick (s)")
            .y_desc("altitude (m)")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .max_light_lines(1)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()
            .map_err(draw_error)?;
        let band = |b: LogBranch| match b {
            LogBranch::Occluded => LOST_OCCLUDED.mix(0.25),
            LogBranch::Collision => BLACK.mix(0.5),
            _ => LOST_OUT_OF_VIEW.mix(0.15),
        };
        let runs = unseen_runs(log);
        for (kind, label) in [
            (LogBranch::NotVisible, "target out of view"),
            (LogBranch::Occluded, "target behind a building"),
            (LogBranch::Collision, "collision"),
        ] {
            let rects = runs.iter().filter(|r| r.2 == kind).map(|r| {
                Rectangle::new(
                    [(f64::from(r.0) - 1.0, 0.0), (f64::from(r.1), z_max)],
                    band(kind).filled(),
                )
            });
            let series = chart.draw_series(rects).map_err(draw_error)?;
            if kind != LogBranch::Collision || runs.iter().any(|r| r.2 == kind) {
                series.label(label).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], band(kind).filled())
                });
            }
        }
        let ceiling = log.uav.h_max_m;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, ceiling), (f64::from(last_tick), ceiling)],
                6,
                4,
                UAV.mix(0.6).stroke_width(1),
            ))
            .map_err(draw_error)?
            .label(format!("UAV ceiling h_max = {ceiling:.0} m"))
            .legend(|(x, y)| {
                DashedPathElement::new(
                    vec![(x, y), (x + 20, y)],
                    4,
                    3,
                    UAV.mix(0.6).stroke_width(1),
                )
            });
        let alt = std::iter::once((0.0, log.start.uav[2]))
            .chain(log.steps.iter().map(|s| (f64::from(s.tick), s.uav[2])));
        chart
            .draw_series(LineSeries::new(alt, UAV.stroke_width(2)))
            .map_err(draw_error)?
            .label("UAV altitude")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], UAV.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 12))
            .draw()
            .map_err(draw_error)?;
        Ok(())
    }
}

/// A building's footprint in the top view, `ring` its outline: filled and
/// shaded by height, outlined, in the legend if `with_label`.
fn draw_footprint<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    ring: Vec<(f64, f64)>,
    height_m: f64,
    z_max: f64,
    with_label: bool,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let colour = obstacle_colour(height_m, z_max);
    let series = chart
        .draw_series(std::iter::once(Polygon::new(ring.clone(), colour.filled())))
        .map_err(draw_error)?;
    if with_label {
        series
            .label("building (darker = taller)")
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, colour.filled()));
    }
    let mut outline = ring;
    outline.push(outline[0]);
    chart
        .draw_series(std::iter::once(PathElement::new(
            outline,
            RGBColor(20, 90, 30).stroke_width(1),
        )))
        .map_err(draw_error)?;
    Ok(())
}

/// One building in the top view: a disc shaded by height, outlined, labelled.
fn draw_disc<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    o: &LogObstacle,
    center: [f64; 2],
    z_max: f64,
    with_label: bool,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let ring = circle_points(center[0], center[1], o.radius_m, 48);
    draw_footprint(chart, ring, o.height_m, z_max, with_label)?;
    let text_colour = if o.height_m / z_max > 0.7 {
        WHITE
    } else {
        BLACK
    };
    let style = TextStyle::from((FONT, 13).into_font())
        .color(&text_colour)
        .pos(Pos::new(HPos::Center, VPos::Center));
    chart
        .draw_series(std::iter::once(Text::new(
            format!("{:.0} m", o.height_m),
            (center[0], center[1]),
            style,
        )))
        .map_err(draw_error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::viz::{render, ImageFormat};
    use world::policy::Greedy;
    use world::Scenario;

    fn log(name: &str) -> EpisodeLog {
        EpisodeLog::record(&Scenario::load(name).unwrap(), &mut Greedy::new(), 0)
    }

    fn with_branches(branches: &[LogBranch]) -> EpisodeLog {
        let mut l = log("paper-n3");
        l.steps.truncate(branches.len());
        for (s, b) in l.steps.iter_mut().zip(branches) {
            s.branch = *b;
        }
        l
    }

    #[test]
    fn strokes_drop_repeats_and_break_at_reversals() {
        let p = |x: f64, y: f64| [x, y, 0.0];
        // East, a repeat, north (a right angle: one stroke), then back south (a new stroke).
        let path = [
            p(0.0, 0.0),
            p(2.0, 0.0),
            p(2.0, 0.0),
            p(2.0, 2.0),
            p(2.0, 0.0),
            p(4.0, 0.0),
        ];
        assert_eq!(
            strokes(path.into_iter()),
            vec![
                vec![p(0.0, 0.0), p(2.0, 0.0), p(2.0, 2.0)],
                vec![p(2.0, 2.0), p(2.0, 0.0), p(4.0, 0.0)]
            ]
        );
        assert_eq!(
            strokes(std::iter::once(p(1.0, 1.0))),
            vec![vec![p(1.0, 1.0)]]
        );
        assert!(strokes(std::iter::empty()).is_empty());
    }

    #[test]
    fn losses_are_the_ends_of_sight() {
        use LogBranch::*;
        let l = with_branches(&[
            NotVisible, Visible, Visible, NotVisible, NotVisible, Visible, Occluded, Collision,
        ]);
        assert_eq!(
            losses(&l),
            vec![
                (3, Loss::OutOfView),
                (6, Loss::Occluded),
                (7, Loss::Collision)
            ]
        );
        let runs = unseen_runs(&l);
        assert_eq!(
            runs,
            vec![
                (1, 1, NotVisible),
                (4, 5, NotVisible),
                (7, 7, Occluded),
                (8, 8, Collision)
            ]
        );
    }

    #[test]
    fn the_three_views_render_with_units_and_legend() {
        let l = log("paper-n7");
        let svg =
            String::from_utf8(render(&Trajectory { log: &l }, ImageFormat::Svg).unwrap()).unwrap();
        for text in [
            "x, east (m)",
            "y, north (m)",
            "altitude (m)",
            "tick (s)",
            "UAV path",
            "target path",
            "road",
            "50 m",
            "paper-n7 · greedy · seed 0",
        ] {
            assert!(svg.contains(text), "missing `{text}`");
        }
        let png = render(&Trajectory { log: &l }, ImageFormat::Png).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }

    #[test]
    fn moving_buildings_render() {
        let l = EpisodeLog::record(
            &Scenario::load("urban-hard").unwrap(),
            &mut Greedy::new(),
            3,
        );
        render(&Trajectory { log: &l }, ImageFormat::Png).unwrap();
    }
}
