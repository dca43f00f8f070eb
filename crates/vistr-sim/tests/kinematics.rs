//! Forward kinematics against hand-computed poses and the scipy fixture, the Jacobian against
//! finite differences, inverse kinematics round trips.

use nalgebra::{Isometry3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vistr_sim::{IkSettings, Joints, Robot, SimError, solve_ik};

const TCP: f64 = 0.13;

fn assert_close(a: &Vector3<f64>, b: [f64; 3], tol: f64) {
    let d = (a - Vector3::from(b)).norm();
    assert!(d < tol, "{a:?} vs {b:?}: {d:e}");
}

#[test]
fn fk_matches_hand_computed_poses() {
    let robot = Robot::gp8(TCP);
    let tcp = |q: Joints| robot.tcp(&q);
    // All zeros: upper arm vertical, forearm horizontal, tool along +x.
    let p = tcp([0.0; 6]);
    assert_close(&p.translation.vector, [0.040 + 0.340 + 0.080 + TCP, 0.0, 0.330 + 0.345 + 0.040], 1e-12);
    assert_close(&(p.rotation * Vector3::z()), [1.0, 0.0, 0.0], 1e-12);
    // B = -90 deg: the tool points straight down from the wrist centre.
    let p = tcp([0.0, 0.0, 0.0, 0.0, -90f64.to_radians(), 0.0]);
    assert_close(&p.translation.vector, [0.380, 0.0, 0.715 - 0.080 - TCP], 1e-12);
    assert_close(&(p.rotation * Vector3::z()), [0.0, 0.0, -1.0], 1e-12);
    // S = +90 deg swings the arm to +y.
    let p = tcp([90f64.to_radians(), 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_close(&p.translation.vector, [0.0, 0.590, 0.715], 1e-12);
    // L = +90 deg tilts the upper arm forward: elbow at (0.385, 0, 0.33); the forearm offset
    // (0.34, 0, 0.04) turns into (0.04, 0, -0.34) and the tool points down.
    let p = tcp([0.0, 90f64.to_radians(), 0.0, 0.0, 0.0, 0.0]);
    assert_close(&p.translation.vector, [0.425, 0.0, -0.010 - 0.080 - TCP], 1e-12);
    // U = +90 deg raises the forearm: wrist at (0.04 - 0.04, 0, 0.675 + 0.34).
    let p = tcp([0.0, 0.0, 90f64.to_radians(), 0.0, 0.0, 0.0]);
    assert_close(&p.translation.vector, [0.0, 0.0, 0.675 + 0.340 + 0.080 + TCP], 1e-12);
}

#[test]
fn fk_matches_scipy_fixture() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/sim/gp8_fk.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let robot = Robot::gp8(json["tcp_offset_m"].as_f64().unwrap());
    let cases = json["cases"].as_array().unwrap();
    assert!(cases.len() >= 10);
    for case in cases {
        let q: Vec<f64> = serde_json::from_value(case["q_rad"].clone()).unwrap();
        let want: Vec<Vec<f64>> = serde_json::from_value(case["tcp"].clone()).unwrap();
        let got = robot.tcp(&q.clone().try_into().unwrap()).to_homogeneous();
        for r in 0..4 {
            for c in 0..4 {
                assert!(
                    (got[(r, c)] - want[r][c]).abs() < 1e-12,
                    "q={q:?} ({r},{c}): {} vs {}",
                    got[(r, c)],
                    want[r][c]
                );
            }
        }
    }
}

fn random_config(rng: &mut ChaCha8Rng, robot: &Robot) -> Joints {
    std::array::from_fn(|i| {
        let j = &robot.joints()[i];
        rng.random_range(j.lower * 0.7..j.upper * 0.7)
    })
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = Robot::gp8(TCP);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..10 {
        let q = random_config(&mut rng, &robot);
        let jac = robot.jacobian(&q);
        let h = 1e-6;
        for i in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[i] += h;
            qm[i] -= h;
            let (tp, tm) = (robot.tcp(&qp), robot.tcp(&qm));
            let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let dr = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                assert!((jac[(r, i)] - dp[r]).abs() < 1e-7, "linear ({r},{i})");
                assert!((jac[(r + 3, i)] - dr[r]).abs() < 1e-7, "angular ({r},{i})");
            }
        }
    }
}

#[test]
fn ik_round_trips_below_a_hundredth_of_a_millimetre() {
    let robot = Robot::gp8(TCP);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let settings = IkSettings::default();
    let mut solved = 0;
    for _ in 0..200 {
        let q = random_config(&mut rng, &robot);
        // Stay clear of the wrist singularity (B near 0), where no solver is well posed.
        if q[4].abs() < 0.2 {
            continue;
        }
        let target = robot.tcp(&q);
        let seed: Joints = std::array::from_fn(|i| q[i] + rng.random_range(-0.15..0.15));
        let sol = solve_ik(&robot, &target, &seed, &settings).unwrap();
        let reached = robot.tcp(&sol);
        let dp = (reached.translation.vector - target.translation.vector).norm();
        let dr = (reached.rotation * target.rotation.inverse()).angle();
        assert!(dp < 1e-5 * 1e-3, "position error {dp:e} m");
        assert!(dr < 1e-8, "rotation error {dr:e} rad");
        solved += 1;
    }
    assert!(solved > 100);
}

#[test]
fn ik_reports_unreachable_pose() {
    let robot = Robot::gp8(TCP);
    let target = Isometry3::translation(2.0, 0.0, 0.5);
    let err = solve_ik(&robot, &target, &[0.0, 0.0, 0.0, 0.0, -1.5, 0.0], &IkSettings::default()).unwrap_err();
    assert!(matches!(err, SimError::IkNotConverged { .. }), "{err}");
    assert!(err.to_string().contains("(2.0000, 0.0000, 0.5000)"), "{err}");
}

#[test]
fn joint_limits_are_checked_with_values() {
    let robot = Robot::gp8(TCP);
    let err = robot.check_limits(&[0.0, 150f64.to_radians(), 0.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert_eq!(err.to_string(), "joint l = 150.000 deg is outside its limits [-65.0, 145.0] deg");
    assert!(robot.check_limits(&[0.0, 0.0, 0.0, 0.0, -1.5, 0.0]).is_ok());
}
