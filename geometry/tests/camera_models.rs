//! Camera models: COLMAP formulas written out independently, round trips through the
//! iterative undistortion, and analytic Jacobians against central finite differences.

use nalgebra::{Point2, Vector3};
use sherd_geometry::{Camera, CameraModelId};

/// One camera of each supported model with distortion strong enough to matter.
fn cameras() -> Vec<Camera> {
    use CameraModelId::*;
    let (w, h) = (640, 480);
    let specs: Vec<(CameraModelId, Vec<f64>)> = vec![
        (SimplePinhole, vec![500.0, 320.0, 240.0]),
        (Pinhole, vec![500.0, 520.0, 321.0, 239.0]),
        (SimpleRadial, vec![500.0, 320.0, 240.0, -0.15]),
        (Radial, vec![500.0, 320.0, 240.0, -0.12, 0.03]),
        (
            OpenCv,
            vec![500.0, 510.0, 322.0, 238.0, -0.1, 0.02, 0.001, -0.002],
        ),
        (
            OpenCvFisheye,
            vec![300.0, 305.0, 320.0, 240.0, 0.05, -0.01, 0.003, -0.001],
        ),
        (
            FullOpenCv,
            vec![
                500.0, 510.0, 322.0, 238.0, -0.1, 0.02, 0.001, -0.002, 0.004, 0.01, -0.003, 0.001,
            ],
        ),
        (SimpleRadialFisheye, vec![300.0, 320.0, 240.0, 0.04]),
        (RadialFisheye, vec![300.0, 320.0, 240.0, 0.04, -0.01]),
    ];
    specs
        .into_iter()
        .map(|(m, p)| Camera::new(m, w, h, p).expect("valid test camera"))
        .collect()
}

/// COLMAP's ImgFromCam, written out per model from its documented formulas.
fn reference_img_from_cam(cam: &Camera, u: f64, v: f64) -> Point2<f64> {
    use CameraModelId::*;
    let p = &cam.params;
    let r2 = u * u + v * v;
    let (fx, fy, cx, cy, ud, vd) = match cam.model {
        SimplePinhole => (p[0], p[0], p[1], p[2], u, v),
        Pinhole => (p[0], p[1], p[2], p[3], u, v),
        SimpleRadial => {
            let radial = p[3] * r2;
            (p[0], p[0], p[1], p[2], u + u * radial, v + v * radial)
        }
        Radial => {
            let radial = p[3] * r2 + p[4] * r2 * r2;
            (p[0], p[0], p[1], p[2], u + u * radial, v + v * radial)
        }
        OpenCv => {
            let (k1, k2, p1, p2) = (p[4], p[5], p[6], p[7]);
            let radial = k1 * r2 + k2 * r2 * r2;
            let du = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u);
            let dv = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v);
            (p[0], p[1], p[2], p[3], u + du, v + dv)
        }
        FullOpenCv => {
            let (k1, k2, p1, p2, k3, k4, k5, k6) =
                (p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]);
            let (r4, r6) = (r2 * r2, r2 * r2 * r2);
            let radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
            let du = u * radial + 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u) - u;
            let dv = v * radial + 2.0 * p2 * u * v + p1 * (r2 + 2.0 * v * v) - v;
            (p[0], p[1], p[2], p[3], u + du, v + dv)
        }
        OpenCvFisheye | SimpleRadialFisheye | RadialFisheye => {
            let (f, c, k): ((f64, f64), (f64, f64), Vec<f64>) = match cam.model {
                OpenCvFisheye => ((p[0], p[1]), (p[2], p[3]), p[4..8].to_vec()),
                _ => ((p[0], p[0]), (p[1], p[2]), p[3..].to_vec()),
            };
            let r = r2.sqrt();
            let theta = r.atan();
            let mut poly = 1.0;
            for (j, kj) in k.iter().enumerate() {
                poly += kj * theta.powi(2 * (j as i32 + 1));
            }
            let thetad = theta * poly;
            (f.0, f.1, c.0, c.1, u * thetad / r, v * thetad / r)
        }
        other => panic!("no reference for {other:?}"),
    };
    Point2::new(fx * ud + cx, fy * vd + cy)
}

/// Pixels on a grid covering the whole image, borders included.
fn pixel_grid(cam: &Camera) -> Vec<Point2<f64>> {
    let mut out = Vec::new();
    for j in 0..=12 {
        for i in 0..=16 {
            out.push(Point2::new(
                cam.width as f64 * i as f64 / 16.0,
                cam.height as f64 * j as f64 / 12.0,
            ));
        }
    }
    out
}

#[test]
fn camera_projection_matches_colmap_formulas() {
    for cam in cameras() {
        for (u, v) in [
            (0.0, 0.0),
            (0.1, -0.2),
            (-0.35, 0.27),
            (0.5, 0.4),
            (1e-7, -2e-7),
        ] {
            let ours = cam.img_from_cam(Point2::new(u, v));
            let reference = if u == 0.0 && v == 0.0 {
                let c = cam.principal_point();
                Point2::new(c.x, c.y)
            } else {
                reference_img_from_cam(&cam, u, v)
            };
            let err = (ours - reference).norm();
            assert!(
                err < 1e-9,
                "{:?} at ({u}, {v}): {ours} vs {reference}",
                cam.model
            );
        }
    }
}

#[test]
fn camera_undistortion_round_trips_to_1e10_px() {
    for cam in cameras() {
        let mut worst: f64 = 0.0;
        for pixel in pixel_grid(&cam) {
            let xy = cam.cam_from_img(pixel);
            let back = cam.img_from_cam(xy);
            worst = worst.max((back - pixel).norm());
            // ray_in_cam must project back onto the same pixel.
            let ray = cam.ray_in_cam(pixel);
            let projected = cam.project(&(ray.into_inner() * 3.0)).expect("in front");
            assert!((projected - pixel).norm() < 1e-9, "{:?}", cam.model);
        }
        assert!(
            worst < 1e-10,
            "{:?}: worst round trip {worst} px",
            cam.model
        );
    }
}

#[test]
fn camera_real_colmap_simple_radial_round_trip() {
    // The COLMAP 3.8 calibration of the Sceaux castle photos (oracle cameras.txt).
    let cam = Camera::new(
        CameraModelId::SimpleRadial,
        1416,
        1064,
        vec![1486.5275404204451, 708.0, 532.0, -0.15614296843887768],
    )
    .expect("valid");
    for pixel in pixel_grid(&cam) {
        let back = cam.img_from_cam(cam.cam_from_img(pixel));
        assert!((back - pixel).norm() < 1e-10, "{pixel}: {back}");
    }
}

#[test]
fn camera_project_rejects_points_behind() {
    for cam in cameras() {
        assert!(cam.project(&Vector3::new(0.1, 0.2, -1.0)).is_none());
        assert!(cam.project(&Vector3::new(0.1, 0.2, 0.0)).is_none());
        assert!(cam
            .project_with_jacobians(&Vector3::new(0.0, 0.0, -2.0))
            .is_none());
        let c = cam.principal_point();
        let on_axis = cam.project(&Vector3::new(0.0, 0.0, 5.0)).expect("in front");
        assert!((on_axis - c).norm() < 1e-12);
    }
}

#[test]
fn camera_jacobians_match_central_differences() {
    let points = [
        Vector3::new(0.3, -0.2, 2.0),
        Vector3::new(-0.7, 0.5, 1.5),
        Vector3::new(0.01, 0.02, 3.0),
    ];
    for cam in cameras() {
        for point in points {
            let j = cam.project_with_jacobians(&point).expect("in front");
            let direct = cam.project(&point).expect("in front");
            assert!((j.pixel - direct).norm() < 1e-12);

            // Point Jacobian.
            let h = 1e-6;
            for axis in 0..3 {
                let mut plus = point;
                let mut minus = point;
                plus[axis] += h;
                minus[axis] -= h;
                let fd = (cam.project(&plus).unwrap() - cam.project(&minus).unwrap()) / (2.0 * h);
                let an = j.d_pixel_d_point.column(axis);
                let err = (fd - an).norm();
                assert!(
                    err < 1e-5 * (1.0 + an.norm()),
                    "{:?} d/dpoint[{axis}]: fd {fd} vs analytic {an}",
                    cam.model
                );
            }

            // Parameter Jacobian.
            for k in 0..cam.params.len() {
                let step = 1e-6 * cam.params[k].abs().max(1.0);
                let mut plus = cam.clone();
                let mut minus = cam.clone();
                plus.params[k] += step;
                minus.params[k] -= step;
                let fd =
                    (plus.project(&point).unwrap() - minus.project(&point).unwrap()) / (2.0 * step);
                let an = j.d_pixel_d_params.column(k);
                let err = (fd - an).norm();
                assert!(
                    err < 1e-5 * (1.0 + an.norm()),
                    "{:?} d/dparam[{k}]: fd {fd} vs analytic {an}",
                    cam.model
                );
            }
            for k in cam.params.len()..j.d_pixel_d_params.ncols() {
                assert_eq!(j.d_pixel_d_params.column(k).norm(), 0.0);
            }
        }
    }
}

#[test]
fn camera_helpers() {
    let cam = Camera::new(
        CameraModelId::OpenCv,
        640,
        480,
        vec![500.0, 510.0, 322.0, 238.0, -0.1, 0.02, 0.001, -0.002],
    )
    .unwrap();
    assert_eq!(cam.focal_lengths(), (500.0, 510.0));
    assert_eq!(cam.principal_point(), Point2::new(322.0, 238.0));
    assert_eq!(cam.extra_params(), &[-0.1, 0.02, 0.001, -0.002]);
    let k = cam.calibration_matrix();
    assert_eq!(k[(0, 0)], 500.0);
    assert_eq!(k[(1, 1)], 510.0);
    assert_eq!(k[(0, 2)], 322.0);
    assert_eq!(k[(1, 2)], 238.0);
    assert_eq!(k[(2, 2)], 1.0);
    assert_eq!(k[(0, 1)], 0.0);
}

#[test]
fn camera_rescale_follows_colmap() {
    // Single focal: f scales by the mean of the effective x and y ratios.
    let cam = Camera::new(
        CameraModelId::SimpleRadial,
        1416,
        1063,
        vec![1486.5, 708.0, 531.5, -0.156],
    )
    .unwrap();
    let half = cam.rescaled(0.5, 0.5).unwrap();
    assert_eq!((half.width, half.height), (708, 532));
    let (sx, sy) = (708.0 / 1416.0, 532.0 / 1063.0);
    assert!((half.params[0] - 1486.5 * (sx + sy) / 2.0).abs() < 1e-12);
    assert!((half.params[1] - 708.0 * sx).abs() < 1e-12);
    assert!((half.params[2] - 531.5 * sy).abs() < 1e-12);
    assert_eq!(half.params[3], -0.156);

    let pinhole = Camera::new(
        CameraModelId::Pinhole,
        1000,
        800,
        vec![900.0, 910.0, 500.0, 400.0],
    )
    .unwrap();
    let r = pinhole.rescaled_to(250, 400).unwrap();
    assert_eq!(r.params, vec![225.0, 455.0, 125.0, 200.0]);
    assert!(pinhole.rescaled(0.0, 1.0).is_err());
    assert!(pinhole.rescaled(f64::NAN, 1.0).is_err());
}

#[test]
fn camera_rejects_bad_definitions() {
    let unsupported = Camera::new(CameraModelId::Fov, 10, 10, vec![1.0, 1.0, 5.0, 5.0, 0.9]);
    let msg = unsupported.unwrap_err().to_string();
    assert!(
        msg.contains("FOV") && msg.contains("not supported"),
        "{msg}"
    );
    let wrong_count = Camera::new(CameraModelId::Pinhole, 10, 10, vec![1.0, 5.0, 5.0]);
    let msg = wrong_count.unwrap_err().to_string();
    assert!(msg.contains("PINHOLE needs 4"), "{msg}");
    let nan = Camera::new(
        CameraModelId::SimplePinhole,
        10,
        10,
        vec![f64::NAN, 5.0, 5.0],
    );
    assert!(nan.unwrap_err().to_string().contains("not finite"));
    let zero_f = Camera::new(CameraModelId::SimplePinhole, 10, 10, vec![0.0, 5.0, 5.0]);
    assert!(zero_f.is_err());
}
