//! f16 blobs: they parse, run and read back through `TensorView`, and every way of mixing dtypes
//! that the f16 rules forbid (docs/blob-format.md, "Precisions") is a typed error, never a panic.

use dsn_blob::layout::{layer_record, reseal, tensor_record, u32_at, TENSOR_COUNT};
use dsn_blob::{micro, AlignedBlob, Rng};
use dsn_core::{BlobError, DType, Executor, Model, TensorView};

fn parse(bytes: &[u8]) -> Result<(), BlobError> {
    let b = AlignedBlob::from_bytes(bytes);
    Model::parse(b.bytes()).map(|_| ())
}

/// Index of the first tensor of `region` (0 weights, 1 persistent, 2 scratch) and `dtype` code.
fn first_tensor(b: &[u8], region: u8, dtype: u8) -> usize {
    (0..u32_at(b, TENSOR_COUNT) as usize).find(|&i| b[tensor_record(b, i)] == region && b[tensor_record(b, i) + 1] == dtype).unwrap()
}

#[test]
fn f16_micro_parses_runs_and_reads_back() {
    let bytes = micro::micro_blob_f16();
    let blob = AlignedBlob::from_bytes(&bytes);
    let m = Model::parse(blob.bytes()).unwrap();
    // Half the f32 arena (up to 64-byte rounding).
    let f32_bytes = micro::micro_blob();
    let f32_blob = AlignedBlob::from_bytes(&f32_bytes);
    assert!(m.arena_len() < Model::parse(f32_blob.bytes()).unwrap().arena_len());
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())];
    let mut exec = Executor::new(&m, dsn_core::as_bytes_mut(&mut arena)).unwrap();
    let mut rng = Rng::new(3);
    let row: Vec<u8> = (0..24).map(|_| rng.byte()).collect();
    for y in 0..8 {
        exec.write_input_row(y, &row).unwrap();
    }
    assert!(exec.input_f32_mut().is_err(), "an f16 input is not an f32 slice");
    exec.run().unwrap();
    let disp = exec.disparity().unwrap();
    assert!(matches!(disp, TensorView::F16(_)) && disp.dtype() == DType::F16 && disp.as_f32().is_none());
    assert_eq!(disp.len(), 64);
    let meta = *m.meta();
    for i in 0..disp.len() {
        let d = disp.get(i).unwrap();
        assert!(d >= meta.disp_b * 0.999 && d <= (meta.disp_a + meta.disp_b) * 1.001, "disparity {d}");
    }
    assert!(disp.get(64).is_none());
    let pose = exec.pose().unwrap();
    assert!(pose.iter().all(|v| v.is_finite()));
    assert_eq!(exec.tensor_bytes(meta.disparity_tensor as usize).unwrap().len(), 128);
}

#[test]
fn f16_rules_are_enforced() {
    let b = micro::micro_blob_f16();
    parse(&b).unwrap();
    let edited = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut t = b.clone();
        edit(&mut t);
        reseal(&mut t);
        parse(&t)
    };
    // An f16 layer declared f32: its tensors are f16.
    assert!(matches!(edited(&|t| { let r = layer_record(t, 0); t[r + 1] = 0 }), Err(BlobError::BadLayer { index: 0, .. })));
    // An f16 layer declared int8: its tensors are f16, not int8.
    assert!(matches!(edited(&|t| { let r = layer_record(t, 1); t[r + 1] = 1 }), Err(BlobError::BadLayer { index: 1, .. })));
    // An f16 arena tensor with quantization parameters.
    let act = first_tensor(&b, 2, 3);
    assert!(matches!(
        edited(&|t| { let r = tensor_record(t, act); t[r + 20..r + 24].copy_from_slice(&0.5f32.to_le_bytes()) }),
        Err(BlobError::BadTensor { .. })
    ));
    assert!(matches!(
        edited(&|t| { let r = tensor_record(t, act); t[r + 24..r + 28].copy_from_slice(&3i32.to_le_bytes()) }),
        Err(BlobError::BadTensor { .. })
    ));
    // An f16 bias (biases of f16 layers are f32): the dtype disagrees with the length first.
    let bias = first_tensor(&b, 0, 0);
    assert!(edited(&|t| { let r = tensor_record(t, bias); t[r + 1] = 3 }).is_err());
    // An f16 weight relabelled i8 (length then disagrees) and an f16 activation relabelled i16 (same
    // length, a valid int16 tensor, but not the dtype of the f16 layers that touch it).
    let weight = first_tensor(&b, 0, 3);
    assert!(edited(&|t| { let r = tensor_record(t, weight); t[r + 1] = 1 }).is_err());
    assert!(matches!(edited(&|t| { let r = tensor_record(t, act); t[r + 1] = 2 }), Err(BlobError::BadLayer { .. })));
    // An i16 arena tensor with a zero or non-finite scale is a bad tensor.
    for scale in [0.0f32, f32::NAN, -1.0] {
        let e = edited(&|t| {
            let r = tensor_record(t, act);
            t[r + 1] = 2;
            t[r + 20..r + 24].copy_from_slice(&scale.to_le_bytes())
        });
        assert!(matches!(e, Err(BlobError::BadTensor { .. })), "scale {scale}: {e:?}");
    }
    // Random damage to the tensor and layer tables never panics.
    let mut rng = Rng::new(11);
    let (t0, l0) = (tensor_record(&b, 0), layer_record(&b, 0));
    for _ in 0..3000 {
        let mut t = b.clone();
        let o = if rng.byte() & 1 == 0 { t0 } else { l0 } + (rng.next_u64() % 400) as usize;
        t[o] = rng.byte();
        reseal(&mut t);
        let a = AlignedBlob::from_bytes(&t);
        if let Ok(m) = Model::parse(a.bytes()) {
            let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())];
            let mut exec = Executor::new(&m, dsn_core::as_bytes_mut(&mut arena)).unwrap();
            let _ = exec.run();
        }
    }
}
