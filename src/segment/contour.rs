//! The contour function L(s) of the seed (its eq. 1) and its prominent local
//! maxima, plus the head top it is measured from (seed step 2c).
//!
//! Along the outer contour s, with g(s) the distance to the silhouette
//! centroid and p(s) the distance to the head top,
//! L(s) = sqrt(p(s)^2 + g(s)^2); its local maxima are the protruding parts
//! (hand and foot tips).

use glam::Vec2;

/// A local maximum of a circular sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Index into the sequence (the contour point).
    pub index: usize,
    /// The sequence's value there.
    pub value: f32,
    /// Topographic prominence: how far one must descend from the peak
    /// before climbing to a higher one (the whole range for the highest).
    pub prominence: f32,
}

/// Writes L(s) for every contour point into `out` (resized to the contour).
pub fn l_profile(contour: &[Vec2], centroid: Vec2, head_top: Vec2, out: &mut Vec<f32>) {
    out.clear();
    out.extend(contour.iter().map(|&q| {
        let g = q.distance_squared(centroid);
        let p = q.distance_squared(head_top);
        (g + p).sqrt()
    }));
}

/// Circular smoothing by two passes of a moving average of `2 * radius + 1`
/// samples (a triangle kernel), so that pixel-staircase wiggles of the
/// contour do not make maxima. `out` is resized to the input.
pub fn smooth_circular(values: &[f32], radius: usize, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(values);
    let n = values.len();
    if n == 0 || radius == 0 {
        return;
    }
    let mut tmp = vec![0.0f32; n];
    for _ in 0..2 {
        box_circular(out, radius, &mut tmp);
        out.copy_from_slice(&tmp);
    }
}

fn box_circular(values: &[f32], radius: usize, out: &mut [f32]) {
    let n = values.len();
    let window = 2 * radius + 1;
    // Running sum in f64: contours are a few thousand points of values up to
    // about 1000, so f32 would drift visibly over one pass.
    let mut sum: f64 = (0..window)
        .map(|k| values[(k + n * window - radius) % n] as f64)
        .sum();
    // The indices leaving and entering the window, stepped with a wrap
    // rather than taken modulo n at each sample (divisions dominated).
    let mut leaving = (n * window - radius) % n;
    let mut entering = (radius + 1) % n;
    for slot in out.iter_mut() {
        *slot = (sum / window as f64) as f32;
        sum += values[entering] as f64 - values[leaving] as f64;
        leaving = next_index(leaving, n);
        entering = next_index(entering, n);
    }
}

/// `i + 1` modulo `n`, for `i < n`.
#[inline]
fn next_index(i: usize, n: usize) -> usize {
    if i + 1 == n {
        0
    } else {
        i + 1
    }
}

/// The local maxima of the circular sequence `values` whose prominence is at
/// least `min_prominence`, in index order. A plateau counts once, at its
/// first index.
pub fn prominent_maxima(values: &[f32], min_prominence: f32) -> Vec<Peak> {
    let n = values.len();
    let mut peaks = Vec::new();
    if n < 3 {
        return peaks;
    }
    let global_min = values.iter().copied().fold(f32::INFINITY, f32::min);
    for i in 0..n {
        let v = values[i];
        let prev = values[if i == 0 { n - 1 } else { i - 1 }];
        let next = values[next_index(i, n)];
        if !(v > prev && v >= next) {
            continue;
        }
        let prominence = match (walk_min(values, i, true), walk_min(values, i, false)) {
            (Some(fwd), Some(back)) => v - fwd.max(back),
            // No higher point anywhere: the highest peak.
            _ => v - global_min,
        };
        if prominence >= min_prominence {
            peaks.push(Peak {
                index: i,
                value: v,
                prominence,
            });
        }
    }
    peaks
}

/// Walks from `start` (forward or backward, circularly) until a value higher
/// than `values[start]`; the lowest value met on the way, or `None` when the
/// walk came back round without meeting a higher one.
fn walk_min(values: &[f32], start: usize, forward: bool) -> Option<f32> {
    let v = values[start];
    let (before, after) = (&values[..start], &values[start + 1..]);
    // The circular walk as two plain slices (a modulo per step cost more
    // than the comparisons): the same values in the same order.
    let step = |lowest: f32, &x: &f32| {
        if x > v {
            Err(lowest)
        } else {
            Ok(lowest.min(x))
        }
    };
    let walk = if forward {
        after.iter().chain(before).try_fold(v, step)
    } else {
        before
            .iter()
            .rev()
            .chain(after.iter().rev())
            .try_fold(v, step)
    };
    walk.err()
}

/// The head top: of the contour points within `band_half_width_px` of the
/// line through `band_origin` along `axis_up`, the farthest along
/// `axis_up`. The band keeps raised hands beside the head from being taken
/// for it. A rounded raster head has a flat top a few pixels wide, where a
/// small tilt of `axis_up` would move the farthest point far sideways, so
/// the result is the mean of the band points within `flat_tolerance_px`
/// of the farthest. `None` when no contour point lies in the band.
pub fn head_top(
    contour: &[Vec2],
    band_origin: Vec2,
    axis_up: Vec2,
    band_half_width_px: f32,
    flat_tolerance_px: f32,
) -> Option<Vec2> {
    let across = Vec2::new(-axis_up.y, axis_up.x);
    let in_band = || {
        contour
            .iter()
            .copied()
            .filter(move |&q| (q - band_origin).dot(across).abs() <= band_half_width_px)
    };
    let height = |q: Vec2| (q - band_origin).dot(axis_up);
    let highest = in_band().map(height).fold(f32::NEG_INFINITY, f32::max);
    if !highest.is_finite() {
        return None;
    }
    let (sum, n) = in_band()
        .filter(|&q| height(q) >= highest - flat_tolerance_px)
        .fold((Vec2::ZERO, 0u32), |(s, n), q| (s + q, n + 1));
    (n > 0).then(|| sum / n as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5-pointed star polygon (outer radius `outer`, inner `inner`, one
    /// tip at the top), its straight edges sampled every pixel or so like a
    /// pixel contour. Returns the contour and the five tips.
    fn star(center: Vec2, outer: f32, inner: f32) -> (Vec<Vec2>, Vec<Vec2>) {
        let top = -std::f32::consts::FRAC_PI_2;
        let vertices: Vec<Vec2> = (0..10)
            .map(|k| {
                let t = top + k as f32 * std::f32::consts::PI / 5.0;
                let r = if k % 2 == 0 { outer } else { inner };
                center + r * Vec2::new(t.cos(), t.sin())
            })
            .collect();
        let mut contour = Vec::new();
        for k in 0..10 {
            let (a, b) = (vertices[k], vertices[(k + 1) % 10]);
            let steps = a.distance(b).ceil() as usize;
            contour.extend((0..steps).map(|i| a.lerp(b, i as f32 / steps as f32)));
        }
        let tips = vertices.into_iter().step_by(2).collect();
        (contour, tips)
    }

    #[test]
    fn l_is_distance_sum_in_quadrature() {
        let contour = [Vec2::new(3.0, 4.0), Vec2::ZERO];
        let mut l = Vec::new();
        l_profile(&contour, Vec2::ZERO, Vec2::new(3.0, 0.0), &mut l);
        assert!((l[0] - (25.0f32 + 16.0).sqrt()).abs() < 1e-5);
        assert!((l[1] - 3.0).abs() < 1e-5);
    }

    #[test]
    fn smoothing_keeps_constants_and_mean() {
        let mut out = Vec::new();
        smooth_circular(&[2.0; 50], 4, &mut out);
        assert!(out.iter().all(|&v| (v - 2.0).abs() < 1e-6));
        let spiky: Vec<f32> = (0..40).map(|i| if i == 7 { 40.0 } else { 0.0 }).collect();
        smooth_circular(&spiky, 3, &mut out);
        let sum: f32 = out.iter().sum();
        assert!((sum - 40.0).abs() < 1e-3, "mass kept: {sum}");
        assert!(out[7] < 40.0 && out[7] > out[3]);
        // Wraps round: the spike spreads to both sides of index 0 alike.
        let edge: Vec<f32> = (0..40).map(|i| if i == 0 { 40.0 } else { 0.0 }).collect();
        smooth_circular(&edge, 3, &mut out);
        assert!((out[1] - out[39]).abs() < 1e-4);
    }

    #[test]
    fn prominence_of_simple_sequence() {
        // Peaks 5 (prominence 5 - 0 = 5, the highest), 3 (3 - 1 = 2), 1.5 (0.5).
        let v = [0.0, 5.0, 1.0, 3.0, 1.0, 1.5, 1.0];
        let peaks = prominent_maxima(&v, 0.0);
        let got: Vec<(usize, f32)> = peaks.iter().map(|p| (p.index, p.prominence)).collect();
        assert_eq!(got, vec![(1, 5.0), (3, 2.0), (5, 0.5)]);
        let big: Vec<usize> = prominent_maxima(&v, 1.0).iter().map(|p| p.index).collect();
        assert_eq!(big, vec![1, 3]);
    }

    #[test]
    fn plateau_counts_once_and_constant_has_none() {
        let v = [0.0, 2.0, 2.0, 2.0, 0.0, 0.0];
        let peaks = prominent_maxima(&v, 0.5);
        assert_eq!(peaks.len(), 1);
        assert_eq!(peaks[0].index, 1);
        assert!(prominent_maxima(&[1.0; 10], 0.0).is_empty());
    }

    #[test]
    fn star_tips_are_the_l_maxima() {
        let center = Vec2::new(100.0, 100.0);
        let (contour, tips) = star(center, 70.0, 30.0);
        let top = head_top(&contour, center, Vec2::new(0.0, -1.0), 5.0, 0.5).expect("top in band");
        assert!((top - tips[0]).length() < 1.0, "head top {top}");
        let mut l = Vec::new();
        let mut smooth = Vec::new();
        l_profile(&contour, center, top, &mut l);
        smooth_circular(&l, 3, &mut smooth);
        let peaks = prominent_maxima(&smooth, 5.0);
        // The four tips other than the head: each has a maximum within 2 px.
        for tip in &tips[1..] {
            assert!(
                peaks
                    .iter()
                    .any(|p| (contour[p.index] - *tip).length() < 2.0),
                "tip {tip} not among maxima"
            );
        }
        // Nothing else but the head top itself.
        for p in &peaks {
            let q = contour[p.index];
            assert!(
                tips.iter().any(|t| (q - *t).length() < 2.0),
                "stray maximum at {q}"
            );
        }
    }

    #[test]
    fn head_top_prefers_the_band_over_raised_hands() {
        // A head at x=50 up to y=20, a "hand" at x=80 up to y=5.
        let contour = vec![
            Vec2::new(50.0, 20.0),
            Vec2::new(80.0, 5.0),
            Vec2::new(50.0, 90.0),
            Vec2::new(20.0, 60.0),
        ];
        let up = Vec2::new(0.0, -1.0);
        let centroid = Vec2::new(50.0, 60.0);
        assert_eq!(
            head_top(&contour, centroid, up, 10.0, 1.0),
            Some(Vec2::new(50.0, 20.0))
        );
        assert_eq!(
            head_top(&contour, centroid, up, 40.0, 1.0),
            Some(Vec2::new(80.0, 5.0))
        );
        assert_eq!(
            head_top(&[Vec2::new(0.0, 0.0)], centroid, up, 10.0, 1.0),
            None
        );
    }

    #[test]
    fn head_top_of_a_flat_top_is_its_middle() {
        // A flat top from x=40 to x=60 at y=10, sides going down; a tilted
        // axis alone would pick a corner.
        let mut contour: Vec<Vec2> = (40..=60).map(|x| Vec2::new(x as f32, 10.0)).collect();
        contour.push(Vec2::new(30.0, 40.0));
        contour.push(Vec2::new(70.0, 40.0));
        let up = Vec2::new(0.05, -1.0).normalize();
        let top = head_top(&contour, Vec2::new(50.0, 50.0), up, 30.0, 2.0).expect("top");
        assert!((top - Vec2::new(50.0, 10.0)).length() < 1.5, "{top}");
        let corner = head_top(&contour, Vec2::new(50.0, 50.0), up, 30.0, 0.0).expect("top");
        assert!(corner.x > 55.0, "without tolerance the corner: {corner}");
    }

    /// The wrap-stepped smoothing and the sliced walks give what the
    /// modulo-indexed originals (below) gave, bit for bit, on random
    /// sequences with plateaus, short ones and radii beyond the length.
    #[test]
    fn stepped_indices_agree_with_modulo_indexing() {
        use rand::{Rng, SeedableRng};
        fn box_modulo(values: &[f32], radius: usize, out: &mut [f32]) {
            let n = values.len();
            let window = 2 * radius + 1;
            let mut sum: f64 = (0..window)
                .map(|k| values[(k + n * window - radius) % n] as f64)
                .sum();
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = (sum / window as f64) as f32;
                let leaving = values[(i + n * window - radius) % n] as f64;
                let entering = values[(i + radius + 1) % n] as f64;
                sum += entering - leaving;
            }
        }
        fn walk_modulo(values: &[f32], start: usize, forward: bool) -> Option<f32> {
            let n = values.len();
            let v = values[start];
            let mut lowest = v;
            for step in 1..n {
                let j = if forward {
                    (start + step) % n
                } else {
                    (start + n - step) % n
                };
                if values[j] > v {
                    return Some(lowest);
                }
                lowest = lowest.min(values[j]);
            }
            None
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..500 {
            let n = rng.random_range(1..300);
            let levels = [3.0f32, 50.0, 1000.0][rng.random_range(0..3)];
            let values: Vec<f32> = (0..n)
                .map(|_| (rng.random_range(0.0..levels)).floor())
                .collect();
            let radius = rng.random_range(0..n + 5);
            let mut got = vec![0.0f32; n];
            let mut want = vec![0.0f32; n];
            box_circular(&values, radius, &mut got);
            box_modulo(&values, radius, &mut want);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "n {n} radius {radius}"
            );
            for start in 0..n {
                for forward in [true, false] {
                    assert_eq!(
                        walk_min(&values, start, forward).map(f32::to_bits),
                        walk_modulo(&values, start, forward).map(f32::to_bits),
                        "n {n} start {start} forward {forward}"
                    );
                }
            }
        }
    }
}
