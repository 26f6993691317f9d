//! Incremental mapper on real data: COLMAP 3.8's own database (keypoints and verified matches)
//! of Sceaux castle and temple, compared with COLMAP 3.8's reconstruction of the same input.

use sherd_sfm::database::Database;
use sherd_sfm::mapper::{input_from_database, run_mapper, MapperOptions};
use sherd_sfm::model::{compare, read_model, CompareOptions};
use std::path::Path;

fn run(
    dataset: &str,
    options: &MapperOptions,
) -> Option<(
    sherd_sfm::model::Reconstruction,
    sherd_sfm::model::Reconstruction,
)> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/oracles")).join(dataset);
    let db_path = dir.join("colmap-3.8/database.db");
    if !db_path.exists() {
        eprintln!("skipping: {} not found", db_path.display());
        return None;
    }
    let db = Database::open_read_only(&db_path).unwrap();
    let input = input_from_database(&db).unwrap();
    let result = run_mapper(&input, options).unwrap();
    let reference = read_model(&dir.join("colmap-3.8")).unwrap();
    Some((result.reconstruction, reference))
}

#[test]
fn sceaux_registers_all_images_like_colmap() {
    let Some((ours, reference)) = run("sceaux_castle", &MapperOptions::default()) else {
        return;
    };
    let bundle = sherd_sfm::ba::ReconstructionBundle::new(&ours).unwrap();
    let reprojection = bundle.problem.mean_reprojection_error();
    let cmp = compare(&reference, &ours, &CompareOptions::default()).unwrap();
    eprintln!(
        "sceaux: {}/{} registered, {} points, {} observations, mean reprojection {:.3} px, centre error max {:.2e} of extent, rotation max {:.3} deg",
        ours.num_registered_images(),
        ours.images.len(),
        ours.points3d.len(),
        bundle.problem.observations.len(),
        reprojection,
        cmp.centre_error_rel_extent.max,
        cmp.rotation_error_deg.max
    );
    assert_eq!(ours.num_registered_images(), 11);
    assert!(reprojection <= 0.45, "mean reprojection {reprojection}");
    // The bar: camera centres within 1e-3 of the extent of COLMAP 3.8's.
    assert!(
        cmp.centre_error_rel_extent.max < 1e-3,
        "{:e}",
        cmp.centre_error_rel_extent.max
    );
}
