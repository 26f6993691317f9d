//! ENVI cubes: header grammar, memory-mapped reading, writing.

pub mod cube;
pub mod header;

pub use cube::{find_data_file, write_envi, EnviCube, OpenOptions};
pub use header::{ByteOrder, DataType, EnviHeader, Interleave};
