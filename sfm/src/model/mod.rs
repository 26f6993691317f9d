//! Reconstruction model (cameras, images, points) and COLMAP text/binary I/O.
