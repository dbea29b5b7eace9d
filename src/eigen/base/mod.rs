//! The layer under the solvers: small dense helpers, the shifted factorisation and its
//! solves, block utilities, residual checks and the machine's threads and memory. The band
//! solvers, the sliced solve and the GPU backend's host side all stand on it; nothing here
//! imports a solver, so no solver reaches another through it.

pub(crate) mod columns;
pub(crate) mod dense;
pub(crate) mod ledger;
pub(crate) mod machine;
pub(crate) mod ordering;
pub(crate) mod ortho;
pub(crate) mod random;
pub(crate) mod residual;
pub(crate) mod shifted;
pub(crate) mod small_eigen;
pub(crate) mod team;
pub(crate) mod trisolve;
