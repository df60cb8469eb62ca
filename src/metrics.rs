//! Quality metrics for `circmesh eval`.
