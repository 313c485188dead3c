//! Drift of the int8 engine over a long video: 2000 frames of one dsn-sim sequence (a seed outside
//! every split, smooth motion, the state never reset), the committed trained tiny int8 blob against
//! the f32 blob, each engine carrying its own ConvLSTM state. The int8-against-float disparity error
//! of the last 100 frames must be at most 1.2 times that of the first 100: quantization error must not
//! pile up in the recurrent state. Also counts how often the int8 cell state saturates.
//!
//!     cargo test --release -p dsn-tests --test drift -- --nocapture

use dsn_core::{Executor, Model};
use dsn_quantize::AlignedBlob;
use dsn_tests::{data_dir, split_config};

const FRAMES: usize = 2000;
const WINDOW: usize = 100;
const SEED: u64 = 3001;

/// Mean over pixels of `|q - f| / |f|` (disparity is positive).
fn mean_rel(q: &[f32], f: &[f32]) -> f64 {
    q.iter().zip(f).map(|(a, b)| ((a - b) / b).abs() as f64).sum::<f64>() / f.len() as f64
}

#[test]
fn int8_error_does_not_grow_over_2000_frames() {
    let fb = AlignedBlob::read(&data_dir().join("tiny.dsn")).expect("tests/data/tiny.dsn");
    let qb = AlignedBlob::read(&data_dir().join("tiny-int8.dsn")).expect("tests/data/tiny-int8.dsn");
    let (fm, qm) = (Model::parse(fb.bytes()).unwrap(), Model::parse(qb.bytes()).unwrap());
    let mut fa = vec![dsn_core::Block64::default(); dsn_core::blocks_for(fm.arena_len())];
    let mut qa = vec![dsn_core::Block64::default(); dsn_core::blocks_for(qm.arena_len())];
    let mut fe = Executor::new(&fm, dsn_core::as_bytes_mut(&mut fa)).unwrap();
    let mut qe = Executor::new(&qm, dsn_core::as_bytes_mut(&mut qa)).unwrap();
    let (h, w) = (fm.meta().input_height as usize, fm.meta().input_width as usize);

    let cfg = split_config(SEED);
    assert_eq!((cfg.size.height as usize, cfg.size.width as usize), (h, w));
    let mut sim = dsn_sim::Simulator::new(cfg).unwrap();
    let (mut rgb, mut depth) = (vec![0u8; h * w * 3], vec![0f32; h * w]);
    let mut errors = Vec::with_capacity(FRAMES);
    let view = |v: dsn_core::TensorView<'_>| (0..v.len()).map(|i| v.get(i).unwrap()).collect::<Vec<f32>>();
    for _ in 0..FRAMES {
        let info = sim.render_next(&mut rgb, &mut depth).unwrap();
        assert!(!info.jumped, "smooth motion has no jumps");
        for (y, row) in rgb.chunks_exact(3 * w).enumerate() {
            fe.write_input_row(y, row).unwrap();
            qe.write_input_row(y, row).unwrap();
        }
        fe.run().unwrap();
        qe.run().unwrap();
        errors.push(mean_rel(&view(qe.disparity().unwrap()), &view(fe.disparity().unwrap())));
    }
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
    let (first, last) = (mean(&errors[..WINDOW]), mean(&errors[FRAMES - WINDOW..]));
    let worst = errors.iter().cloned().fold(0.0, f64::max);
    let saturations = qe.cell_saturations();
    let cells: usize = (0..qm.meta().state_count as usize).filter(|k| k % 2 == 1).map(|k| qe.state_tensor(k).unwrap().len()).sum();
    println!(
        "tiny int8 drift over {FRAMES} frames: mean |rel| disparity error first {WINDOW} {first:.4e}, last {WINDOW} {last:.4e} \
         (ratio {:.3}), worst frame {worst:.4e}; cell-state saturations {saturations} of {} cell updates",
        last / first,
        cells * FRAMES
    );
    assert!(first > 0.0 && first.is_finite(), "int8 and float agree exactly or not at all: {first}");
    assert!(last <= 1.2 * first, "int8 error grows over the sequence: first {first:e}, last {last:e}");
}
