//! Reproducible random numbers for start blocks: the crate's generator.

pub(crate) use crate::random::SplitMix64;
