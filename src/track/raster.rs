//! Span rasterisation of the fit tracker's capsule model on a grid of
//! label samples, and the search layer that makes one model evaluation
//! cost only the moving parts' own samples.
//!
//! A pattern search moves a few parts (one limb, or the torso) while the
//! rest of the model stays put. [`Layer::build`] draws the parts that stay
//! put once, over the box the search can reach: per sample, the frontmost
//! of them and the mismatch change that drawing each class there would
//! make. [`Layer::moved_cost`] then draws only the moving parts, row span
//! by row span, and sums those changes where a moving part is in front of
//! the static one. Between two candidates of one search it differs by
//! exactly the difference of their full mismatch counts (on the samples
//! inside the layer's box).

use glam::Vec2;

use crate::image::ImageGray8;

/// Model classes (background, skin, upper, lower, shoes).
pub(super) const CLASS_COUNT: usize = 5;
/// Evidence codes (the model classes and "person, unknown colour").
pub(super) const EVIDENCE_COUNT: usize = 6;

/// One model part: a capsule from `a` to `b` of radius `r` (a disc when
/// `a == b`), drawn in `class`. Pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Shape {
    pub a: Vec2,
    pub b: Vec2,
    pub r: f32,
    pub class: u8,
}

impl Shape {
    pub fn contains(&self, q: Vec2) -> bool {
        // Cheap rejection by the box before the segment distance.
        if q.x < self.a.x.min(self.b.x) - self.r
            || q.x > self.a.x.max(self.b.x) + self.r
            || q.y < self.a.y.min(self.b.y) - self.r
            || q.y > self.a.y.max(self.b.y) + self.r
        {
            return false;
        }
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        let t = if len2 > 1e-9 {
            ((q - self.a).dot(ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (self.a + ab * t).distance_squared(q) <= self.r * self.r
    }

    /// `[x0, y0, x1, y1]`, pixels.
    pub fn bbox(&self) -> [f32; 4] {
        [
            self.a.x.min(self.b.x) - self.r,
            self.a.y.min(self.b.y) - self.r,
            self.a.x.max(self.b.x) + self.r,
            self.a.y.max(self.b.y) + self.r,
        ]
    }
}

/// The grid columns `[lo, hi)` (clipped to `[0, width)`) whose sample
/// centres `(x + 0.5) f` lie inside `[xl, xr]` pixels.
fn sample_range(xl: f32, xr: f32, f: f32, width: i32) -> (i32, i32) {
    grid_range(xl / f, xr / f, width)
}

/// The same for `[xl, xr]` in grid units (sample centres at `x + 0.5`).
fn grid_range(xl: f32, xr: f32, width: i32) -> (i32, i32) {
    grid_range_from(xl, xr, 0, width)
}

/// The same clipped to `[start, width)` (`0 <= start`): `ceil` commutes
/// with the whole lower bound, so the clip is the clamp's.
fn grid_range_from(xl: f32, xr: f32, start: i32, width: i32) -> (i32, i32) {
    let lo = ceil_clamped_from(xl - 0.5, start, width);
    let hi = floor_clamped(xr - 0.5, width) + 1;
    let hi = hi.min(width);
    if lo >= hi {
        (0, 0)
    } else {
        (lo, hi)
    }
}

/// `ceil(v)` clamped to `[min_value, max]`, `min_value` for NaN (without
/// a libm call: the default x86-64 target has no rounding instruction,
/// and this runs per span; without branches: the clamps are plain
/// comparisons).
fn ceil_clamped_from(v: f32, min_value: i32, max_value: i32) -> i32 {
    let v = min(max(v, min_value as f32), max_value as f32);
    let i = v as i32;
    i + i32::from((i as f32) < v)
}

/// `floor(v)` clamped to `[-1, max]`, -1 for NaN.
fn floor_clamped(v: f32, max_value: i32) -> i32 {
    if v.is_nan() || v < 0.0 {
        return -1;
    }
    min(v, max_value as f32) as i32
}

/// Entries of a group's table by code (evidence × CLASS_COUNT + static
/// class): a power of two, so that a masked code indexes it without a
/// bounds check.
const CODE_SLOTS: usize = 32;
const _: () = assert!(EVIDENCE_COUNT * CLASS_COUNT <= CODE_SLOTS);
/// Columns a row's filled range grows by beyond what a candidate needs.
const ROW_SLACK: usize = 8;
/// Most moving parts a layer handles (the model has 22 parts).
const MAX_MOVING: usize = 32;

/// A shape prepared for row after row of spans: its discs and the bounds
/// of its middle strip as lines `x = x0 + slope (y - a.y)`.
#[derive(Debug, Clone, Copy)]
struct RowShape {
    a: Vec2,
    b: Vec2,
    r2: f32,
    /// Rows (pixels) the shape spans.
    y_range: (f32, f32),
    /// Rows (pixels) where the strip exists.
    strip_y: (f32, f32),
    /// (x at `a.y`, slope) of the strip's two lower and two upper bounds.
    lo: [(f32, f32); 2],
    hi: [(f32, f32); 2],
    /// `a == b`.
    disc: bool,
}

impl RowShape {
    /// `s` in units of `1 / scale` pixels (grid samples).
    fn new(s: &Shape, scale: f32) -> RowShape {
        let s = &Shape {
            a: s.a * scale,
            b: s.b * scale,
            r: s.r * scale,
            class: s.class,
        };
        let d = s.b - s.a;
        let len2 = d.length_squared();
        let mut out = RowShape {
            a: s.a,
            b: s.b,
            r2: if s.r < 0.0 { -1.0 } else { s.r * s.r },
            y_range: if s.r < 0.0 {
                (f32::INFINITY, f32::NEG_INFINITY)
            } else {
                let [_, y0, _, y1] = s.bbox();
                (y0, y1)
            },
            strip_y: (f32::INFINITY, f32::NEG_INFINITY),
            lo: [(f32::NEG_INFINITY, 0.0); 2],
            hi: [(f32::INFINITY, 0.0); 2],
            disc: s.a == s.b,
        };
        if len2 <= 1e-9 || s.r < 0.0 {
            return out;
        }
        let rl = s.r * len2.sqrt();
        let mut y_range = (f32::NEG_INFINITY, f32::INFINITY);
        // min <= k x' + m dy <= max, x' = x - a.x, dy = y - a.y.
        let mut bound = |i: usize, k: f32, m: f32, min: f32, max: f32| {
            if k.abs() <= 1e-9 {
                // No x in it: a condition on the row alone (m != 0 here,
                // or the other bound is the one in x).
                if m.abs() <= 1e-9 {
                    if !(min <= 0.0 && 0.0 <= max) {
                        y_range = (f32::INFINITY, f32::NEG_INFINITY);
                    }
                    return;
                }
                let (u, v) = (min / m, max / m);
                y_range.0 = y_range.0.max(u.min(v) + s.a.y);
                y_range.1 = y_range.1.min(u.max(v) + s.a.y);
                return;
            }
            let slope = -m / k;
            let (u, v) = (min / k + s.a.x, max / k + s.a.x);
            out.lo[i] = (u.min(v), slope);
            out.hi[i] = (u.max(v), slope);
        };
        // Projection on the segment within it: 0 <= x' d.x + dy d.y <= len².
        bound(0, d.x, d.y, 0.0, len2);
        // Distance from the line: |x' d.y - dy d.x| <= r len.
        bound(1, d.y, -d.x, -rl, rl);
        out.strip_y = y_range;
        out
    }

    /// The x interval (pixels) of the row at height `y`.
    ///
    /// Measured dead end (callgrind, fit tracker on the Bandai dance): four
    /// shapes' spans at once in glam `Vec4` lanes (bit-identical spans)
    /// ran 22 % more instructions than this, one shape at a time: selects
    /// cost three SSE2 instructions each, and the square roots stay
    /// scalar without unsafe code.
    fn span(&self, y: f32) -> Option<(f32, f32)> {
        if !(y >= self.y_range.0 && y <= self.y_range.1) {
            return None;
        }
        // Plain comparisons: no NaN can reach here, and `f32::min` pays
        // for handling it on every row.
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        // A disc's two ends are one: its chord once.
        let ends = if self.disc { 1 } else { 2 };
        for c in [self.a, self.b].into_iter().take(ends) {
            let dy = y - c.y;
            let w2 = self.r2 - dy * dy;
            if w2 >= 0.0 {
                let w = w2.sqrt();
                lo = min(lo, c.x - w);
                hi = max(hi, c.x + w);
            }
        }
        if y >= self.strip_y.0 && y <= self.strip_y.1 {
            let dy = y - self.a.y;
            // A zero slope adds a zero (`x0` may be infinite, `dy` is not).
            let at = |(x0, slope): (f32, f32)| x0 + slope * dy;
            let l = max(at(self.lo[0]), at(self.lo[1]));
            let h = min(at(self.hi[0]), at(self.hi[1]));
            if l <= h {
                lo = min(lo, l);
                hi = max(hi, h);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The static part of the model over a box of grid samples (see the
/// module's doc).
#[derive(Debug, Default)]
pub(super) struct Layer {
    /// The box, grid samples: `[x0, x0 + w) × [y0, y0 + h)`.
    x0: i32,
    y0: i32,
    w: i32,
    h: i32,
    /// Pixels per grid sample.
    f: f32,
    /// Per moving part (by model index): its group, or `u8::MAX`.
    group_of: Vec<u8>,
    /// Per group: (its class, the index of the first static part in front
    /// of it). Parts of one class with the same static parts in front of
    /// them share a group.
    groups: Vec<(usize, usize)>,
    /// The static parts: index, class, shape.
    statics: Vec<(u8, usize, RowShape)>,
    /// The grid's evidence codes over the box.
    evidence: Vec<u8>,
    /// Per row, the columns `[lo, hi)` of `change` filled so far (filled
    /// when a candidate first reaches them: most searches stay near their
    /// start, far from the box's worst-case edges).
    row_ready: Vec<(usize, usize)>,
    /// Per group and row: prefix sums (cost-table units, `w + 1` entries a
    /// row, valid over the row's filled range `[lo, hi]`) of the mismatch
    /// change where a part of the group is the frontmost moving part: a
    /// span's sum is then two reads, however wide the span.
    change: Vec<i32>,
    /// Per drawn class and (evidence, static class): the mismatch change.
    delta: [[i16; CLASS_COUNT]; EVIDENCE_COUNT * CLASS_COUNT],
    /// One row: the frontmost static part's index + 1, 0 for none (scratch).
    front: Vec<u8>,
    /// One row: evidence × CLASS_COUNT + the frontmost static class, the
    /// row of `delta` (scratch).
    codes: Vec<u8>,
    /// The moving parts' row shapes, front to back, and their model
    /// indices (scratch).
    moving_rows: Vec<(RowShape, u8)>,
}

impl Layer {
    /// Prepares drawing the parts with `moving[i] == false` over the
    /// samples of `grid` (one per `f`² pixels) inside `bbox` (pixels).
    /// `shapes` are in drawing order (back to front); `cost[model][evidence]`
    /// is the mismatch table.
    pub fn build(
        &mut self,
        grid: &ImageGray8,
        f: f32,
        bbox: [f32; 4],
        shapes: &[Shape],
        moving: &[bool],
        cost: &[[i32; EVIDENCE_COUNT]; CLASS_COUNT],
    ) {
        let (gw, gh) = (grid.width as i32, grid.height as i32);
        let (x0, x1) = sample_range(bbox[0], bbox[2], f, gw);
        let (y0, y1) = sample_range(bbox[1], bbox[3], f, gh);
        self.x0 = x0;
        self.y0 = y0;
        self.w = x1 - x0;
        self.h = y1 - y0;
        self.f = f;
        let is_moving = |i: usize| moving.get(i).copied().unwrap_or(false);
        let class_of = |i: usize| (shapes[i].class as usize).min(CLASS_COUNT - 1);
        self.groups.clear();
        self.group_of.clear();
        self.group_of.resize(shapes.len(), u8::MAX);
        for i in (0..shapes.len()).filter(|i| is_moving(*i)).take(MAX_MOVING) {
            let next_static = (i..shapes.len())
                .find(|k| !is_moving(*k))
                .unwrap_or(shapes.len());
            let key = (class_of(i), next_static);
            let groups = &mut self.groups;
            let g = groups.iter().position(|k| *k == key).unwrap_or_else(|| {
                groups.push(key);
                groups.len() - 1
            });
            self.group_of[i] = g as u8;
        }
        self.statics.clear();
        // A static part wholly outside the box covers none of its samples
        // (kept when in doubt: half a sample of margin).
        let outside = |s: &Shape| {
            let [bx0, by0, bx1, by1] = s.bbox().map(|v| v / f);
            !(bx1 >= (x0 as f32 - 0.5)
                && bx0 <= (x1 as f32 + 0.5)
                && by1 >= (y0 as f32 - 0.5)
                && by0 <= (y1 as f32 + 0.5))
        };
        for (i, s) in shapes.iter().enumerate().take(u8::MAX as usize) {
            if !is_moving(i) && !outside(s) {
                self.statics
                    .push((i as u8, class_of(i), RowShape::new(s, 1.0 / f)));
            }
        }
        for (k, row) in self.delta.iter_mut().enumerate() {
            let (e, s) = (k / CLASS_COUNT, k % CLASS_COUNT);
            for (m, d) in row.iter_mut().enumerate() {
                *d = (cost[m][e] - cost[s][e]) as i16;
            }
        }
        self.evidence.clear();
        for gy in y0..y1 {
            let src = (gy * gw + x0) as usize;
            self.evidence
                .extend_from_slice(&grid.data[src..src + self.w as usize]);
        }
        // Clamped in one pass over the box: the rows are short, and a
        // clamp per row ran mostly in its unvectorised tail.
        for e in &mut self.evidence {
            *e = (*e).min(EVIDENCE_COUNT as u8 - 1);
        }
        self.row_ready.clear();
        self.row_ready.resize(self.h.max(0) as usize, (0, 0));
        // Only grown: entries are written before they are read (see
        // `row_ready`), and clearing a torso layer's worth on every build
        // cost more than the searches' own reads.
        let change_len = self.h.max(0) as usize * self.stride() * self.groups.len();
        if self.change.len() < change_len {
            self.change.resize(change_len, 0);
        }
        self.front.resize(self.w.max(0) as usize, 0);
    }

    /// Entries per row of `change`.
    fn stride(&self) -> usize {
        self.w.max(0) as usize + 1
    }

    /// Measured dead end: filling each group's rows on their own (a row
    /// is mostly reached by one or two groups) ran 1 % more instructions,
    /// the codes of a row being computed once per group.
    ///
    /// Grows the filled columns of row `gy` (grid coordinates, inside the
    /// box) of `change` from `ready` to `[lo, hi)` (relative to the box,
    /// containing `ready` unless it is empty). Only the new columns are
    /// computed: the prefix sums are read as differences within a row, so
    /// the columns added on the left count down from the old first entry
    /// and those on the right count on from the old last one (integers:
    /// the differences are exactly those of a fill from scratch).
    fn prepare_row(&mut self, gy: i32, ready: (usize, usize), lo: usize, hi: usize) {
        let stride = self.stride();
        let n = self.h.max(0) as usize * stride;
        let prefix_row = (gy - self.y0) as usize * stride;
        if ready.0 >= ready.1 {
            self.row_codes(gy, lo, hi);
            for g in 0..self.groups.len() {
                let start = g * n + prefix_row;
                self.change[start + lo] = 0;
                self.accumulate_right(g, start, lo);
            }
            return;
        }
        if lo < ready.0 {
            self.row_codes(gy, lo, ready.0);
            for g in 0..self.groups.len() {
                self.accumulate_left(g, g * n + prefix_row, lo);
            }
        }
        if hi > ready.1 {
            self.row_codes(gy, ready.1, hi);
            for g in 0..self.groups.len() {
                self.accumulate_right(g, g * n + prefix_row, ready.1);
            }
        }
    }

    /// Per sample of columns `[lo, hi)` (relative to the box) of row `gy`:
    /// the row of `delta` (evidence and frontmost static class) into
    /// `codes`, and the frontmost static part into `front`.
    fn row_codes(&mut self, gy: i32, lo: usize, hi: usize) {
        let yc = gy as f32 + 0.5;
        let (xa, xb) = (self.x0 + lo as i32, self.x0 + hi as i32);
        self.front[lo..hi].fill(0);
        // Classes are below CLASS_COUNT: a byte each keeps the table small
        // to clear (it is cleared per row).
        let mut front_class = [0u8; 256];
        for (i, class, rows) in &self.statics {
            let Some((xl, xr)) = rows.span(yc) else {
                continue;
            };
            let (c0, c1) = grid_range(xl, xr, xb);
            let c0 = c0.max(xa);
            if c0 < c1 {
                self.front[(c0 - self.x0) as usize..(c1 - self.x0) as usize].fill(i + 1);
                front_class[*i as usize + 1] = *class as u8;
            }
        }
        let row = ((gy - self.y0) * self.w) as usize;
        let evidence = &self.evidence[row + lo..row + hi];
        // Per sample, the row of `delta` (evidence and static class): one
        // lookup per sample here instead of one per sample and group.
        self.codes.clear();
        self.codes.extend(
            evidence
                .iter()
                .zip(&self.front[lo..hi])
                .map(|(&e, &fr)| e * CLASS_COUNT as u8 + front_class[fr as usize]),
        );
    }

    /// Group `g`'s mismatch change per code, and the last static part
    /// index + 1 it is visible behind.
    fn group_table(&self, g: usize) -> ([i32; CODE_SLOTS], u8) {
        let (class, next_static) = self.groups[g];
        // Visible where the frontmost static part is behind the group.
        let behind = next_static.min(u8::MAX as usize) as u8;
        let by_code = std::array::from_fn(|k| self.delta.get(k).map_or(0, |row| row[class] as i32));
        (by_code, behind)
    }

    /// Prefix entries after column `from` (relative to the box) of group
    /// `g`'s row at `start` in `change`, on from the entry at `from`, over
    /// the columns of `codes`.
    fn accumulate_right(&mut self, g: usize, start: usize, from: usize) {
        let (by_code, behind) = self.group_table(g);
        let cols = self.codes.len();
        let out = &mut self.change[start + from..=start + from + cols];
        let mut acc = out[0];
        for ((o, &fr), &code) in out[1..]
            .iter_mut()
            .zip(&self.front[from..from + cols])
            .zip(&self.codes)
        {
            let d = by_code[code as usize & (CODE_SLOTS - 1)];
            acc += if fr <= behind { d } else { 0 };
            *o = acc;
        }
    }

    /// Prefix entries from column `from` (relative to the box) of group
    /// `g`'s row at `start` in `change`, back from the entry after the
    /// columns of `codes`.
    fn accumulate_left(&mut self, g: usize, start: usize, from: usize) {
        let (by_code, behind) = self.group_table(g);
        let cols = self.codes.len();
        let out = &mut self.change[start + from..=start + from + cols];
        let mut acc = out[cols];
        for ((o, &fr), &code) in out[..cols]
            .iter_mut()
            .zip(&self.front[from..from + cols])
            .zip(&self.codes)
            .rev()
        {
            let d = by_code[code as usize & (CODE_SLOTS - 1)];
            acc -= if fr <= behind { d } else { 0 };
            *o = acc;
        }
    }

    /// The mismatch change (cost-table units) of drawing the parts with
    /// `moving[i] == true` of `shapes` over the static layer, on the
    /// layer's samples (`moving` as given to [`Self::build`]).
    ///
    /// Measured dead ends (callgrind, fit tracker on the demo motion, same
    /// output): the spans part by part over all its rows into per-row
    /// lists, then the rows (fewer branches from one part to the next),
    /// ran 12 % more instructions here; reusing the spans of a part whose
    /// shape did not change since the last candidate (a limb end's upper
    /// bone) ran 31 % more: it rarely stays put, and the stores cost.
    pub fn moved_cost(&mut self, shapes: &[Shape], moving: &[bool]) -> i32 {
        let f = self.f;
        let stride = self.stride();
        let n = self.h.max(0) as usize * stride;
        let scale = 1.0 / f;
        self.moving_rows.clear();
        let mut bbox = [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ];
        // Front to back.
        for (i, s) in shapes.iter().enumerate().rev() {
            if !moving.get(i).copied().unwrap_or(false)
                || self.group_of.get(i).is_none_or(|g| *g == u8::MAX)
            {
                continue;
            }
            if self.moving_rows.len() == MAX_MOVING {
                continue;
            }
            self.moving_rows.push((RowShape::new(s, scale), i as u8));
            let b = s.bbox();
            bbox = [
                bbox[0].min(b[0]),
                bbox[1].min(b[1]),
                bbox[2].max(b[2]),
                bbox[3].max(b[3]),
            ];
        }
        let (r0, r1) = sample_range(bbox[1], bbox[3], f, self.y0 + self.h);
        let x_end = self.x0 + self.w;
        let mut total = 0i32;
        let mut covered = Covered::default();
        // The moving parts' spans of one row, front to back (at most one
        // per moving row shape).
        let mut spans = [(0usize, 0usize, 0u8); MAX_MOVING];
        for gy in r0.max(self.y0)..r1 {
            let yc = gy as f32 + 0.5;
            let mut n_spans = 0;
            let (mut lo, mut hi) = (usize::MAX, 0);
            for &(ref r, i) in &self.moving_rows {
                let Some((xl, xr)) = r.span(yc) else {
                    continue;
                };
                let (c0, c1) = grid_range_from(xl, xr, self.x0, x_end);
                if c0 < c1 {
                    let (c0, c1) = ((c0 - self.x0) as usize, (c1 - self.x0) as usize);
                    spans[n_spans] = (c0, c1, i);
                    n_spans += 1;
                    lo = lo.min(c0);
                    hi = hi.max(c1);
                }
            }
            if lo >= hi {
                continue;
            }
            let ready = &mut self.row_ready[(gy - self.y0) as usize];
            if lo < ready.0 || hi > ready.1 {
                // Grown with some slack: the next candidates move a step.
                let w = self.w as usize;
                let (l, h) = if ready.0 >= ready.1 {
                    (lo.saturating_sub(ROW_SLACK), (hi + ROW_SLACK).min(w))
                } else {
                    (
                        lo.min(ready.0).saturating_sub(ROW_SLACK),
                        (hi.max(ready.1) + ROW_SLACK).min(w),
                    )
                };
                let old = *ready;
                *ready = (l, h);
                self.prepare_row(gy, old, l, h);
            }
            let base = (gy - self.y0) as usize * stride;
            let sum = |g: u8, c0: usize, c1: usize| -> i32 {
                let off = g as usize * n + base;
                self.change[off + c1] - self.change[off + c0]
            };
            // Each part claims the samples of its span that no part in
            // front of it claimed.
            if n_spans == 1 {
                // One part in the row: all of its span is new.
                let (c0, c1, i) = spans[0];
                total += sum(self.group_of[i as usize], c0, c1);
                continue;
            }
            covered.len = 0;
            for &(c0, c1, i) in &spans[..n_spans] {
                let g = self.group_of[i as usize];
                covered.claim(c0, c1, |u0, u1| total += sum(g, u0, u1));
            }
        }
        total
    }
}

/// The samples of one row claimed so far: sorted disjoint column
/// intervals `[u0, u1)`, in a fixed array (a row has at most one per
/// moving part, and a few in practice: no allocation or shifting call).
struct Covered {
    list: [(usize, usize); MAX_MOVING],
    len: usize,
}

impl Default for Covered {
    fn default() -> Covered {
        Covered {
            list: [(0, 0); MAX_MOVING],
            len: 0,
        }
    }
}

impl Covered {
    /// Calls `add(u0, u1)` for the parts of `[c0, c1)` not claimed yet
    /// (left to right), then claims all of it. Past `MAX_MOVING`
    /// intervals nothing more is claimed (a row never has that many).
    fn claim(&mut self, c0: usize, c1: usize, mut add: impl FnMut(usize, usize)) {
        let n = self.len;
        let list = &mut self.list;
        let mut k = 0;
        while k < n && list[k].1 < c0 {
            k += 1;
        }
        let first = k;
        let (mut lo, mut hi, mut start) = (c0, c1, c0);
        // The intervals touching or overlapping [c0, c1): their gaps are
        // new, and they merge with it.
        while k < n && list[k].0 <= c1 {
            let (u0, u1) = list[k];
            if u0 > start {
                add(start, u0);
            }
            start = start.max(u1);
            lo = lo.min(u0);
            hi = hi.max(u1);
            k += 1;
        }
        if start < c1 {
            add(start, c1);
        }
        let merged = k - first;
        if merged == 0 {
            if n == MAX_MOVING {
                return;
            }
            for m in (first..n).rev() {
                list[m + 1] = list[m];
            }
            list[first] = (lo, hi);
            self.len = n + 1;
        } else {
            list[first] = (lo, hi);
            for m in k..n {
                list[m - merged + 1] = list[m];
            }
            self.len = n - merged + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic label image with all evidence codes in patches.
    fn grid(w: u32, h: u32) -> ImageGray8 {
        let mut g = ImageGray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                g.set(x, y, (((x / 7) * 3 + (y / 5) * 5) % 6) as u8);
            }
        }
        g
    }

    const COST: [[i32; 6]; 5] = [
        [0, 10, 10, 10, 10, 10],
        [10, 0, 10, 10, 10, 5],
        [10, 10, 0, 10, 10, 5],
        [10, 10, 10, 0, 10, 5],
        [2, 10, 10, 10, 0, 5],
    ];

    /// The full mismatch of `shapes` on every sample, by point tests.
    fn full_cost(g: &ImageGray8, f: f32, shapes: &[Shape]) -> i32 {
        let mut total = 0;
        for y in 0..g.height {
            for x in 0..g.width {
                let q = Vec2::new((x as f32 + 0.5) * f, (y as f32 + 0.5) * f);
                let model = shapes
                    .iter()
                    .rev()
                    .find(|s| s.contains(q))
                    .map_or(0, |s| s.class as usize);
                total += COST[model][(g.get(x, y) as usize).min(5)];
            }
        }
        total
    }

    fn capsule(a: (f32, f32), b: (f32, f32), r: f32, class: u8) -> Shape {
        Shape {
            a: Vec2::new(a.0, a.1),
            b: Vec2::new(b.0, b.1),
            r,
            class,
        }
    }

    #[test]
    fn claims_are_the_new_samples_of_each_span() {
        let spans = [
            (10, 20),
            (30, 40),
            (15, 35),
            (5, 12),
            (40, 45),
            (0, 50),
            (60, 61),
            (55, 70),
        ];
        let mut covered = Covered::default();
        let mut seen = [false; 80];
        for (c0, c1) in spans {
            let mut got = Vec::new();
            covered.claim(c0, c1, |u0, u1| got.extend(u0..u1));
            let want: Vec<usize> = (c0..c1).filter(|c| !seen[*c]).collect();
            assert_eq!(got, want, "span {c0}..{c1}");
            seen[c0..c1].fill(true);
        }
        assert_eq!(covered.list[..covered.len], [(0, 50), (55, 70)]);
    }

    #[test]
    fn row_spans_agree_with_point_tests() {
        let shapes = [
            capsule((10.0, 10.0), (50.0, 30.0), 6.0, 1),
            capsule((30.0, 40.0), (30.0, 40.0), 9.5, 2),
            capsule((20.0, 60.0), (20.0, 20.0), 4.0, 3),
            capsule((5.0, 5.0), (45.0, 5.0), 3.0, 4),
        ];
        for s in &shapes {
            for y in 0..80 {
                let yc = y as f32 + 0.5;
                let inside: Vec<u32> = (0..80)
                    .filter(|x| s.contains(Vec2::new(*x as f32 + 0.5, yc)))
                    .collect();
                let (lo, hi) = RowShape::new(s, 1.0)
                    .span(yc)
                    .map_or((0, 0), |(l, h)| sample_range(l, h, 1.0, 80));
                let by_span: Vec<u32> = (lo as u32..hi as u32).collect();
                assert_eq!(inside, by_span, "{s:?} row {y}");
            }
        }
    }

    #[test]
    fn moved_cost_differences_equal_full_cost_differences() {
        let f = 2.0;
        let g = grid(60, 50);
        let mut shapes = vec![
            capsule((40.0, 20.0), (40.0, 70.0), 12.0, 2),
            capsule((40.0, 20.0), (70.0, 40.0), 5.0, 2),
            capsule((70.0, 40.0), (90.0, 30.0), 4.0, 1),
            capsule((40.0, 12.0), (40.0, 12.0), 8.0, 1),
            capsule((30.0, 70.0), (25.0, 95.0), 6.0, 3),
        ];
        // The arm (parts 1 and 2) moves; the torso, head and leg stay.
        let moving = [false, true, true, false, false];
        let mut layer = Layer::default();
        layer.build(&g, f, [0.0, 0.0, 120.0, 100.0], &shapes, &moving, &COST);
        let reference = (
            full_cost(&g, f, &shapes),
            layer.moved_cost(&shapes, &moving),
        );
        for (dx, dy) in [(5.0, -3.0), (-12.0, 8.0), (-30.0, 25.0), (3.5, 0.5)] {
            let mut moved = shapes.clone();
            moved[1].b += Vec2::new(dx, dy);
            moved[2].a += Vec2::new(dx, dy);
            moved[2].b += Vec2::new(dx, dy);
            let full = full_cost(&g, f, &moved) - reference.0;
            let by_layer = layer.moved_cost(&moved, &moving) - reference.1;
            assert_eq!(full, by_layer, "move ({dx}, {dy})");
        }
        // The torso (behind the arm, in front of nothing) moves.
        let moving = [true, false, false, false, false];
        layer.build(&g, f, [0.0, 0.0, 120.0, 100.0], &shapes, &moving, &COST);
        let reference = (
            full_cost(&g, f, &shapes),
            layer.moved_cost(&shapes, &moving),
        );
        shapes[0].a.x += 7.0;
        shapes[0].r = 9.0;
        let full = full_cost(&g, f, &shapes) - reference.0;
        assert_eq!(full, layer.moved_cost(&shapes, &moving) - reference.1);
    }
}
