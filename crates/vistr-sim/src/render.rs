//! Exact silhouette rendering: one ray per pixel centre, tested analytically against every
//! primitive whose screen bounds cover the pixel; rayon over image rows.

use rayon::prelude::*;
use vistr_data::Mask;

use nalgebra::{Matrix3, Vector3};

use crate::camera::Camera;
use crate::shapes::Shape;

/// A solid in camera coordinates with the per-frame constants of its ray test precomputed.
/// Rays start at the camera centre (the origin), so only their direction varies per pixel.
#[derive(Clone, Copy, Debug)]
enum Prepared {
    Sphere {
        c: Vector3<f64>,
        r2: f64,
    },
    /// Capsule with `w = origin − a`, `e = b − a`.
    Capsule {
        w: Vector3<f64>,
        e: Vector3<f64>,
        ee: f64,
        ew: f64,
        ww: f64,
        r2: f64,
    },
    /// Box: `rot` maps camera to box coordinates, `o` is the camera centre in box coordinates.
    Cuboid {
        rot: Matrix3<f64>,
        o: Vector3<f64>,
        half: Vector3<f64>,
    },
}

impl Prepared {
    fn new(shape: &Shape, camera: &Camera) -> Self {
        let cam = camera.cam_from_world();
        match *shape {
            Shape::Sphere { center, radius } => Prepared::Sphere { c: (cam * center).coords, r2: radius * radius },
            Shape::Capsule { a, b, radius } => {
                let (a, b) = ((cam * a).coords, (cam * b).coords);
                let (w, e) = (-a, b - a);
                Prepared::Capsule { w, e, ee: e.dot(&e), ew: e.dot(&w), ww: w.dot(&w), r2: radius * radius }
            }
            Shape::Cuboid { pose, half } => {
                let box_from_cam = (cam * pose).inverse();
                Prepared::Cuboid {
                    rot: box_from_cam.rotation.to_rotation_matrix().into_inner(),
                    o: box_from_cam.translation.vector,
                    half,
                }
            }
        }
    }

    /// Whether the ray from the camera centre along `d` (camera frame) meets the solid.
    #[inline]
    fn hit(&self, d: &Vector3<f64>) -> bool {
        match self {
            Prepared::Sphere { c, r2 } => {
                let t = (c.dot(d) / d.dot(d)).max(0.0);
                (c - d * t).norm_squared() <= *r2
            }
            Prepared::Capsule { w, e, ee, ew, ww, r2 } => {
                // Minimise |w + t d − s e|² over t ≥ 0, s ∈ [0, 1] (see `shapes.rs`).
                let (dd, de, dw) = (d.dot(d), d.dot(e), d.dot(w));
                let f = |t: f64, s: f64| ww + t * t * dd + s * s * ee + 2.0 * t * dw - 2.0 * s * ew - 2.0 * t * s * de;
                let det = dd * ee - de * de;
                if det > 1e-14 * dd * ee {
                    let t = (de * ew - ee * dw) / det;
                    let s = (dd * ew - de * dw) / det;
                    if t >= 0.0 && (0.0..=1.0).contains(&s) {
                        return f(t, s) <= *r2;
                    }
                }
                let s0 = if *ee > 0.0 { (ew / ee).clamp(0.0, 1.0) } else { 0.0 };
                let t0 = (-dw / dd).max(0.0);
                let t1 = ((de - dw) / dd).max(0.0);
                f(0.0, s0).min(f(t0, 0.0)).min(f(t1, 1.0)) <= *r2
            }
            Prepared::Cuboid { rot, o, half } => {
                let dl = rot * d;
                let mut t_min = 0.0_f64;
                let mut t_max = f64::INFINITY;
                for k in 0..3 {
                    if dl[k].abs() < 1e-300 {
                        if o[k].abs() > half[k] {
                            return false;
                        }
                    } else {
                        let inv = 1.0 / dl[k];
                        let (t1, t2) = ((-half[k] - o[k]) * inv, (half[k] - o[k]) * inv);
                        t_min = t_min.max(t1.min(t2));
                        t_max = t_max.min(t1.max(t2));
                        if t_min > t_max {
                            return false;
                        }
                    }
                }
                true
            }
        }
    }
}

/// Camera-frame direction of the ray through the centre of pixel (`r`, `c`).
#[inline]
fn pixel_dir(camera: &Camera, r: usize, c: usize) -> Vector3<f64> {
    let k = camera.intrinsics();
    Vector3::new((c as f64 + 0.5 - k.cx) / k.fx, (r as f64 + 0.5 - k.cy) / k.fy, 1.0)
}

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

/// Rows rendered together by one task; within a band each primitive's run is tracked from row
/// to row.
const BAND: usize = 16;

/// The run of pixels `shape` covers in row `r`, searched near the previous row's run `hint`.
///
/// Exact by convexity: the covered pixels of a row are contiguous, so if the hint's left end is
/// covered the run's left end is found by walking left until a miss, and if it is not covered
/// the first covered pixel to its right (within the hint) is the left end. When the hint does not
/// meet the run, the whole bounds are scanned.
fn row_run(
    shape: &Prepared,
    camera: &Camera,
    r: usize,
    b: &Bounds,
    hint: Option<(usize, usize)>,
) -> Option<(usize, usize)> {
    let hit = |c: usize| shape.hit(&pixel_dir(camera, r, c));
    let scan = || {
        let left = (b.c0..=b.c1).find(|&c| hit(c))?;
        let right = (left..=b.c1).rev().find(|&c| hit(c)).unwrap_or(left);
        Some((left, right))
    };
    let Some((l0, r0)) = hint else {
        return scan();
    };
    let left = if hit(l0) {
        (b.c0..l0).rev().find(|&c| !hit(c)).map_or(b.c0, |c| c + 1)
    } else {
        match (l0 + 1..=r0).find(|&c| hit(c)) {
            Some(c) => c,
            None => return scan(),
        }
    };
    let right = if hit(r0.max(left)) {
        (r0.max(left) + 1..=b.c1).find(|&c| !hit(c)).map_or(b.c1, |c| c - 1)
    } else {
        (left..r0).rev().find(|&c| hit(c)).unwrap_or(left)
    };
    Some((left, right))
}

/// Renders the silhouette of the union of `shapes`: a pixel is foreground when the ray through
/// its centre meets any solid.
///
/// Every primitive is convex, so the pixels of one image row it covers form one contiguous run
/// (the central projection of a convex solid in front of the camera is convex). The renderer
/// finds each run's two ends with ray tests, starting from the run of the row above, and fills
/// between: the exact per-pixel ray test (checked against [`render_brute_force`]) at a few ray
/// tests per primitive and row. Bands of rows run in parallel with rayon.
pub fn render(shapes: &[Shape], camera: &Camera) -> Mask {
    let k = camera.intrinsics();
    let (h, w) = (k.height, k.width);
    let words_per_row = w.div_ceil(64);
    let boxes: Vec<(Prepared, Bounds)> =
        shapes.iter().filter_map(|s| bounds(s, camera).map(|b| (Prepared::new(s, camera), b))).collect();
    let mut words = vec![0u64; h * words_per_row];
    words.par_chunks_mut(words_per_row * BAND).enumerate().for_each(|(band, rows)| {
        let mut hints: Vec<Option<(usize, usize)>> = vec![None; boxes.len()];
        for (i, row) in rows.chunks_mut(words_per_row).enumerate() {
            let r = band * BAND + i;
            for ((shape, b), hint) in boxes.iter().zip(hints.iter_mut()) {
                if !(b.r0..=b.r1).contains(&r) {
                    *hint = None;
                    continue;
                }
                *hint = row_run(shape, camera, r, b, *hint);
                if let Some((left, right)) = *hint {
                    set_span(row, left, right);
                }
            }
        }
    });
    Mask::from_words(h, w, words)
}

/// The same silhouette by brute force: every pixel against every primitive with the same ray
/// test. A reference for tests and benchmarks.
pub fn render_brute_force(shapes: &[Shape], camera: &Camera) -> Mask {
    let k = camera.intrinsics();
    let prepared: Vec<Prepared> = shapes.iter().map(|s| Prepared::new(s, camera)).collect();
    Mask::from_fn(k.height, k.width, |r, c| {
        let d = pixel_dir(camera, r, c);
        prepared.iter().any(|s| s.hit(&d))
    })
}

/// The silhouette from [`Shape::hit`] on world-frame rays: an independent check of the
/// camera-frame ray tests the renderer uses.
pub fn render_world_rays(shapes: &[Shape], camera: &Camera) -> Mask {
    let k = camera.intrinsics();
    Mask::from_fn(k.height, k.width, |r, c| {
        let ray = camera.pixel_ray(r, c);
        shapes.iter().any(|s| s.hit(&ray))
    })
}
