//! Exact silhouette rendering: one ray per pixel centre, tested analytically against every
//! primitive whose screen bounds cover the pixel; rayon over image rows.

use rayon::prelude::*;
use vistr_data::Mask;

use crate::camera::Camera;
use crate::shapes::Shape;

/// Inclusive pixel bounds of a primitive's projection.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    r0: usize,
    r1: usize,
    c0: usize,
    c1: usize,
}

/// Conservative pixel bounds: the projection of a camera-frame box around the solid contains
/// the projection of the solid. `None` if it lies wholly outside the image.
fn bounds(shape: &Shape, camera: &Camera) -> Option<Bounds> {
    let k = camera.intrinsics();
    let (w, h) = (k.width, k.height);
    let full = Bounds { r0: 0, r1: h - 1, c0: 0, c1: w - 1 };
    let (mut umin, mut umax, mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for corner in shape.bounding_corners(camera.cam_from_world()) {
        let Some((u, v)) = camera.project_cam(&corner) else {
            // Part of the box is behind the camera: fall back to testing the whole image.
            return Some(full);
        };
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    // Pixel c's centre is c + 0.5: it can be inside only if umin <= c + 0.5 <= umax.
    let lo = |x: f64| (x - 0.5).ceil().max(0.0);
    let hi = |x: f64, n: usize| (x - 0.5).floor().min(n as f64 - 1.0);
    let (c0, c1, r0, r1) = (lo(umin), hi(umax, w), lo(vmin), hi(vmax, h));
    if c0 > c1 || r0 > r1 {
        return None;
    }
    Some(Bounds { r0: r0 as usize, r1: r1 as usize, c0: c0 as usize, c1: c1 as usize })
}

/// Sets columns `c0..=c1` of a packed row.
fn set_span(row: &mut [u64], c0: usize, c1: usize) {
    let (w0, w1) = (c0 / 64, c1 / 64);
    for (wi, word) in row.iter_mut().enumerate().take(w1 + 1).skip(w0) {
        let lo = if wi == w0 { c0 % 64 } else { 0 };
        let hi = if wi == w1 { c1 % 64 } else { 63 };
        let bits = if hi - lo == 63 { u64::MAX } else { ((1u64 << (hi - lo + 1)) - 1) << lo };
        *word |= bits;
    }
}

/// Renders the silhouette of the union of `shapes`: a pixel is foreground when the ray through
/// its centre meets any solid.
///
/// Every primitive is convex, so the pixels of one image row it covers form one contiguous run
/// (the central projection of a convex solid in front of the camera is convex): the renderer
/// scans in from both ends of the primitive's screen bounds until it meets the run and fills
/// between. The result is the exact per-pixel ray test, at a fraction of its cost.
pub fn render(shapes: &[Shape], camera: &Camera) -> Mask {
    let k = camera.intrinsics();
    let (h, w) = (k.height, k.width);
    let words_per_row = w.div_ceil(64);
    let boxes: Vec<(Shape, Bounds)> = shapes.iter().filter_map(|s| bounds(s, camera).map(|b| (*s, b))).collect();
    let mut words = vec![0u64; h * words_per_row];
    words.par_chunks_mut(words_per_row).enumerate().for_each(|(r, row)| {
        for (shape, b) in boxes.iter().filter(|(_, b)| (b.r0..=b.r1).contains(&r)) {
            let Some(left) = (b.c0..=b.c1).find(|&c| shape.hit(&camera.pixel_ray(r, c))) else {
                continue;
            };
            let right = (left..=b.c1).rev().find(|&c| shape.hit(&camera.pixel_ray(r, c))).unwrap_or(left);
            set_span(row, left, right);
        }
    });
    Mask::from_words(h, w, words)
}

/// The same silhouette by brute force: every pixel against every primitive. A reference for
/// tests and benchmarks.
pub fn render_brute_force(shapes: &[Shape], camera: &Camera) -> Mask {
    let k = camera.intrinsics();
    Mask::from_fn(k.height, k.width, |r, c| {
        let ray = camera.pixel_ray(r, c);
        shapes.iter().any(|s| s.hit(&ray))
    })
}
