//! A signed bar on one row: zero in the middle, negative to the left, positive to the right,
//! with tick marks (nominal torque, tau_max) and a marker for a second value (measured).
//! ratatui's Gauge and BarChart take unsigned values only.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::widgets::Widget;

#[derive(Debug, Clone)]
pub struct SignedGauge<'a> {
    /// The bar (predicted).
    pub value: f64,
    /// A marker (measured), drawn over the bar.
    pub marker: Option<f64>,
    /// Full scale: the bar's ends are at -range and +range.
    pub range: f64,
    /// Tick marks at +/- each value, with their symbol.
    pub ticks: &'a [(f64, char)],
    pub bar_style: Style,
    pub over_style: Style,
    pub marker_style: Style,
    pub tick_style: Style,
}

impl SignedGauge<'_> {
    /// Column (0..width) of a value; None if not finite. Values beyond the range clamp.
    fn column(v: f64, range: f64, width: u16) -> Option<u16> {
        if !(v.is_finite() && range.is_finite() && range > 0.0) || width == 0 {
            return None;
        }
        // Both halves as long as the shorter one, so zero sits exactly on the centre column.
        let centre = (width - 1) / 2;
        let half = f64::from(centre);
        let c = f64::from(centre) + ((v / range).clamp(-1.0, 1.0) * half).round();
        Some(c.clamp(0.0, f64::from(width - 1)) as u16)
    }
}

impl Widget for SignedGauge<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        let area = area.intersection(buf.area);
        if area.width < 3 || area.height == 0 {
            return;
        }
        let w = area.width;
        let y = area.y;
        let centre = (w - 1) / 2;
        for x in 0..w {
            buf[(area.x + x, y)]
                .set_symbol("·")
                .set_style(self.tick_style);
        }
        for &(t, sym) in self.ticks {
            for v in [-t, t] {
                if let Some(c) = Self::column(v, self.range, w) {
                    let mut s = [0u8; 4];
                    buf[(area.x + c, y)]
                        .set_symbol(sym.encode_utf8(&mut s))
                        .set_style(self.tick_style);
                }
            }
        }
        if let Some(c) = Self::column(self.value, self.range, w) {
            let (a, b) = if c < centre { (c, centre) } else { (centre, c) };
            let beyond = self.value.abs() > self.range;
            for x in a..=b {
                let sym = if beyond && x == c {
                    if c < centre { "◀" } else { "▶" }
                } else {
                    "█"
                };
                let style = if beyond {
                    self.over_style
                } else {
                    self.bar_style
                };
                buf[(area.x + x, y)].set_symbol(sym).set_style(style);
            }
        }
        buf[(area.x + centre, y)].set_symbol("│");
        if !self.value.is_finite() {
            // Not a number: say so beside zero rather than draw a guess.
            buf[(area.x + centre + 1, y)]
                .set_symbol("?")
                .set_style(self.over_style);
        }
        if let Some(c) = self.marker.and_then(|m| Self::column(m, self.range, w)) {
            buf[(area.x + c, y)]
                .set_symbol("◆")
                .set_style(self.marker_style);
        }
    }
}
