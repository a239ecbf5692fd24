//! A fixed sparsity pattern for a QP matrix whose values change every step: entries are
//! registered once (any order) and get a slot; the values are written by slot into a
//! preallocated buffer in clarabel's CSC order, so updating the solver allocates nothing.

use clarabel::algebra::CscMatrix;

#[derive(Default)]
pub struct Pattern {
    rows: usize,
    cols: usize,
    entries: Vec<(usize, usize)>,
}

/// The compiled pattern: CSC structure plus where each slot's value goes.
pub struct Compiled {
    pub matrix: CscMatrix<f64>,
    position: Vec<usize>,
}

impl Pattern {
    pub fn new(rows: usize, cols: usize) -> Self {
        Pattern { rows, cols, entries: Vec::new() }
    }

    /// Register a structural entry; returns its slot.
    pub fn add(&mut self, row: usize, col: usize) -> usize {
        assert!(row < self.rows && col < self.cols, "entry ({row}, {col}) outside {}x{}", self.rows, self.cols);
        self.entries.push((row, col));
        self.entries.len() - 1
    }

    pub fn compile(self) -> Compiled {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&k| (self.entries[k].1, self.entries[k].0));
        let mut position = vec![0; self.entries.len()];
        let mut colptr = vec![0; self.cols + 1];
        let mut rowval = Vec::with_capacity(order.len());
        for (nz, &k) in order.iter().enumerate() {
            let (r, c) = self.entries[k];
            assert!(nz == 0 || self.entries[order[nz - 1]] != (r, c), "entry ({r}, {c}) registered twice");
            position[k] = nz;
            rowval.push(r);
            colptr[c + 1] += 1;
        }
        for c in 0..self.cols {
            colptr[c + 1] += colptr[c];
        }
        let nnz = rowval.len();
        Compiled { matrix: CscMatrix::new(self.rows, self.cols, colptr, rowval, vec![0.0; nnz]), position }
    }
}

impl Compiled {
    /// Write a slot's value.
    #[inline]
    pub fn set(&mut self, slot: usize, value: f64) {
        self.matrix.nzval[self.position[slot]] = value;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_land_in_csc_order() {
        let mut p = Pattern::new(3, 2);
        let s = [p.add(2, 1), p.add(0, 0), p.add(1, 1), p.add(2, 0)];
        let mut c = p.compile();
        for (k, &slot) in s.iter().enumerate() {
            c.set(slot, (k + 1) as f64);
        }
        assert_eq!(c.matrix.colptr, vec![0, 2, 4]);
        assert_eq!(c.matrix.rowval, vec![0, 2, 1, 2]);
        assert_eq!(c.matrix.nzval, vec![2.0, 4.0, 3.0, 1.0]);
        assert!(c.matrix.check_format().is_ok());
    }
}
