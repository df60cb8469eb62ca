//! KNN patches.
