//! Point storage and validation (owned by the IO work).

/// An input point cloud; coordinates are kept in f64 whatever the file precision.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<[f64; 3]>,
}
