//! Convex solid primitives (sphere, capsule, box) and exact ray hit tests.

use nalgebra::{Isometry3, Point3, Vector3};

/// A half-line `origin + t·dir`, `t ≥ 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: Point3<f64>,
    /// Direction (need not be unit length).
    pub dir: Vector3<f64>,
}

/// A convex solid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A ball.
    Sphere {
        /// Centre.
        center: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// All points within `radius` of the segment `a`–`b`.
    Capsule {
        /// One end of the axis.
        a: Point3<f64>,
        /// The other end of the axis.
        b: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// An oriented box.
    Cuboid {
        /// Pose of the box centre; the box is axis-aligned in this frame.
        pose: Isometry3<f64>,
        /// Half extents along the local axes (m).
        half: Vector3<f64>,
    },
}

/// Squared distance between the ray and the segment `a`–`b`.
///
/// Minimises `|w + t d − s e|²` over `t ≥ 0`, `s ∈ [0, 1]` (a convex quadratic on a box): the
/// unconstrained minimiser if it is feasible, otherwise the best of the three boundary edges.
fn ray_segment_dist2(ray: &Ray, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let d = ray.dir;
    let e = b - a;
    let w = ray.origin - a;
    let dd = d.dot(&d);
    let ee = e.dot(&e);
    let de = d.dot(&e);
    let dw = d.dot(&w);
    let ew = e.dot(&w);
    let f = |t: f64, s: f64| (w + d * t - e * s).norm_squared();
    let det = dd * ee - de * de;
    if det > 1e-14 * dd * ee {
        let t = (de * ew - ee * dw) / det;
        let s = (dd * ew - de * dw) / det;
        if t >= 0.0 && (0.0..=1.0).contains(&s) {
            return f(t, s);
        }
    }
    // Edge t = 0: s free in [0, 1].
    let s0 = if ee > 0.0 { (ew / ee).clamp(0.0, 1.0) } else { 0.0 };
    // Edges s = 0 and s = 1: t free in [0, ∞).
    let t0 = (-dw / dd).max(0.0);
    let t1 = ((de - dw) / dd).max(0.0);
    f(0.0, s0).min(f(t0, 0.0)).min(f(t1, 1.0))
}

impl Shape {
    /// Whether the ray meets the solid.
    pub fn hit(&self, ray: &Ray) -> bool {
        match self {
            Shape::Sphere { center, radius } => {
                let w = center - ray.origin;
                let t = (w.dot(&ray.dir) / ray.dir.norm_squared()).max(0.0);
                (w - ray.dir * t).norm_squared() <= radius * radius
            }
            Shape::Capsule { a, b, radius } => ray_segment_dist2(ray, a, b) <= radius * radius,
            Shape::Cuboid { pose, half } => {
                let o = pose.inverse_transform_point(&ray.origin);
                let d = pose.inverse_transform_vector(&ray.dir);
                let mut t_min = 0.0_f64;
                let mut t_max = f64::INFINITY;
                for k in 0..3 {
                    if d[k].abs() < 1e-300 {
                        if o[k].abs() > half[k] {
                            return false;
                        }
                    } else {
                        let inv = 1.0 / d[k];
                        let mut t1 = (-half[k] - o[k]) * inv;
                        let mut t2 = (half[k] - o[k]) * inv;
                        if t1 > t2 {
                            std::mem::swap(&mut t1, &mut t2);
                        }
                        t_min = t_min.max(t1);
                        t_max = t_max.min(t2);
                        if t_min > t_max {
                            return false;
                        }
                    }
                }
                true
            }
        }
    }

    /// The solid moved by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Shape {
        match *self {
            Shape::Sphere { center, radius } => Shape::Sphere { center: iso * center, radius },
            Shape::Capsule { a, b, radius } => Shape::Capsule { a: iso * a, b: iso * b, radius },
            Shape::Cuboid { pose, half } => Shape::Cuboid { pose: iso * pose, half },
        }
    }

    /// Corners of an axis-aligned box, in the frame `frame_from_world`, that contains the solid.
    pub fn bounding_corners(&self, frame_from_world: &Isometry3<f64>) -> [Point3<f64>; 8] {
        let (lo, hi) = match *self {
            Shape::Sphere { center, radius } => {
                let c = frame_from_world * center;
                let r = Vector3::repeat(radius);
                (c - r, c + r)
            }
            Shape::Capsule { a, b, radius } => {
                let (a, b) = (frame_from_world * a, frame_from_world * b);
                let r = Vector3::repeat(radius);
                (a.inf(&b) - r, a.sup(&b) + r)
            }
            Shape::Cuboid { pose, half } => {
                let local = frame_from_world * pose;
                let mut lo = Point3::from(Vector3::repeat(f64::INFINITY));
                let mut hi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
                for corner in box_corners(&Point3::from(-half), &Point3::from(half)) {
                    let p = local * corner;
                    lo = lo.inf(&p);
                    hi = hi.sup(&p);
                }
                (lo, hi)
            }
        };
        box_corners(&lo, &hi)
    }
}

fn box_corners(lo: &Point3<f64>, hi: &Point3<f64>) -> [Point3<f64>; 8] {
    std::array::from_fn(|i| {
        Point3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}
