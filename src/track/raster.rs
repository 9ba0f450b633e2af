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
    /// A shape that covers nothing (array filler).
    pub const EMPTY: Shape = Shape {
        a: Vec2::ZERO,
        b: Vec2::ZERO,
        r: -1.0,
        class: 0,
    };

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

    /// The x interval (pixels) where the row at height `y` crosses the
    /// shape. A capsule is convex, so the union of its two end discs' and
    /// its middle strip's intervals is one interval.
    pub fn row_span(&self, y: f32) -> Option<(f32, f32)> {
        if self.r < 0.0 {
            return None;
        }
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        let r2 = self.r * self.r;
        for c in [self.a, self.b] {
            let dy = y - c.y;
            let w2 = r2 - dy * dy;
            if w2 >= 0.0 {
                let w = w2.sqrt();
                lo = lo.min(c.x - w);
                hi = hi.max(c.x + w);
            }
        }
        if let Some((l, h)) = strip_span(self.a, self.b, self.r, y) {
            lo = lo.min(l);
            hi = hi.max(h);
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// The x interval of the row `y` inside the rectangle of points whose
/// projection on segment a–b falls inside it and whose distance from its
/// line is at most `r`.
fn strip_span(a: Vec2, b: Vec2, r: f32, y: f32) -> Option<(f32, f32)> {
    let d = b - a;
    let len2 = d.length_squared();
    if len2 <= 1e-9 {
        return None;
    }
    let len = len2.sqrt();
    let dy = y - a.y;
    let mut lo = f32::NEG_INFINITY;
    let mut hi = f32::INFINITY;
    // 0 <= ((x - a.x) d.x + dy d.y) <= len², linear in x.
    let mut within = |k: f32, c: f32, min: f32, max: f32| -> bool {
        // min <= k x' + c <= max with x' = x - a.x.
        if k.abs() <= 1e-9 {
            return c >= min && c <= max;
        }
        let (u, v) = ((min - c) / k, (max - c) / k);
        lo = lo.max(u.min(v) + a.x);
        hi = hi.min(u.max(v) + a.x);
        true
    };
    // Perpendicular: |x' d.y - dy d.x| <= r len.
    let along = within(d.x, dy * d.y, 0.0, len2);
    let across = within(d.y, -dy * d.x, -r * len, r * len);
    (along && across && lo <= hi).then_some((lo, hi))
}

/// The grid columns `[lo, hi)` (clipped to `[0, width)`) whose sample
/// centres `(x + 0.5) f` lie inside `[xl, xr]` pixels.
fn sample_range(xl: f32, xr: f32, f: f32, width: i32) -> (i32, i32) {
    let lo = (xl / f - 0.5).ceil().max(0.0);
    let hi = ((xr / f - 0.5).floor() + 1.0).min(width as f32);
    if lo >= hi {
        (0, 0)
    } else {
        (lo as i32, hi as i32)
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
    /// Per sample: the frontmost static part's index + 1 (0: none).
    front: Vec<u8>,
    /// Per sample: `evidence * CLASS_COUNT + the static class there`.
    code: Vec<u8>,
    /// Per drawn class and code: the mismatch change (in the cost table's
    /// units) of drawing the class over the static class.
    delta: [[i32; CLASS_COUNT * EVIDENCE_COUNT]; CLASS_COUNT],
    /// One row of moving-part indices + 1 (scratch).
    row: Vec<u8>,
}

impl Layer {
    /// Draws the parts with `moving[i] == false` over the samples of
    /// `grid` (one per `f`² pixels) inside `bbox` (pixels). `shapes` are in
    /// drawing order (back to front); `cost[model][evidence]` is the
    /// mismatch table.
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
        let n = (self.w * self.h) as usize;
        self.front.clear();
        self.front.resize(n, 0);
        self.code.clear();
        self.code.resize(n, 0);
        self.row.clear();
        self.row.resize(self.w as usize, 0);
        for (m, row) in self.delta.iter_mut().enumerate() {
            for (k, d) in row.iter_mut().enumerate() {
                let (e, s) = (k / CLASS_COUNT, k % CLASS_COUNT);
                *d = cost[m][e] - cost[s][e];
            }
        }
        if n == 0 {
            return;
        }
        for (i, s) in shapes.iter().enumerate() {
            if moving.get(i).copied().unwrap_or(false) {
                continue;
            }
            self.for_each_span(s, |layer, gy, lo, hi| {
                let base = ((gy - layer.y0) * layer.w) as usize;
                layer.front[base + lo..base + hi].fill(i as u8 + 1);
            });
        }
        for gy in 0..self.h {
            let src = ((gy + y0) * gw + x0) as usize;
            let dst = (gy * self.w) as usize;
            let evidence = &grid.data[src..src + self.w as usize];
            for (x, e) in evidence.iter().enumerate() {
                let front = self.front[dst + x] as usize;
                let class = if front == 0 {
                    0
                } else {
                    (shapes[front - 1].class as usize).min(CLASS_COUNT - 1)
                };
                let e = (*e as usize).min(EVIDENCE_COUNT - 1);
                self.code[dst + x] = (e * CLASS_COUNT + class) as u8;
            }
        }
    }

    /// Calls `paint(self, row, lo, hi)` for each grid row of the layer
    /// that `s` crosses, with the crossed columns `[lo, hi)` relative to
    /// the layer's box.
    fn for_each_span(&mut self, s: &Shape, mut paint: impl FnMut(&mut Self, i32, usize, usize)) {
        let f = self.f;
        let [_, by0, _, by1] = s.bbox();
        let (r0, r1) = sample_range(by0, by1, f, self.y0 + self.h);
        for gy in r0.max(self.y0)..r1 {
            let Some((xl, xr)) = s.row_span((gy as f32 + 0.5) * f) else {
                continue;
            };
            let (c0, c1) = sample_range(xl, xr, f, self.x0 + self.w);
            let (c0, c1) = (c0.max(self.x0), c1);
            if c0 < c1 {
                paint(self, gy, (c0 - self.x0) as usize, (c1 - self.x0) as usize);
            }
        }
    }

    /// The mismatch change (cost-table units) of drawing the parts with
    /// `moving[i] == true` of `shapes` over the static layer, on the
    /// layer's samples.
    pub fn moved_cost(&mut self, shapes: &[Shape], moving: &[bool]) -> i32 {
        let f = self.f;
        let mut bbox = [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ];
        for (s, _) in shapes.iter().zip(moving).filter(|(_, m)| **m) {
            let b = s.bbox();
            bbox = [
                bbox[0].min(b[0]),
                bbox[1].min(b[1]),
                bbox[2].max(b[2]),
                bbox[3].max(b[3]),
            ];
        }
        let (r0, r1) = sample_range(bbox[1], bbox[3], f, self.y0 + self.h);
        let mut spans = [(0usize, 0usize, 0u8); 32];
        let mut total = 0;
        for gy in r0.max(self.y0)..r1 {
            let yc = (gy as f32 + 0.5) * f;
            let mut n = 0;
            let (mut lo, mut hi) = (usize::MAX, 0);
            for (i, s) in shapes.iter().enumerate() {
                if !moving.get(i).copied().unwrap_or(false) || n == spans.len() {
                    continue;
                }
                let Some((xl, xr)) = s.row_span(yc) else {
                    continue;
                };
                let (c0, c1) = sample_range(xl, xr, f, self.x0 + self.w);
                let c0 = c0.max(self.x0);
                if c0 < c1 {
                    let (c0, c1) = ((c0 - self.x0) as usize, (c1 - self.x0) as usize);
                    spans[n] = (c0, c1, i as u8 + 1);
                    n += 1;
                    lo = lo.min(c0);
                    hi = hi.max(c1);
                }
            }
            if n == 0 {
                continue;
            }
            let base = ((gy - self.y0) * self.w) as usize;
            let front = &self.front[base..base + self.w as usize];
            let code = &self.code[base..base + self.w as usize];
            if n == 1 {
                // One part on this row: no painting needed.
                let (c0, c1, o) = spans[0];
                let delta = &self.delta[(shapes[o as usize - 1].class as usize).min(4)];
                for x in c0..c1 {
                    if o > front[x] {
                        total += delta[code[x] as usize];
                    }
                }
                continue;
            }
            let row = &mut self.row[lo..hi];
            row.fill(0);
            // Back to front: the frontmost moving part stays.
            for &(c0, c1, o) in &spans[..n] {
                row[c0 - lo..c1 - lo].fill(o);
            }
            for (x, &o) in row.iter().enumerate() {
                let x = x + lo;
                if o > front[x] {
                    let class = (shapes[o as usize - 1].class as usize).min(CLASS_COUNT - 1);
                    total += self.delta[class][code[x] as usize];
                }
            }
        }
        total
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
                let (lo, hi) = s
                    .row_span(yc)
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
