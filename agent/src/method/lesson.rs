//! LESSON: the shared machinery with the representation's slowness objective alone (its
//! coefficients in the config: `slowness_coef` on, CSR's terms off), and no exploration rule
//! (`exploration.count = false`): its high level explores by its action noise.

use super::Method;

/// LESSON: every hook at its shared default; the config makes it LESSON.
pub(crate) struct Lesson;

impl Method for Lesson {}
