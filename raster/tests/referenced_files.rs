//! Names inside mesh files (glTF buffer URIs, OBJ material libraries) that point at a device
//! are refused with the mesh named, instead of being read without end.

#[test]
fn a_gltf_buffer_naming_dev_zero_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.gltf");
    std::fs::write(
        &path,
        r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"/dev/zero","byteLength":12}]}"#,
    )
    .unwrap();
    let err = sherd_raster::io::read_mesh(&path).unwrap_err().to_string();
    assert!(
        err.contains("m.gltf") && err.contains("regular file"),
        "{err}"
    );
}

#[test]
fn an_obj_material_library_naming_dev_zero_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.obj");
    std::fs::write(
        &path,
        "mtllib /dev/zero\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let err = sherd_raster::io::read_mesh(&path).unwrap_err().to_string();
    assert!(
        err.contains("m.obj") && err.contains("regular file"),
        "{err}"
    );
}
