//! What the lab's PNG figures (`plot`, `reproduce`, `tune`) are drawn with: the DejaVu Sans font
//! compiled into the binary (`assets/DejaVuSans.ttf`, so a machine without any system font
//! renders the same figures), the colours, a polyline and its min/max envelope, and the
//! frame, grid and legend of a panel.

use anyhow::{Result, anyhow};
use plotters::chart::MeshStyle;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

/// The family name the compiled-in font is registered under.
pub const FONT: &str = "sans-serif";
const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the compiled-in font with plotters (once per process); call before drawing text.
pub fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!(
            "the font compiled in from assets/DejaVuSans.ttf is not a valid TrueType font"
        ))
    }
}

/// The colour of each joint's series, joint 1 first.
pub const JOINT_COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
];
const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
const LEGEND_BORDER: RGBColor = RGBColor(160, 160, 160);

pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// A white PNG of `size` pixels, written to `file` when presented.
pub fn blank(file: &Path, size: (u32, u32)) -> Result<Area<'_>> {
    let root = BitMapBackend::new(file, size).into_drawing_area();
    root.fill(&WHITE)?;
    Ok(root)
}

/// One polyline of a panel.
pub struct Line {
    /// The legend entry; `None`: none.
    pub label: Option<String>,
    pub color: RGBColor,
    /// Stroke width [px].
    pub width: u32,
    pub points: Vec<(f64, f64)>,
}

impl Line {
    pub fn new(color: RGBColor, width: u32, points: Vec<(f64, f64)>) -> Line {
        Line {
            label: None,
            color,
            width,
            points,
        }
    }

    pub fn labelled(mut self, label: impl Into<String>) -> Line {
        self.label = Some(label.into());
        self
    }
}

/// The points `point(i)` for i in `range` (in x order), reduced to the first minimum and maximum
/// of y in each of `buckets` equal slices when there are more than 2·`buckets` of them. This
/// keeps every extreme (a chattering band stays a band) at a fraction of the points.
pub fn envelope(
    range: Range<usize>,
    buckets: usize,
    point: impl Fn(usize) -> (f64, f64),
) -> Vec<(f64, f64)> {
    let n = range.len();
    if n <= 2 * buckets.max(1) {
        return range.map(point).collect();
    }
    let mut out = Vec::with_capacity(2 * buckets);
    for b in 0..buckets {
        let lo = range.start + b * n / buckets;
        let hi = range.start + (b + 1) * n / buckets;
        let (mut min, mut max) = ((lo, point(lo)), (lo, point(lo)));
        for i in lo + 1..hi {
            let p = point(i);
            if p.1 < min.1.1 || min.1.1.is_nan() {
                min = (i, p);
            }
            if p.1 > max.1.1 || max.1.1.is_nan() {
                max = (i, p);
            }
        }
        let (first, second) = if min.0 <= max.0 {
            (min, max)
        } else {
            (max, min)
        };
        out.push(first.1);
        if second.0 != first.0 {
            out.push(second.1);
        }
    }
    out
}

/// The smallest and the largest finite value, `None` when there is none.
pub fn finite_bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// The sizes of a family of panels [px]: caption, margins, label areas, text and legend.
#[derive(Debug, Clone, Copy)]
pub struct PanelStyle {
    /// Caption text ([`PanelStyle::chart`]).
    pub caption: u32,
    /// Around the panel (all sides), then on the right, where the last tick label overhangs.
    pub margin: u32,
    pub margin_right: u32,
    /// Height of the x tick labels' area and width of the y tick labels' area.
    pub x_label_area: u32,
    pub y_label_area: u32,
    pub tick_label: u32,
    pub axis_desc: u32,
    pub legend_label: u32,
    /// Between the plotting area's border and the legend box.
    pub legend_margin: u32,
}

impl PanelStyle {
    /// A chart builder on `area` with this style's frame and `caption`.
    pub fn chart<'a, 'b>(
        &self,
        area: &'a Area<'b>,
        caption: &str,
    ) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
        let mut builder = self.frame(area);
        builder.caption(caption, (FONT, self.caption));
        builder
    }

    /// A chart builder on `area` with this style's margins and label areas, without a caption.
    pub fn frame<'a, 'b>(&self, area: &'a Area<'b>) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(self.margin)
            .margin_right(self.margin_right)
            .x_label_area_size(self.x_label_area)
            .y_label_area_size(self.y_label_area);
        builder
    }

    /// This style's text and the light and bold grid lines on `mesh`.
    pub fn mesh<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
        &self,
        mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    ) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
        mesh.label_style((FONT, self.tick_label))
            .axis_desc_style((FONT, self.axis_desc))
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID_BOLD)
    }

    /// The legend of the labelled series of `chart` at `position`, on a translucent white box.
    pub fn legend<'a, 'b: 'a, CT: CoordTranslate>(
        &self,
        chart: &mut ChartContext<'a, BitMapBackend<'b>, CT>,
        position: SeriesLabelPosition,
    ) -> Result<()> {
        chart
            .configure_series_labels()
            .position(position)
            .background_style(WHITE.mix(0.85))
            .border_style(LEGEND_BORDER)
            .label_font((FONT, self.legend_label))
            .margin(self.legend_margin)
            .draw()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_keeps_the_extremes_in_order() {
        let y = |i: usize| if i.is_multiple_of(2) { 1.0 } else { -1.0 } * i as f64;
        let point = |i: usize| (i as f64, y(i));
        let e = envelope(0..1000, 10, point);
        assert_eq!(e.len(), 20);
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(e.iter().map(|p| p.1).fold(f64::MIN, f64::max), 998.0);
        assert_eq!(e.iter().map(|p| p.1).fold(f64::MAX, f64::min), -999.0);
        // Short input comes back as it is.
        assert_eq!(
            envelope(5..9, 10, point),
            (5..9).map(point).collect::<Vec<_>>()
        );
        // A NaN at a slice's start does not hide the slice's extremes.
        let e = envelope(0..100, 2, |i| {
            (i as f64, if i == 0 { f64::NAN } else { y(i) })
        });
        assert!(
            e.contains(&(49.0, -49.0)) && e.contains(&(48.0, 48.0)),
            "{e:?}"
        );
    }

    #[test]
    fn bounds_skip_what_is_not_finite() {
        let v = [f64::NAN, 2.0, -1.0, f64::INFINITY, 0.5];
        assert_eq!(finite_bounds(v.into_iter()), Some((-1.0, 2.0)));
        assert_eq!(finite_bounds([f64::NAN].into_iter()), None);
        assert_eq!(finite_bounds(std::iter::empty()), None);
    }

    #[test]
    fn the_font_loads() {
        register_font().unwrap();
    }
}
