//! Silhouettes against the analytic projection of simple solids, and the fast renderer against
//! the brute-force per-pixel reference.

use nalgebra::{Isometry3, Point3, Vector3};
use vistr_data::Mask;
use vistr_sim::{
    ArmBody, CameraConfig, GripperConfig, Intrinsics, Shape, render, render_brute_force, render_world_rays,
};

/// A camera at the origin looking along +z, image x along world +x, image y along world +y.
fn axis_camera(f: f64) -> vistr_sim::Camera {
    CameraConfig {
        eye: [0.0, 0.0, 0.0],
        target: [0.0, 0.0, 1.0],
        up: [0.0, -1.0, 0.0],
        intrinsics: Intrinsics { width: 640, height: 480, fx: f, fy: f, cx: 320.0, cy: 240.0 },
    }
    .build()
    .unwrap()
}

/// Area (pixels) and centroid (u, v) of the pixel centres of a mask.
fn moments(mask: &Mask) -> (f64, f64, f64) {
    let (mut n, mut su, mut sv) = (0.0, 0.0, 0.0);
    for (r, c) in mask.iter_ones() {
        n += 1.0;
        su += c as f64 + 0.5;
        sv += r as f64 + 0.5;
    }
    (n, su / n, sv / n)
}

/// Ellipse of a sphere seen at angle `theta` off the optical axis (in the x–z plane), for a
/// unit focal length: semi-axes a (radial), b, and the centre's x.
fn sphere_ellipse(center: Vector3<f64>, radius: f64) -> (f64, f64, f64) {
    let d = center.norm();
    let alpha = (radius / d).asin();
    let theta = center.x.atan2(center.z);
    let x0 = ((theta + alpha).tan() + (theta - alpha).tan()) / 2.0;
    let a = ((theta + alpha).tan() - (theta - alpha).tan()) / 2.0;
    let b = alpha.sin() / (theta.cos().powi(2) - alpha.sin().powi(2)).sqrt();
    (a, b, x0)
}

#[test]
fn sphere_on_axis_projects_to_its_tangent_cone_circle() {
    let f = 500.0;
    let cam = axis_camera(f);
    let (r, d) = (0.3, 2.0);
    let mask = render(&[Shape::Sphere { center: Point3::new(0.0, 0.0, d), radius: r }], &cam);
    let rho = f * r / (d * d - r * r).sqrt();
    let (n, u, v) = moments(&mask);
    let area = std::f64::consts::PI * rho * rho;
    // Pixel counting of a disk errs by O(sqrt(perimeter)); 0.3 % is about 3 sigma here.
    assert!((n - area).abs() < 0.003 * area, "area {n} vs {area}");
    assert!((u - 320.0).abs() < 0.02 && (v - 240.0).abs() < 0.02, "centroid ({u}, {v})");
}

#[test]
fn off_axis_sphere_projects_to_the_conic_ellipse() {
    let f = 450.0;
    let cam = axis_camera(f);
    for (center, radius) in [(Vector3::new(0.6, 0.0, 1.8), 0.25), (Vector3::new(-0.5, 0.0, 2.2), 0.35)] {
        // A capsule with coincident ends is a sphere: test that code path too.
        for shape in [
            Shape::Sphere { center: Point3::from(center), radius },
            Shape::Capsule { a: Point3::from(center), b: Point3::from(center), radius },
        ] {
            let mask = render(&[shape], &cam);
            let (a, b, x0) = sphere_ellipse(center, radius);
            let area = std::f64::consts::PI * a * b * f * f;
            let (n, u, v) = moments(&mask);
            assert!((n - area).abs() < 0.003 * area, "area {n} vs {area}");
            assert!((u - (320.0 + f * x0)).abs() < 0.05, "u {u} vs {}", 320.0 + f * x0);
            assert!((v - 240.0).abs() < 0.05, "v {v}");
            // The projection of the centre is not the centroid: the test can tell them apart.
            assert!((320.0 + f * center.x / center.z - u).abs() > 0.5);
        }
    }
}

#[test]
fn face_on_box_projects_to_its_front_face_rectangle() {
    let f = 600.0;
    let cam = axis_camera(f);
    let (hx, hy, hz, d) = (0.213, 0.117, 0.1, 2.0);
    let shape = Shape::Cuboid { pose: Isometry3::translation(0.0, 0.0, d), half: Vector3::new(hx, hy, hz) };
    let mask = render(&[shape], &cam);
    let (half_w, half_h) = (f * hx / (d - hz), f * hy / (d - hz));
    // Pixel centres strictly inside the rectangle: exact count.
    let count = |cx: f64, half: f64| ((cx + half - 0.5).floor() - (cx - half - 0.5).ceil() + 1.0) as usize;
    assert_eq!(mask.count_ones(), count(320.0, half_w) * count(240.0, half_h));
    let (_, u, v) = moments(&mask);
    assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
}

#[test]
fn span_renderer_equals_brute_force_on_arm_poses() {
    let body = ArmBody::gp8(GripperConfig::default());
    let cam = CameraConfig::overhead(320, 240).build().unwrap();
    let poses: [[f64; 6]; 4] = [
        [0.0, 0.0, 0.0, 0.0, -1.5, 0.0],
        [-0.6, 0.5, -0.3, 0.2, -1.2, 0.4],
        [0.7, 0.3, 0.2, -0.4, -1.6, -1.0],
        [1.2, -0.3, 0.5, 1.0, 0.8, 2.0],
    ];
    for q in poses {
        let shapes = body.shapes(&q, 0.5, &Isometry3::identity());
        let fast = render(&shapes, &cam);
        let slow = render_brute_force(&shapes, &cam);
        assert!(fast.count_ones() > 500, "the arm is visible");
        assert_eq!(fast.count_differing(&slow), 0, "q = {q:?}");
        // World-frame ray tests agree up to pixels whose centre grazes a surface (rounding).
        assert!(fast.count_differing(&render_world_rays(&shapes, &cam)) <= 2, "q = {q:?}");
    }
}

#[test]
fn shape_behind_the_camera_is_invisible_and_straddling_shape_is_exact() {
    let cam = axis_camera(400.0);
    let behind = Shape::Sphere { center: Point3::new(0.0, 0.0, -2.0), radius: 0.5 };
    assert_eq!(render(&[behind], &cam).count_ones(), 0);
    // A capsule from behind the camera to in front of it: bounds fall back to the whole image.
    let straddle = Shape::Capsule { a: Point3::new(0.3, 0.0, -1.0), b: Point3::new(0.3, 0.1, 3.0), radius: 0.05 };
    let fast = render(&[straddle], &cam);
    assert!(fast.count_ones() > 0);
    assert_eq!(fast.count_differing(&render_brute_force(&[straddle], &cam)), 0);
}

#[test]
fn span_renderer_equals_brute_force_along_a_cycle() {
    use vistr_sim::{Preset, SimConfig, Simulator};
    let mut cfg = SimConfig::preset(Preset::Small);
    cfg.camera = CameraConfig::overhead(320, 240);
    let sim = Simulator::new(cfg).unwrap();
    let trace = sim.trace(0, 3).unwrap();
    for k in (0..trace.len()).step_by(7) {
        let shapes = sim.body().shapes(trace.truth.frame(k), trace.grip[k], &Isometry3::identity());
        let fast = render(&shapes, sim.camera());
        assert_eq!(fast.count_differing(&render_brute_force(&shapes, sim.camera())), 0, "frame {k}");
    }
}
