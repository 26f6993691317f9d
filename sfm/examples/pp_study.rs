//! Mapper on a COLMAP database (features + verified matches), compared with ground-truth
//! cameras: a study of principal-point refinement schedules.
//!
//! `cargo run --release -p sherd-sfm --example pp_study -- DATABASE GROUND_TRUTH`
//! Environment: `CAMERA=MODEL:p1,p2,..` (initial camera, focal treated as known), `PP=auto|
//! fixed|always|final` (default auto, the mapper's), `SEEDS=0,1,2,3`, `PER_IMAGE=1` (errors
//! per image).

use std::path::Path;
use std::time::Instant;

use sherd_sfm::database::Database;
use sherd_sfm::mapper::{input_from_database, run_mapper, MapperOptions, PrincipalPointRefinement};
use sherd_sfm::model::{compare, read_any, CompareOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        return Err("usage: pp_study DATABASE GROUND_TRUTH".into());
    }
    let db = Database::open_read_only(Path::new(&args[1]))?;
    let mut input = input_from_database(&db)?;
    let gt = read_any(Path::new(&args[2]))?;
    if let Ok(spec) = std::env::var("CAMERA") {
        let (model, params) = spec.split_once(':').ok_or("CAMERA=MODEL:p1,p2,..")?;
        let model =
            sherd_geometry::CameraModelId::from_name(model).ok_or("unknown camera model")?;
        let params: Vec<f64> = params
            .split(',')
            .map(|p| p.parse::<f64>())
            .collect::<Result<_, _>>()?;
        for (c, prior) in input
            .cameras
            .iter_mut()
            .zip(input.prior_focal_length.iter_mut())
        {
            *c = sherd_geometry::Camera::new(model, c.width, c.height, params.clone())?;
            *prior = true;
        }
    }
    let pp = match std::env::var("PP").as_deref() {
        Ok("always") => PrincipalPointRefinement::Always,
        Ok("final") => PrincipalPointRefinement::Final,
        Ok("fixed") => PrincipalPointRefinement::Fixed,
        _ => PrincipalPointRefinement::Auto,
    };
    let seeds: Vec<u64> = std::env::var("SEEDS")
        .unwrap_or_else(|_| "0".into())
        .split(',')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    let per_image = std::env::var("PER_IMAGE").is_ok();
    for seed in seeds {
        let options = MapperOptions {
            ba_refine_principal_point: pp,
            seed,
            ..Default::default()
        };
        let start = Instant::now();
        let result = run_mapper(&input, &options)?;
        let rec = &result.reconstruction;
        let cmp = compare(&gt, rec, &CompareOptions::default())?;
        let cams: Vec<String> = rec
            .cameras
            .values()
            .map(|c| format!("{:?}", c.camera.params))
            .collect();
        println!(
            "seed {seed} pp {pp:?}: {}/{} registered, {} points, reproj {:.3} px, rotation mean {:.3} deg, centres mean {:.3e}, max {:.3e}; camera {}; {:.1} s",
            rec.num_registered_images(),
            rec.images.len(),
            rec.points3d.len(),
            rec.reprojection_stats().mean,
            cmp.rotation_error_deg.mean,
            cmp.centre_error_rel_extent.mean,
            cmp.centre_error_rel_extent.max,
            cams.join(" "),
            start.elapsed().as_secs_f64()
        );
        if let Some(report) = &result.principal_point {
            println!("  {report}");
        }
        if per_image {
            let names: Vec<&str> = result
                .registration_order
                .iter()
                .map(|&i| input.images[i].name.as_str())
                .collect();
            println!("  order: {}", names.join(" "));
            for e in &cmp.per_image {
                let obs = rec
                    .images
                    .values()
                    .find(|i| i.name == e.name)
                    .map(|i| i.points2d.iter().filter(|p| p.point3d_id.is_some()).count())
                    .unwrap_or(0);
                println!(
                    "  {}: rotation {:.3} deg, centre {:.2e}, {obs} points",
                    e.name, e.rotation_error_deg, e.centre_error_rel_extent
                );
            }
        }
    }
    Ok(())
}
