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

    /// The rows of column `x` that are exactly `color`.
    pub fn rows_of(&self, x: u32, color: RGBColor) -> Vec<u32> {
        (0..self.height)
            .filter(|&y| self.pixel(x, y) == color)
            .collect()
    }

    /// How many pixels of row `y` are exactly `color`.
    pub fn count_in_row(&self, y: u32, color: RGBColor) -> usize {
        (0..self.width)
            .filter(|&x| self.pixel(x, y) == color)
            .count()
    }

    /// Which of `colors` occur in column `x`.
    pub fn colors_in_column(&self, x: u32, colors: &[RGBColor]) -> Vec<RGBColor> {
        colors
            .iter()
            .copied()
            .filter(|&c| (0..self.height).any(|y| self.pixel(x, y) == c))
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

    /// Tick marks left of the axis line at column `axis_x` between `rows`: rows where the
    /// pixels 2 to 4 left of it are black.
    pub fn ticks_left_of(&self, axis_x: u32, rows: std::ops::RangeInclusive<u32>) -> Vec<u32> {
        rows.filter(|&y| (2..=4).all(|d| self.pixel(axis_x - d, y) == BLACK))
            .collect()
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
