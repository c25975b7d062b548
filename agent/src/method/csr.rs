//! CSR (the paper's method): the shared machinery as it is. Its subgoal space is `phi_c` of
//! the representation trained by eq. (10) (reconstruction, the factored latent dynamics, the
//! InfoNCE regulariser with its offset, the stability anchor; [`crate::loss`]), its high
//! level explores by eq. (13) over the visit counts and RND's intrinsic reward of eq. (11).

use super::Method;

/// CSR: every hook at its shared default.
pub(crate) struct Csr;

impl Method for Csr {}
