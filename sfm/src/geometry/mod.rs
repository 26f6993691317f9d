//! Multi-view geometry: two-view relations, triangulation.
