//! The executor's state handling: the persistent region carries the ConvLSTM state across steps;
//! reset, snapshot and restore are exact; a wrong arena or snapshot is a typed error.

use dsn_core::{as_bytes_mut, blocks_for, Block64, ExecError, Executor, Model};
use dsn_blob::{micro::micro_blob, AlignedBlob};

fn outputs(exec: &Executor<'_, '_>) -> (Vec<f32>, [f32; 6]) {
    (exec.disparity().unwrap().as_f32().unwrap().to_vec(), exec.pose().unwrap())
}

fn feed(exec: &mut Executor<'_, '_>, t: usize) {
    for (i, v) in exec.input_f32_mut().unwrap().iter_mut().enumerate() {
        *v = ((i * 7 + t * 13) % 17) as f32 / 16.0;
    }
}

#[test]
fn reset_snapshot_restore_are_exact() {
    let blob = AlignedBlob::from_bytes(&micro_blob());
    let model = Model::parse(blob.bytes()).unwrap();
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
    let mut fresh_first = None;
    for t in 0..3 {
        feed(&mut exec, t);
        exec.run().unwrap();
        if t == 0 {
            fresh_first = Some(outputs(&exec));
        }
    }
    // The state carries: the same input gives other outputs after three frames than on the first.
    feed(&mut exec, 0);
    exec.run().unwrap();
    assert_ne!(outputs(&exec), fresh_first.clone().unwrap());

    let mut snap = vec![0u8; exec.state_len()];
    exec.snapshot_state(&mut snap).unwrap();
    let mut after = vec![];
    for t in 4..6 {
        feed(&mut exec, t);
        exec.run().unwrap();
        after.push(outputs(&exec));
    }
    exec.restore_state(&snap).unwrap();
    for (k, t) in (4..6).enumerate() {
        feed(&mut exec, t);
        exec.run().unwrap();
        assert_eq!(outputs(&exec), after[k], "replay after restore differs at frame {t}");
    }
    exec.reset_state();
    feed(&mut exec, 0);
    exec.run().unwrap();
    assert_eq!(outputs(&exec), fresh_first.unwrap(), "reset does not give a fresh start");

    // Wrong snapshot sizes are refused and change nothing.
    let before = outputs(&exec);
    assert!(matches!(exec.restore_state(&snap[1..]), Err(ExecError::SnapshotSize { .. })));
    assert!(matches!(exec.snapshot_state(&mut [0u8; 3]), Err(ExecError::SnapshotSize { .. })));
    assert_eq!(outputs(&exec), before);
    // Input rows: wrong index or length.
    assert!(matches!(exec.write_input_row(8, &[0; 24]), Err(ExecError::BadInput { .. })));
    assert!(matches!(exec.write_input_row(0, &[0; 23]), Err(ExecError::BadInput { .. })));
    exec.write_input_row(7, &[255; 24]).unwrap();
    assert_eq!(exec.input_f32_mut().unwrap()[7 * 24], 1.0);
}

#[test]
fn arena_errors() {
    let blob = AlignedBlob::from_bytes(&micro_blob());
    let model = Model::parse(blob.bytes()).unwrap();
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len()) + 1];
    let bytes = as_bytes_mut(&mut arena);
    let need = model.arena_len();
    assert!(matches!(Executor::new(&model, &mut bytes[..need - 1]), Err(ExecError::ArenaTooSmall { .. })));
    assert!(matches!(Executor::new(&model, &mut bytes[1..need + 1]), Err(ExecError::ArenaMisaligned)));
    assert!(Executor::new(&model, &mut bytes[..need]).is_ok());
}
