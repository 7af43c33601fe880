//! Test helpers: draw a plot with plotters' bitmap backend and read its pixels, so tests can
//! check the lines and tick marks a plot claims where a person sees them (the SVG probes read
//! the elements instead).
//!
//! The bitmap backend has no font here (plotters' `ttf` and `ab_glyph` features are not
//! built), so [`TextLog`] draws no glyphs: it records each text with its anchor pixel, which
//! lets a test find the label beside a tick mark. Set `ILC_PLOT_PIXELS_DIR` to keep the
//! pictures (text left out) as PPM files for a look.

use std::cell::RefCell;
use std::rc::Rc;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

/// A text the plot drew: its content and anchor pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub text: String,
    pub x: i32,
    pub y: i32,
}

/// A drawn plot's pixels and texts.
pub struct Picture {
    pub width: u32,
    pub height: u32,
    rgb: Vec<u8>,
    pub texts: Vec<Label>,
}

/// The bitmap backend, with texts recorded instead of drawn.
pub struct TextLog<'a> {
    inner: BitMapBackend<'a>,
    texts: Rc<RefCell<Vec<Label>>>,
}

type Failure<'a> = DrawingErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>;

impl<'a> DrawingBackend for TextLog<'a> {
    type ErrorType = <BitMapBackend<'a> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), Failure<'a>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), Failure<'a>> {
        self.inner.present()
    }
    fn draw_pixel(&mut self, at: BackendCoord, color: BackendColor) -> Result<(), Failure<'a>> {
        self.inner.draw_pixel(at, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), Failure<'a>> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), Failure<'a>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), Failure<'a>> {
        self.inner.draw_path(path, style)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vertices: I,
        style: &S,
    ) -> Result<(), Failure<'a>> {
        self.inner.fill_polygon(vertices, style)
    }
    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        _style: &T,
        at: BackendCoord,
    ) -> Result<(), Failure<'a>> {
        self.texts.borrow_mut().push(Label {
            text: text.to_string(),
            x: at.0,
            y: at.1,
        });
        Ok(())
    }
}

/// Draws a plot of `size` with `paint` and keeps it as `name`.ppm when `ILC_PLOT_PIXELS_DIR`
/// is set.
pub fn draw<E: std::fmt::Debug>(
    name: &str,
    size: (u32, u32),
    paint: impl FnOnce(&DrawingArea<TextLog, Shift>) -> Result<(), E>,
) -> Picture {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    let texts = Rc::new(RefCell::new(Vec::new()));
    {
        let backend = TextLog {
            inner: BitMapBackend::with_buffer(&mut rgb, size),
            texts: texts.clone(),
        };
        let root = backend.into_drawing_area();
        paint(&root).expect("the plot draws");
        root.present().expect("the plot is presented");
    }
    let picture = Picture {
        width: size.0,
        height: size.1,
        rgb,
        texts: texts.take(),
    };
    if let Some(dir) = std::env::var_os("ILC_PLOT_PIXELS_DIR") {
        picture.save(&std::path::Path::new(&dir).join(format!("{name}.ppm")));
    }
    picture
}

impl Picture {
    pub fn pixel(&self, x: u32, y: u32) -> RGBColor {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        RGBColor(self.rgb[i], self.rgb[i + 1], self.rgb[i + 2])
    }

    /// Pixel (x, y) is `color`, or `color` blended at least half into white: the bitmap
    /// backend draws sloped lines anti-aliased, two pixels a column in shares of the colour.
    pub fn is(&self, x: u32, y: u32, color: RGBColor) -> bool {
        let p = self.pixel(x, y);
        let (p, c) = ([p.0, p.1, p.2], [color.0, color.1, color.2]);
        let strongest = (0..3)
            .max_by_key(|&i| 255 - c[i] as i32)
            .expect("three channels");
        let room = 255.0 - c[strongest] as f64;
        if room < 1.0 {
            return p == c;
        }
        let share = (255.0 - p[strongest] as f64) / room;
        (0.5..=1.0 + 1e-9).contains(&share)
            && (0..3).all(|i| {
                let expect = 255.0 - share * (255.0 - c[i] as f64);
                (p[i] as f64 - expect).abs() <= 12.0
            })
    }

    /// The rows of column `x` that are `color` (see [`Picture::is`]).
    pub fn rows_of(&self, x: u32, color: RGBColor) -> Vec<u32> {
        (0..self.height).filter(|&y| self.is(x, y, color)).collect()
    }

    /// How many pixels of row `y` are `color`.
    pub fn count_in_row(&self, y: u32, color: RGBColor) -> usize {
        (0..self.width).filter(|&x| self.is(x, y, color)).count()
    }

    /// Which of `colors` occur in column `x`.
    pub fn colors_in_column(&self, x: u32, colors: &[RGBColor]) -> Vec<RGBColor> {
        colors
            .iter()
            .copied()
            .filter(|&c| (0..self.height).any(|y| self.is(x, y, c)))
            .collect()
    }

    /// The rows where `color` covers at least `share` of the width, neighbouring rows (a
    /// line two or three pixels thick) taken as one: (first row, last row) of each.
    pub fn lines_across(&self, color: RGBColor, share: f64) -> Vec<(u32, u32)> {
        let mut lines: Vec<(u32, u32)> = Vec::new();
        for y in 0..self.height {
            if (self.count_in_row(y, color) as f64) < share * self.width as f64 {
                continue;
            }
            match lines.last_mut() {
                Some(line) if line.1 + 1 == y => line.1 = y,
                _ => lines.push((y, y)),
            }
        }
        lines
    }

    /// The rows of `rows` where the grid colour runs along at least half of the columns
    /// `columns`: the charts draw a grid line at each labelled tick only.
    pub fn grid_rows(
        &self,
        columns: std::ops::Range<u32>,
        rows: std::ops::RangeInclusive<u32>,
    ) -> Vec<u32> {
        let grid = RGBColor(225, 225, 225);
        let half = (columns.end - columns.start) as usize / 2;
        rows.filter(|&y| {
            columns
                .clone()
                .filter(|&x| self.pixel(x, y) == grid)
                .count()
                >= half
        })
        .collect()
    }

    /// The y axis lines: columns with a vertical run of black at least `len` tall, as
    /// (x, first row, last row) of each run.
    pub fn vertical_black_runs(&self, len: u32) -> Vec<(u32, u32, u32)> {
        let mut runs = Vec::new();
        for x in 0..self.width {
            let mut start = None;
            for y in 0..=self.height {
                let black = y < self.height && self.pixel(x, y) == BLACK;
                match (black, start) {
                    (true, None) => start = Some(y),
                    (false, Some(s)) => {
                        if y - s >= len {
                            runs.push((x, s, y - 1));
                        }
                        start = None;
                    }
                    _ => {}
                }
            }
        }
        runs
    }

    /// The labels drawn within `dy` rows of `y`, left of column `x`.
    pub fn labels_at(&self, x: i32, y: u32, dy: i32) -> Vec<&Label> {
        self.texts
            .iter()
            .filter(|t| t.x < x && (t.y - y as i32).abs() <= dy)
            .collect()
    }

    /// As binary PPM (netpbm P6): a header and the pixels. A PNG encoder crate would ask
    /// crc32fast for its default features and so rebuild zenoh between cargo commands.
    fn save(&self, path: &std::path::Path) {
        let mut bytes = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        bytes.extend_from_slice(&self.rgb);
        std::fs::write(path, bytes).expect("the picture directory is writable");
    }
}
