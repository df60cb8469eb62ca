//! Circumcenter to triangle decoding.
