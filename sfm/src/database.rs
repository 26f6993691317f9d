//! COLMAP database.db (SQLite) reading and writing.
