//! Real data: our screened Poisson mesh of OpenMVS's fused Sceaux cloud against OpenMVS
//! ReconstructMesh's mesh of the same cloud (both surfaces sampled by area). The cloud is
//! subsampled and the grid coarse (depth 7, cell about 0.1) to keep the test fast; the full
//! cloud at depth 8 is `cargo run --release -p sherd-mvs --example mesh_sceaux -- 8`.

use sherd_mvs::mesh::{reconstruct_surface_with_report, MeshOptions};
use sherd_mvs::PointCloud;

#[test]
fn sceaux_mesh_matches_openmvs() {
    let rel = "oracles/sceaux_castle/openmvs-2.3.0";
    let Some(shared) = sherd_testkit::shared(rel) else {
        return;
    };
    let dir = shared.join(rel).display().to_string();
    let full = sherd_raster::io::ply::read_point_cloud(format!("{dir}/scene_dense.ply")).unwrap();
    assert_eq!(
        full.normals.len(),
        full.len(),
        "OpenMVS's cloud carries normals"
    );
    // Every third point keeps the density well above one sample per cell.
    let keep = |i: &usize| i.is_multiple_of(3);
    let cloud = PointCloud {
        positions: (0..full.len())
            .filter(keep)
            .map(|i| full.positions[i])
            .collect(),
        normals: (0..full.len())
            .filter(keep)
            .map(|i| full.normals[i])
            .collect(),
        colors: (0..full.len())
            .filter(keep)
            .map(|i| full.colors[i])
            .collect(),
        views: None,
    };
    let options = MeshOptions {
        depth: 7,
        ..MeshOptions::default()
    };
    let (mesh, report) = reconstruct_surface_with_report(&cloud, &options).unwrap();
    mesh.validate().unwrap();
    assert_eq!(mesh.colors.len(), mesh.num_vertices());
    assert!(report.relative_residual < options.tolerance, "{report:?}");
    let reference = sherd_raster::io::read_mesh(format!("{dir}/scene_dense_mesh.ply")).unwrap();
    let ours = sherd_mvs::area_samples(&mesh, 500.0);
    let theirs = sherd_mvs::area_samples(&reference, 500.0);
    let scores = sherd_mvs::evaluate_clouds(&ours, &theirs, &[0.02, 0.05, 0.1]).unwrap();
    for s in &scores {
        eprintln!(
            "depth 7 (cell {:.3}): tau {:.2} accuracy {:.3} completeness {:.3} F {:.3}",
            report.cell_size, s.tau, s.accuracy, s.completeness, s.f_score
        );
    }
    // Bars at this coarse grid (measured with the defaults F 0.895 at 0.05, 0.951 at 0.1; with
    // the former fixed 2-cell trim and all components 0.88 / 0.94; the full run at depth 8
    // reaches F 0.876 / 0.943 at 0.02 / 0.05).
    assert!(scores[1].f_score > 0.85, "{:?}", scores[1]);
    assert!(scores[2].f_score > 0.92, "{:?}", scores[2]);
}
