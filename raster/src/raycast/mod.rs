//! BVH ray casting (obvhs): closest/any hit, per-pixel buffers for a camera.
