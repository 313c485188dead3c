//! `Executor::run_observed` calls back once per layer, in order, and computes the bits of `run`.

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, Model, Sequential};

mod support;
use support::{load, outputs};


#[test]
fn observed_run_calls_back_per_layer_and_matches_run() {
    for name in ["tiny-int8.dsn", "tiny-f16.dsn"] {
        let (blob, len) = load(name);
        let model = Model::parse(&as_bytes(&blob)[..len]).unwrap();
        let mut arena_a = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut arena_b = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut a = Executor::new(&model, as_bytes_mut(&mut arena_a)).unwrap();
        let mut b = Executor::new(&model, as_bytes_mut(&mut arena_b)).unwrap();
        let meta = *model.meta();
        for frame in 0..3u8 {
            for y in 0..meta.input_height as usize {
                let row: Vec<u8> = (0..3 * meta.input_width as usize).map(|x| (x as u8).wrapping_mul(31) ^ (y as u8) ^ frame).collect();
                a.write_input_row(y, &row).unwrap();
                b.write_input_row(y, &row).unwrap();
            }
            a.run().unwrap();
            let mut seen = Vec::new();
            b.run_observed(&Sequential, &mut |i| seen.push(i)).unwrap();
            assert_eq!(seen, (0..model.layer_count()).collect::<Vec<_>>(), "{name}: one callback per layer, in order");
            assert!(outputs(&a) == outputs(&b), "{name}: frame {frame}: run_observed left other bytes than run");
        }
    }
}

/// A `Parallel` that runs the tasks on the calling thread and records how many each run had.
struct Counting {
    parts: usize,
    runs: std::sync::Mutex<Vec<usize>>,
}

impl dsn_core::Parallel for Counting {
    fn parts(&self) -> usize {
        self.parts
    }
    fn run(&self, tasks: &mut [&mut (dyn FnMut() + Send)]) {
        self.runs.lock().unwrap().push(tasks.len());
        for t in tasks {
            t();
        }
    }
}

/// Layers (the convs, the ConvLSTM's gate conv and its update, the disparity head, the concats) are
/// split into at most `parts()` bands of at least `MIN_BAND_PIXELS` output pixels
/// (`MIN_BAND_PIXELS_PACKED` for a layer with packed weights); a layer too small for two such bands
/// is not split at all (and never reaches `Parallel::run`). The arena holds a kernel scratch per
/// part ([`Model::arena_len_for`]); with the scratch of one part ([`Model::arena_len`]) nothing is
/// split.
#[test]
fn bands_are_never_smaller_than_the_minimum() {
    use dsn_core::parallel::{MIN_BAND_PIXELS, MIN_BAND_PIXELS_PACKED};
    let (blob, len) = load("tiny-int8.dsn");
    let model = Model::parse(&as_bytes(&blob)[..len]).unwrap();
    let mut one = vec![Block64::default(); blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut one)).unwrap();
    if dsn_core::kernels::tier::MAX_SCRATCH_BYTES > 0 {
        let par = Counting { parts: 4, runs: Default::default() };
        exec.run_with(&par).unwrap();
        assert!(par.runs.lock().unwrap().is_empty(), "an arena with one kernel scratch runs every layer in one part");
    }
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len_for(16))];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
    for parts in [2usize, 4, 16] {
        // A ConvLSTM splits twice: its gate conv, then its elementwise update (no packed weights).
        let split = |rows: usize, width: usize, min: usize| Some(parts.min(rows).min((rows * width / min).max(1))).filter(|&p| p > 1);
        let expected: Vec<usize> = (0..model.layer_count())
            .flat_map(|i| {
                let l = model.layer(i).unwrap();
                let d = model.tensor(l.outputs[0] as usize).unwrap().dims;
                let (rows, width) = (d[0] as usize, d[1] as usize);
                let min = if l.packed != dsn_core::NO_TENSOR { MIN_BAND_PIXELS_PACKED } else { MIN_BAND_PIXELS };
                match l.op {
                    dsn_core::Op::Conv | dsn_core::Op::ConvTranspose | dsn_core::Op::DisparityHead | dsn_core::Op::Concat => vec![split(rows, width, min)],
                    dsn_core::Op::ConvLstm => vec![split(rows, width, min), split(rows, width, MIN_BAND_PIXELS)],
                    _ => vec![],
                }
            })
            .flatten()
            .collect();
        assert!(!expected.is_empty(), "the tiny model has layers large enough to split");
        let par = Counting { parts, runs: Default::default() };
        exec.run_with(&par).unwrap();
        assert_eq!(*par.runs.lock().unwrap(), expected, "parts per split layer with {parts} parts");
    }
}
