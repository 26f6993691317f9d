//! Mesh file formats: PLY, OBJ (+MTL), glTF/GLB.
