//! A prefactored `L + σM` for the solves other stages make with the engine's own sparse
//! factorisation (heat-method geodesics: a heat step and a Poisson solve), sharing one
//! fill-reducing ordering between shifts.

use super::base::machine::{available_cores, parallelism};
use super::base::shifted::ShiftedFactor;
use crate::error::{Error, Result};
use crate::operator::LaplaceBeltrami;
use faer::MatMut;

/// `L + σM` factorised once (Cholesky, σ > 0), then solved for any block of right-hand
/// sides.
pub struct ShiftedSystem {
    factor: ShiftedFactor,
    sigma: f64,
    n: usize,
}

impl ShiftedSystem {
    /// Factorises `L + σM` for each σ (all > 0), with one symbolic analysis for all.
    pub fn factorise(op: &LaplaceBeltrami, sigmas: &[f64]) -> Result<Vec<ShiftedSystem>> {
        if let Some(bad) = sigmas.iter().find(|s| !(**s > 0.0) || !s.is_finite()) {
            return Err(Error::InvalidRequest(format!(
                "a shifted system needs a positive finite shift, got {bad}"
            )));
        }
        let symbolic = ShiftedFactor::analyse(op)?;
        let threads = available_cores();
        sigmas
            .iter()
            .map(|&sigma| {
                let factor =
                    ShiftedFactor::with_symbolic(op, &symbolic, sigma, parallelism(0), threads)?;
                Ok(ShiftedSystem {
                    factor,
                    sigma,
                    n: op.n(),
                })
            })
            .collect()
    }

    /// Entries of the triangular factor (what one solve streams twice: forward and back).
    pub fn factor_nnz(&self) -> usize {
        self.factor.nnz()
    }

    /// The shift σ.
    pub fn shift(&self) -> f64 {
        self.sigma
    }

    /// `x ← (L + σM)⁻¹ x` for every column of x (N rows, the mesh's vertex order).
    pub fn solve_in_place(&self, x: MatMut<'_, f64>) {
        assert_eq!(
            x.nrows(),
            self.n,
            "right-hand sides need one row per vertex"
        );
        self.factor.solve_in_place(x, available_cores());
    }
}
