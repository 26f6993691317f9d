//! Surface reconstruction from an oriented point cloud (work in progress).
