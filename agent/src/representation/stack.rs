//! Observations of several blocks stacked into one matrix, so that one encoder pass embeds
//! them all: fewer and larger matrix products than one pass per block, the same values.

use std::ops::Range;

use burn::tensor::{Device, Tensor, TensorData};

/// Where a block's rows lie in the stacked matrix.
pub(crate) type Block = Range<usize>;

/// Row-major observations of `width` numbers, stacked in the order they were pushed.
pub(crate) struct RowStack {
    width: usize,
    data: Vec<f32>,
}

impl RowStack {
    /// An empty stack of `width`-wide rows.
    pub(crate) fn new(width: usize) -> Self {
        Self {
            width,
            data: Vec::new(),
        }
    }

    /// Appends `rows` (whole rows, checked by the caller) and returns where they land.
    pub(crate) fn push(&mut self, rows: &[f32]) -> Block {
        let start = self.rows();
        self.data.extend_from_slice(rows);
        start..self.rows()
    }

    /// Rows stacked so far.
    pub(crate) fn rows(&self) -> usize {
        self.data.len() / self.width
    }

    /// The stacked matrix, `[rows, width]`, built from the stack's own buffer (no copy).
    pub(crate) fn into_tensor(self, device: &Device) -> Tensor<2> {
        let shape = [self.rows(), self.width];
        Tensor::from_data(TensorData::new(self.data, shape), device)
    }
}

/// The rows of `block` of `x`.
pub(crate) fn rows(x: &Tensor<2>, block: &Block) -> Tensor<2> {
    x.clone().narrow(0, block.start, block.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_come_back_where_they_were_pushed() {
        let device = crate::device::Backend::Flex.device();
        let mut stack = RowStack::new(2);
        let first = stack.push(&[1.0, 2.0]);
        let second = stack.push(&[3.0, 4.0, 5.0, 6.0]);
        assert_eq!((first.clone(), second.clone()), (0..1, 1..3));
        let x = stack.into_tensor(&device);
        let values = |t: Tensor<2>| t.into_data().try_into_vec::<f32>().unwrap();
        assert_eq!(values(rows(&x, &first)), [1.0, 2.0]);
        assert_eq!(values(rows(&x, &second)), [3.0, 4.0, 5.0, 6.0]);
    }
}
