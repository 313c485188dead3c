//! Malformed blobs: every way of damaging a valid blob gives its typed error and never a panic.
//! Offsets used here are those of docs/blob-format.md (the header's from `dsn_blob::layout`).

use dsn_blob::layout::{
    layer_record, put_u16, put_u32, reseal, tensor_record, u32_at, CRC32, HEADER_LEN, LAYERS_OFFSET, LAYER_COUNT, PERSISTENT_LEN, RESERVED, SCRATCH_LEN, TENSORS_OFFSET, TENSOR_COUNT, TOTAL_LEN,
    VERSION, WEIGHTS_OFFSET,
};
use dsn_core::{BlobError, Executor, Model};
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{onnx, Rng};

fn tiny() -> Vec<u8> {
    convert(&onnx("tiny"), TargetPrecision::F32, None).expect("convert tiny")
}

fn parse(bytes: &[u8]) -> Result<(), BlobError> {
    let b = AlignedBlob::from_bytes(bytes);
    Model::parse(b.bytes()).map(|_| ())
}

/// The metadata follows the header in every written blob.
const META: usize = HEADER_LEN;

#[test]
fn valid_blob_parses() {
    parse(&tiny()).unwrap();
}

#[test]
fn truncated_at_many_offsets() {
    let b = tiny();
    let mut offsets: Vec<usize> = vec![0, 1, 7, 8, 12, 64, 127, 128, 129, 255, 256, b.len() - 1];
    offsets.extend((0..b.len()).step_by(b.len() / 211));
    for off in offsets {
        let e = parse(&b[..off]).unwrap_err();
        let expected = if off < 128 {
            matches!(e, BlobError::Truncated { .. } | BlobError::BadMagic)
        } else {
            matches!(e, BlobError::LengthMismatch { .. })
        };
        assert!(expected, "truncated at {off}: {e:?}");
    }
    // A truncated blob whose header was edited to match its new length fails on structure instead.
    for off in [256, 1024, 4096, b.len() / 2, b.len() - 64] {
        let mut t = b[..off].to_vec();
        put_u32(&mut t, TOTAL_LEN, off as u32);
        reseal(&mut t);
        let e = parse(&t).unwrap_err();
        assert!(matches!(e, BlobError::BadSection { .. }), "consistent truncation at {off}: {e:?}");
    }
}

#[test]
fn checksum_magic_version_alignment() {
    let b = tiny();
    let mut t = b.clone();
    t[CRC32] ^= 1;
    assert!(matches!(parse(&t), Err(BlobError::BadChecksum { .. })));
    let mut t = b.clone();
    let last = t.len() - 100;
    t[last] ^= 0x40;
    assert!(matches!(parse(&t), Err(BlobError::BadChecksum { .. })));
    let mut t = b.clone();
    t[0] = b'X';
    assert_eq!(parse(&t), Err(BlobError::BadMagic));
    let mut t = b.clone();
    put_u32(&mut t, VERSION, 2);
    assert_eq!(parse(&t), Err(BlobError::UnsupportedVersion(2)));
    // The same valid bytes one byte past an aligned address.
    let mut buf = vec![dsn_core::Block64::default(); dsn_core::blocks_for(b.len() + 1)];
    let bytes = dsn_core::as_bytes_mut(&mut buf);
    bytes[1..=b.len()].copy_from_slice(&b);
    assert_eq!(Model::parse(&bytes[1..=b.len()]).map(|_| ()), Err(BlobError::Misaligned));
}

#[test]
fn sections_out_of_range() {
    let b = tiny();
    for (field, value) in [(WEIGHTS_OFFSET, u32::MAX - 10), (WEIGHTS_OFFSET, 100), (TENSORS_OFFSET, 64), (TENSOR_COUNT, 1 << 30), (LAYERS_OFFSET, u32::MAX)] {
        let mut t = b.clone();
        put_u32(&mut t, field, value);
        reseal(&mut t);
        let e = parse(&t).unwrap_err();
        assert!(matches!(e, BlobError::BadSection { .. }), "field {field} = {value}: {e:?}");
    }
    let mut t = b.clone();
    t[RESERVED + 28] = 1; // reserved header byte
    reseal(&mut t);
    assert!(matches!(parse(&t), Err(BlobError::BadSection { .. })));
}

#[test]
fn tensors_out_of_range() {
    let b = tiny();
    let bad_tensor = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut t = b.clone();
        edit(&mut t);
        reseal(&mut t);
        parse(&t).unwrap_err()
    };
    // Offset past the region.
    let e = bad_tensor(&|t| {
        let r = tensor_record(t, 3);
        put_u32(t, r + 12, 0x7FFF_FFC0)
    });
    assert!(matches!(e, BlobError::BadTensor { index: 3, .. }), "{e:?}");
    // Unaligned offset.
    let e = bad_tensor(&|t| {
        let r = tensor_record(t, 3);
        put_u32(t, r + 12, 4)
    });
    assert!(matches!(e, BlobError::BadTensor { index: 3, .. }), "{e:?}");
    // A dimension changed without its length.
    let e = bad_tensor(&|t| {
        let r = tensor_record(t, 7);
        put_u16(t, r + 4, 999)
    });
    assert!(matches!(e, BlobError::BadTensor { index: 7, .. }), "{e:?}");
    // A zero dimension; an unknown dtype; an unknown region.
    for (at, v) in [(4usize, 0u8), (1, 9), (0, 7)] {
        let e = bad_tensor(&|t| {
            let r = tensor_record(t, 5);
            t[r + at] = v;
            if at == 4 {
                t[r + 5] = 0;
            }
        });
        assert!(matches!(e, BlobError::BadTensor { index: 5, .. }), "byte {at} = {v}: {e:?}");
    }
    // Persistent region shrunk below its tensors; scratch region shrunk.
    for field in [PERSISTENT_LEN, SCRATCH_LEN] {
        let e = bad_tensor(&|t| put_u32(t, field, 64));
        assert!(matches!(e, BlobError::BadTensor { .. }), "field {field}: {e:?}");
    }
    // Shape changed consistently (dims and length), so the layer using it disagrees.
    let e = bad_tensor(&|t| {
        let aligned = AlignedBlob::from_bytes(&b);
        let m = Model::parse(aligned.bytes()).unwrap();
        // The output of the first conv: [96, 128, 8] -> [96, 64, 16] keeps the byte length.
        let l = m.layer(0).unwrap();
        let r = tensor_record(t, l.outputs[0] as usize);
        put_u16(t, r + 6, 64);
        put_u16(t, r + 8, 16);
    });
    assert!(matches!(e, BlobError::BadLayer { .. }), "{e:?}");
    // Two scratch tensors alive together moved onto the same bytes.
    let e = bad_tensor(&|t| {
        let aligned = AlignedBlob::from_bytes(&b);
        let m = Model::parse(aligned.bytes()).unwrap();
        let l = m.layer(1).unwrap();
        let (x, y) = (l.inputs[0] as usize, l.outputs[0] as usize);
        let off = u32_at(t, tensor_record(t, x) + 12);
        let r = tensor_record(t, y);
        put_u32(t, r + 12, off);
    });
    assert!(matches!(e, BlobError::Aliasing { .. }), "{e:?}");
}

#[test]
fn layers_and_meta_out_of_range() {
    let b = tiny();
    let edited = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut t = b.clone();
        edit(&mut t);
        reseal(&mut t);
        parse(&t).unwrap_err()
    };
    type Edit = Box<dyn Fn(&mut Vec<u8>)>;
    let cases: Vec<(&str, Edit)> = vec![
        ("unknown op", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r] = 99
        })),
        ("unknown precision", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 1] = 9
        })),
        ("precision code 3 (none such)", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 1] = 3
        })),
        ("int8 layer over f32 tensors", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 1] = 1
        })),
        ("f16 layer over f32 tensors", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 1] = 2
        })),
        ("input index out of range", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            put_u16(t, r + 8, 60000)
        })),
        ("kernel 4", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 3] = 4
        })),
        ("stride 3", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            t[r + 4] = 3
        })),
        ("weight slot emptied", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            put_u16(t, r + 20, 0xFFFF)
        })),
        ("reads its own output", Box::new(|t: &mut Vec<u8>| {
            let r = layer_record(t, 2);
            let out = u16::from_le_bytes([t[r + 16], t[r + 17]]);
            put_u16(t, r + 8, out)
        })),
    ];
    for (what, edit) in cases {
        let e = edited(&*edit);
        assert!(matches!(e, BlobError::BadLayer { index: 2, .. }), "{what}: {e:?}");
    }
    let e = edited(&|t| put_u16(t, META + 56, 60000)); // input tensor index
    assert!(matches!(e, BlobError::BadMeta { .. }), "{e:?}");
    let e = edited(&|t| put_u16(t, META, 100)); // input height
    assert!(matches!(e, BlobError::BadMeta { .. }), "{e:?}");
    let e = edited(&|t| t[META + 24..META + 28].copy_from_slice(&f32::NAN.to_le_bytes())); // disp a
    assert!(matches!(e, BlobError::BadMeta { .. }), "{e:?}");
    let e = edited(&|t| put_u16(t, META + 62, 5)); // state count
    assert!(matches!(e, BlobError::BadMeta { .. }), "{e:?}");
}

/// Random damage to the tables (with the CRC fixed up so the structural checks see it): parsing
/// never panics, and whatever still parses also runs a step without panicking.
#[test]
fn random_table_damage_never_panics() {
    let b = tiny();
    let tables_end = u32_at(&b, WEIGHTS_OFFSET) as usize;
    let mut rng = Rng::new(42);
    let mut parsed = 0;
    let mut ran = 0;
    for _ in 0..500 {
        let mut t = b.clone();
        for _ in 0..1 + rng.next_u64() % 4 {
            let at = (rng.next_u64() as usize) % tables_end;
            t[at] = rng.byte();
        }
        reseal(&mut t);
        let blob = AlignedBlob::from_bytes(&t);
        if let Ok(m) = Model::parse(blob.bytes()) {
            parsed += 1;
            if ran < 10 && m.arena_len() < (64 << 20) {
                ran += 1;
                let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())];
                let mut exec = Executor::new(&m, dsn_core::as_bytes_mut(&mut arena)).unwrap();
                let _ = exec.run();
                let _ = exec.disparity();
            }
        }
    }
    // Most single-byte edits hit names, reserved bytes or values the validator cannot tell from
    // real ones (weights' scale fields, LeakyReLU slopes); some must still parse.
    assert!(parsed > 0, "no damaged blob parsed at all; the damage is not random enough");
    println!("{parsed} of 500 damaged blobs still parsed; {ran} were run");
}

/// The packed weights of an int8 blob (docs/blob-format.md, "Packed weights"): each way of
/// damaging their record is a typed error for that layer; cleared flags leave a blob that parses
/// (the packed copy is optional).
#[test]
fn packed_weight_records() {
    let path = dsn_tests::data_dir().join("tiny-int8.dsn");
    let b = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse(&b).unwrap();
    let layers = u32_at(&b, LAYER_COUNT) as usize;
    let packed: Vec<usize> = (0..layers).filter(|&i| b[layer_record(&b, i) + 6] & 1 != 0).collect();
    assert!(!packed.is_empty(), "tests/data/tiny-int8.dsn has no packed layer");
    let unpacked = (0..layers).find(|i| !packed.contains(i)).unwrap();
    let i = packed[0];
    let edited = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut t = b.clone();
        edit(&mut t);
        reseal(&mut t);
        parse(&t)
    };
    let r = layer_record(&b, i);
    let pk = u16::from_le_bytes([b[r + 34], b[r + 35]]);
    let wt = u16::from_le_bytes([b[r + 20], b[r + 21]]);
    type Edit = Box<dyn Fn(&mut Vec<u8>)>;
    let cases: Vec<(&str, usize, Edit)> = vec![
        ("unknown flag bit", i, Box::new(move |t: &mut Vec<u8>| t[r + 6] |= 2)),
        ("byte 7 set", i, Box::new(move |t: &mut Vec<u8>| t[r + 7] = 1)),
        ("packed index out of range", i, Box::new(move |t: &mut Vec<u8>| put_u16(t, r + 34, 60000))),
        ("packed index at the plain weights", i, Box::new(move |t: &mut Vec<u8>| put_u16(t, r + 34, wt))),
        ("tile count off by one", i, Box::new(move |t: &mut Vec<u8>| {
            let tr = tensor_record(t, pk as usize);
            let n = u16::from_le_bytes([t[tr + 8], t[tr + 9]]);
            put_u16(t, tr + 8, n - 1);
            let len = u32_at(t, tr + 16);
            put_u32(t, tr + 16, len - 1024);
        })),
        ("packed weights on another layer", unpacked, Box::new(move |t: &mut Vec<u8>| {
            let ru = layer_record(t, unpacked);
            t[ru + 6] = 1;
            put_u16(t, ru + 34, pk);
        })),
    ];
    for (what, index, edit) in cases {
        let e = edited(&*edit).unwrap_err();
        assert!(matches!(e, BlobError::BadLayer { index: j, .. } if j == index) || matches!(e, BlobError::BadTensor { .. }), "{what}: {e:?}");
    }
    // Without the flags the blob still parses and reads only the plain weights.
    edited(&|t| {
        for &j in &packed {
            let rj = layer_record(t, j);
            t[rj + 6] = 0;
        }
    })
    .unwrap();
}
